"""Disparity for a user's own image pair (`sempnbv stereo predict`): reading and checking the images, running
SGBM or a trained network, and writing disparity, a colour-mapped preview and, with the camera's focal length
and baseline, depth and a point cloud."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import cv2
import numpy as np

import sempnbv_cli
from sempnbv_cli.config.sgbm import SGBMConfig
from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.backproject import backproject_depth
from sempnbv_cli.io.images import read_array, write_image_png, write_npy
from sempnbv_cli.io.ply import write_points_ply
from sempnbv_cli.models.stereo.sgbm import sgbm_disparity
from sempnbv_cli.sensors.stereo import depth_from_disparity

Method = Literal["sgbm", "net"]
METHODS = ("sgbm", "net")
#: Smallest image side the matchers accept (the network pads to multiples of 32), px.
MIN_SIDE_PX = 32
#: Default network checkpoint in the repository's `data/models/` (`make train-default-stereo`).
DEFAULT_STEREO_CKPT = Path(sempnbv_cli.__file__).resolve().parent.parent / "data" / "models" / "stereo_tiny.pt"


def read_image_rgb(path: str | Path) -> np.ndarray:
    """An 8-bit image file (PNG, JPEG, … `io.images.IMAGE_SUFFIXES`) as (H,W,3) uint8 RGB; grey images are
    expanded."""
    img = read_array(path)
    if Path(path).suffix.lower() == ".npy" or img.dtype != np.uint8 or img.ndim not in (2, 3):
        raise InputError(f"{path}: not a readable image (expected an 8-bit grey or colour PNG or JPEG)")
    return np.repeat(img[..., None], 3, axis=2) if img.ndim == 2 else img


def read_stereo_pair(left: str | Path, right: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Left and right images (H,W,3) uint8 RGB of a rectified pair; InputError unless they have the same size
    of at least MIN_SIDE_PX on each side."""
    left_rgb, right_rgb = read_image_rgb(left), read_image_rgb(right)
    if left_rgb.shape != right_rgb.shape:
        raise InputError(f"{left} is {left_rgb.shape[1]}×{left_rgb.shape[0]} px but {right} is "
                         f"{right_rgb.shape[1]}×{right_rgb.shape[0]} px: a rectified pair has one size")
    h, w = left_rgb.shape[:2]
    if min(h, w) < MIN_SIDE_PX:
        raise InputError(f"{left}: {w}×{h} px is too small; both sides must be at least {MIN_SIDE_PX} px")
    return left_rgb, right_rgb


def predict_disparity(left_rgb: np.ndarray, right_rgb: np.ndarray, method: str = "sgbm",
                      sgbm: SGBMConfig | None = None, ckpt: str | Path | None = None, device: str = "cpu",
                      iters: int | None = None, fx_px: float | None = None, baseline_m: float | None = None
                      ) -> np.ndarray:
    """Left-view disparity (H,W) float32 px of an RGB pair, NaN where there is none. sgbm: OpenCV SGBM (its
    search range from fx·B when both are given); net: the checkpoint `ckpt` (default DEFAULT_STEREO_CKPT)."""
    if method == "sgbm":
        return sgbm_disparity(left_rgb, right_rgb, sgbm or SGBMConfig(), fx_px, baseline_m)
    if method != "net":
        raise InputError(f"--method {method!r}: expected one of {', '.join(METHODS)}")
    ckpt = Path(ckpt) if ckpt is not None else DEFAULT_STEREO_CKPT
    if not ckpt.is_file():
        raise InputError(f"no stereo checkpoint at {ckpt}; train one with make train-default-stereo or pass --ckpt")
    from sempnbv_cli.models.stereo.inference import load_stereo_predictor

    disparity = np.asarray(load_stereo_predictor(ckpt, device, iters).predict(left_rgb, right_rgb), np.float32)
    return np.where(np.isfinite(disparity) & (disparity > 0), disparity, np.float32(np.nan))


def colourise_disparity(disparity_px: np.ndarray) -> np.ndarray:
    """(H,W,3) uint8 RGB preview: turbo colour map from 0 to the 99th percentile of the valid disparities
    (near is red), invalid pixels black."""
    valid = np.isfinite(disparity_px) & (disparity_px > 0)
    top = float(np.percentile(disparity_px[valid], 99)) if valid.any() else 1.0
    scaled = np.zeros(disparity_px.shape, np.uint8)
    scaled[valid] = np.clip(disparity_px[valid] / max(top, 1e-6) * 255.0, 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    rgb[~valid] = 0
    return rgb


def camera_matrix(width_px: int, height_px: int, fx_px: float) -> np.ndarray:
    """K (3,3) of a user's rectified camera: fy = fx, principal point at the image centre (W/2, H/2)."""
    return np.array([[fx_px, 0.0, width_px / 2.0], [0.0, fx_px, height_px / 2.0], [0.0, 0.0, 1.0]])


def write_prediction(out_dir: str | Path, disparity_px: np.ndarray, fx_px: float | None = None,
                     baseline_m: float | None = None) -> dict[str, Path]:
    """Write disparity.npy (float32 px, NaN invalid) and disparity.png, and with fx and baseline depth.npy
    (float32 planar depth m, 0 where there is no disparity) and points.ply (camera frame, m), all atomically.
    Returns {name: path}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    disparity_px = np.asarray(disparity_px, dtype=np.float32)
    paths = {"disparity": write_npy(out / "disparity.npy", disparity_px),
             "preview": write_image_png(out / "disparity.png", colourise_disparity(disparity_px))}
    if fx_px is not None and baseline_m is not None:
        depth = depth_from_disparity(disparity_px, fx_px, baseline_m)
        paths["depth"] = write_npy(out / "depth.npy", depth)
        h, w = depth.shape
        points = backproject_depth(depth, camera_matrix(w, h, fx_px), np.eye(4))
        paths["points"] = write_points_ply(out / "points.ply", points, {
            "frame": "left_camera_opencv", "fx_px": f"{fx_px:g}", "baseline_m": f"{baseline_m:g}"})
    return paths

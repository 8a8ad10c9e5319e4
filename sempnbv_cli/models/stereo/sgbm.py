"""OpenCV semi-global block matching tuned for close-range plants (docs/stereo.md, SGBM): the zero-training
stereo baseline.

Small blocks (3–5 px) keep thin stems and petioles from fattening; P1 = 8·cn·bs², P2 = 32·cn·bs² on the 3 colour
channels; uniqueness, speckle and left-right checks turn doubtful matches into holes rather than guesses.
The search range covers every depth beyond `min_depth_m` when the focal length and baseline are known:
numDisparities = fx·B / min_depth rounded up to a multiple of 16. The images are padded on the left by that
range before matching, because SGBM cannot score a left-image column x < numDisparities against the full range
and would leave that strip empty; the padding is cropped off again, and matches that land in it (x − d < 0:
the point is outside the right image) are dropped.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from sempnbv_cli.config.sgbm import SGBMConfig
from sempnbv_cli.errors import InputError

#: SGBM's fixed-point output: disparity × 16 in int16.
_SUBPIXEL_SCALE = 16.0

_MODES = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "hh": cv2.STEREO_SGBM_MODE_HH,
          "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY, "hh4": cv2.STEREO_SGBM_MODE_HH4}


def search_range_px(config: SGBMConfig, fx_px: float | None = None, baseline_m: float | None = None) -> int:
    """numDisparities: ceil(fx·B / min_depth_m − min_disparity) to a multiple of 16 when fx and B are given,
    else `config.num_disparities`."""
    if fx_px is None or baseline_m is None:
        return config.num_disparities
    if not (fx_px > 0 and baseline_m > 0):
        raise InputError(f"SGBM: fx_px and baseline_m must be positive, got {fx_px} and {baseline_m}")
    span = fx_px * baseline_m / config.min_depth_m - config.min_disparity
    return max(16, 16 * math.ceil(span / 16.0))


def make_matcher(config: SGBMConfig, num_disparities: int) -> cv2.StereoSGBM:
    """The OpenCV matcher of `config` with `num_disparities` (a multiple of 16)."""
    area = 3 * config.block_size ** 2
    return cv2.StereoSGBM_create(
        minDisparity=config.min_disparity, numDisparities=num_disparities, blockSize=config.block_size,
        P1=config.p1_per_channel_px2 * area, P2=config.p2_per_channel_px2 * area,
        disp12MaxDiff=config.disp12_max_diff_px, preFilterCap=config.pre_filter_cap,
        uniquenessRatio=config.uniqueness_ratio_pct, speckleWindowSize=config.speckle_window_size_px,
        speckleRange=config.speckle_range_px, mode=_MODES[config.mode])


def _check_pair(left_u8: np.ndarray, right_u8: np.ndarray) -> None:
    for name, img in (("left", left_u8), ("right", right_u8)):
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise InputError(f"SGBM: the {name} image must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
    if left_u8.shape != right_u8.shape:
        raise InputError(f"SGBM: left {left_u8.shape[:2]} and right {right_u8.shape[:2]} images differ in size")


def sgbm_disparity(left_u8: np.ndarray, right_u8: np.ndarray, config: SGBMConfig | None = None,
                   fx_px: float | None = None, baseline_m: float | None = None) -> np.ndarray:
    """Left-view disparity of a rectified pair. left_u8, right_u8 (H,W,3) uint8 (any channel order, the same
    for both). Returns (H,W) float32 px with 1/16-px resolution, NaN where SGBM found no reliable match
    (and where the disparity would be ≤ 0, i.e. no finite depth)."""
    config = config or SGBMConfig()
    left_u8, right_u8 = np.ascontiguousarray(left_u8), np.ascontiguousarray(right_u8)
    _check_pair(left_u8, right_u8)
    n_disp = search_range_px(config, fx_px, baseline_m)
    pad = config.min_disparity + n_disp if config.pad_left else 0
    if left_u8.shape[1] + pad - config.min_disparity - n_disp <= config.block_size // 2:
        raise InputError(f"SGBM: a {left_u8.shape[1]} px wide image is too narrow for {config.min_disparity} + "
                         f"{n_disp} px of disparity search without pad_left")
    if pad:
        left_u8 = cv2.copyMakeBorder(left_u8, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        right_u8 = cv2.copyMakeBorder(right_u8, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = make_matcher(config, n_disp).compute(left_u8, right_u8)[:, pad:]
    disparity = raw.astype(np.float32) / np.float32(_SUBPIXEL_SCALE)
    invalid = (raw < config.min_disparity * _SUBPIXEL_SCALE) | (disparity <= 0)
    if pad:
        # a match inside the padding is a match against replicated edge pixels, not against the right image
        invalid |= np.arange(disparity.shape[1], dtype=np.float32)[None, :] - disparity < 0
    disparity[invalid] = np.nan
    return disparity

"""Pinhole camera intrinsics and the named presets (docs/rendering.md, stereo rig).

Convention: OpenCV pinhole, pixel (row v, column u) has its centre at (u + 0.5, v + 0.5) in continuous image
coordinates, so cx = W/2, cy = H/2 is the exact image centre (this is what Open3D `create_rays_pinhole` uses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Raspberry Pi Camera Module 3 Wide: lens focal length and active sensor width (mm).
RPI_CAM3_WIDE_FOCAL_MM = 2.75
RPI_CAM3_WIDE_SENSOR_WIDTH_MM = 6.45
#: The authors' UE5/ROS default focal length at 640 px width (= 640 · 2.75 / 6.45).
AUTHORS_UE5_FX_PX = 272.868229679


@dataclass(frozen=True)
class CameraIntrinsics:
    """Ideal pinhole intrinsics (no distortion). Focal lengths and principal point in pixels."""

    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        """The 3×3 float64 intrinsic matrix [[fx,0,cx],[0,fy,cy],[0,0,1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hfov_rad(self) -> float:
        """Horizontal field of view in radians (2·atan(W / 2fx))."""
        return 2.0 * math.atan(self.width_px / (2.0 * self.fx))

    @property
    def vfov_rad(self) -> float:
        """Vertical field of view in radians (2·atan(H / 2fy))."""
        return 2.0 * math.atan(self.height_px / (2.0 * self.fy))

    @property
    def hfov_deg(self) -> float:
        return math.degrees(self.hfov_rad)

    @property
    def shape_hw(self) -> tuple[int, int]:
        """(height_px, width_px), the numpy image shape."""
        return self.height_px, self.width_px

    @staticmethod
    def from_hfov(width_px: int, height_px: int, hfov_rad: float) -> CameraIntrinsics:
        """Square pixels, centred principal point, fx = (W/2)/tan(hfov/2) (the UE5 convention)."""
        fx = (width_px / 2.0) / math.tan(hfov_rad / 2.0)
        return CameraIntrinsics(int(width_px), int(height_px), fx, fx, width_px / 2.0, height_px / 2.0)

    @staticmethod
    def from_K(K: np.ndarray, width_px: int, height_px: int) -> CameraIntrinsics:
        K = np.asarray(K, dtype=np.float64)
        return CameraIntrinsics(int(width_px), int(height_px), float(K[0, 0]), float(K[1, 1]),
                                float(K[0, 2]), float(K[1, 2]))

    def resized(self, width_px: int, height_px: int) -> CameraIntrinsics:
        """The same HFOV at another resolution: fx, fy scale with the width, principal point re-centred."""
        s = width_px / self.width_px
        return CameraIntrinsics(int(width_px), int(height_px), self.fx * s, self.fy * s,
                                width_px / 2.0, height_px / 2.0)


def rpi_cam3_wide(width_px: int = 640, height_px: int = 360) -> CameraIntrinsics:
    """Raspberry Pi Camera Module 3 Wide as an ideal pinhole: fx = fy = W·2.75/6.45 (≈ 0.42636·W,
    99.09° HFOV), cx = W/2, cy = H/2. Any resolution; default 640 × 360 (fx ≈ 272.87)."""
    fx = width_px * RPI_CAM3_WIDE_FOCAL_MM / RPI_CAM3_WIDE_SENSOR_WIDTH_MM
    return CameraIntrinsics(int(width_px), int(height_px), fx, fx, width_px / 2.0, height_px / 2.0)


def authors_ue5(width_px: int = 640, height_px: int = 480) -> CameraIntrinsics:
    """The authors' UE5/ROS camera: 640 × 480, fx = fy = 272.87, cx = 320, cy = 240. Other resolutions
    keep the HFOV (fx scales with the width), as the authors' `update_intrinsics` does."""
    base = CameraIntrinsics(640, 480, AUTHORS_UE5_FX_PX, AUTHORS_UE5_FX_PX, 320.0, 240.0)
    return base if (width_px, height_px) == (640, 480) else base.resized(width_px, height_px)


#: Preset name → builder(width_px, height_px).
INTRINSICS_PRESETS = {"rpi-cam3-wide": rpi_cam3_wide, "authors-ue5": authors_ue5}


def intrinsics_preset(name: str, width_px: int | None = None, height_px: int | None = None
                      ) -> CameraIntrinsics:
    """Intrinsics of a named preset, at its default resolution unless width/height are given
    (give both, or only the width to keep the preset's aspect ratio)."""
    try:
        build = INTRINSICS_PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown camera preset {name!r}; choose one of {sorted(INTRINSICS_PRESETS)}"
                         ) from None
    default = build()
    if width_px is None and height_px is None:
        return default
    if width_px is None:
        raise ValueError("give width_px (height_px alone is ambiguous)")
    if height_px is None:
        height_px = round(width_px * default.height_px / default.width_px)
    return build(int(width_px), int(height_px))

"""The stereo rig: two identical pinhole cameras, the right one B metres along the left camera's +x."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sempnbv_cli.sensors.intrinsics import CameraIntrinsics, rpi_cam3_wide

#: The paper's stereo baseline (m).
STEREO_BASELINE_M = 0.0381
#: The authors' depth truncation (m): depth beyond this counts as "nothing hit".
DEPTH_TRUNCATION_M = 1.5


def right_camera_pose(T_world_cam_left: np.ndarray, baseline_m: float = STEREO_BASELINE_M
                      ) -> np.ndarray:
    """T_world_cam of the right camera(s) (...,4,4): same orientation, centre = left + B·x_cam."""
    T = np.array(T_world_cam_left, dtype=np.float64, copy=True)
    T[..., :3, 3] += baseline_m * T[..., :3, 0]
    return T


def disparity_from_depth(depth_m: np.ndarray, fx_px: float, baseline_m: float = STEREO_BASELINE_M
                         ) -> np.ndarray:
    """Ground-truth disparity (px), float32 shaped like `depth_m`: fx·B/z where z > 0, else 0.

    A world point seen at column u in the left image is seen at u − disparity in the right image."""
    depth_m = np.asarray(depth_m, dtype=np.float32)
    out = np.zeros_like(depth_m)
    ok = depth_m > 0
    out[ok] = np.float32(fx_px * baseline_m) / depth_m[ok]
    return out


def depth_from_disparity(disparity_px: np.ndarray, fx_px: float, baseline_m: float = STEREO_BASELINE_M
                         ) -> np.ndarray:
    """Planar depth (m) float32 from disparity (px): fx·B/d where d > 0, else 0."""
    return disparity_from_depth(disparity_px, fx_px, baseline_m)


@dataclass(frozen=True)
class StereoRig:
    """Rectified stereo pair: both cameras share `intrinsics`; right = left + baseline_m along left +x."""

    intrinsics: CameraIntrinsics = field(default_factory=rpi_cam3_wide)
    baseline_m: float = STEREO_BASELINE_M

    def right_pose(self, T_world_cam_left: np.ndarray) -> np.ndarray:
        return right_camera_pose(T_world_cam_left, self.baseline_m)

    def disparity(self, depth_m: np.ndarray) -> np.ndarray:
        return disparity_from_depth(depth_m, self.intrinsics.fx, self.baseline_m)

    @property
    def T_left_right(self) -> np.ndarray:
        """Pose of the right camera in the left camera frame (4,4) float64."""
        T = np.eye(4)
        T[0, 3] = self.baseline_m
        return T

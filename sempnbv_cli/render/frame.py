"""RenderedFrame: one stereo capture with ground truth (docs/architecture.md, RenderedFrame)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sempnbv_cli.geometry.backproject import backproject_depth
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.sensors.stereo import disparity_from_depth, right_camera_pose


@dataclass
class RenderedFrame:
    """One view of a scene.

    depth (H,W) float32: planar z in metres, 0 where nothing was hit or beyond the truncation distance;
    semantic (H,W) uint8 and instance (H,W) uint16: labels of the hit surface (0 where depth is 0);
    K (3,3) float64; T_world_cam (4,4) float64 of the left camera; baseline_m: right camera = left +
    baseline_m · x_cam. Optional (None when not rendered): rgb_left / rgb_right (H,W,3) uint8;
    normals (H,W,3) float32 unit face normals in world frame, flipped towards the camera (0 where
    depth is 0).
    """

    depth: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    K: np.ndarray
    T_world_cam: np.ndarray
    baseline_m: float
    rgb_left: np.ndarray | None = None
    rgb_right: np.ndarray | None = None
    normals: np.ndarray | None = None

    @property
    def height_px(self) -> int:
        return int(self.depth.shape[0])

    @property
    def width_px(self) -> int:
        return int(self.depth.shape[1])

    @property
    def valid(self) -> np.ndarray:
        """(H,W) bool: pixels with a depth measurement."""
        return self.depth > 0

    @property
    def T_world_cam_right(self) -> np.ndarray:
        return right_camera_pose(self.T_world_cam, self.baseline_m)

    def disparity_px(self) -> np.ndarray:
        """Ground-truth left-view disparity (H,W) float32 px, fx·B/z (0 where depth is 0)."""
        return disparity_from_depth(self.depth, float(self.K[0, 0]), self.baseline_m)

    def to_points(self, mask: np.ndarray | None = None, with_rgb: bool = False) -> LabeledPoints:
        """World-frame labelled points of the valid (and `mask`ed) pixels, with left rgb if asked."""
        rgb = self.rgb_left if with_rgb else None
        return backproject_depth(self.depth, self.K, self.T_world_cam, self.semantic, self.instance,
                                 rgb=rgb, mask=mask)

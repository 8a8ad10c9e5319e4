"""A view's sensed depth → the target's labelled world points and the neighbours' obstacle points: the step
that the simulated episodes (`episodes.capture`) and real sessions (`sessions.session`) share before fusing."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.backproject import backproject_depth
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.geometry.voxels import OBSTACLE_VOXEL_M, first_per_voxel
from sempnbv_cli.sensors.stereo import depth_from_disparity


def sensed_depth(disparity_px: np.ndarray, fx_px: float, baseline_m: float, depth_trunc_m: float) -> np.ndarray:
    """Planar depth (H,W) float32 m of a matcher's disparity (H,W) px, fx·B/d; 0 where the disparity is NaN or
    ≤ 0 and beyond `depth_trunc_m`."""
    disparity = np.asarray(disparity_px, dtype=np.float32)
    disparity = np.where(np.isfinite(disparity) & (disparity > 0), disparity, 0.0).astype(np.float32)
    depth = depth_from_disparity(disparity, float(fx_px), float(baseline_m))
    depth[depth > depth_trunc_m] = 0.0
    return depth


def target_points(depth_m: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, target_mask: np.ndarray,
                  semantic: np.ndarray | None = None, instance: np.ndarray | None = None) -> LabeledPoints:
    """The target's world-frame labelled points of one view: the pixels with depth (H,W) m > 0 inside
    target_mask (H,W) bool, back-projected with K (3,3) and T_world_cam (4,4); labels from semantic (H,W)
    uint8 and instance (H,W) uint16 (0 where absent). What FusedCloud.add takes."""
    return backproject_depth(depth_m, K, T_world_cam, semantic, instance, mask=target_mask)


def obstacle_points(depth_m: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, obstacle_mask: np.ndarray
                    ) -> np.ndarray:
    """World points (N,3) float64 of the pixels with depth inside obstacle_mask (H,W) bool (the neighbouring
    plants), one per 5 mm voxel (OBSTACLE_VOXEL_M): a planner's obstacles."""
    mask = np.asarray(obstacle_mask, bool) & (np.asarray(depth_m) > 0)
    if not mask.any():
        return np.zeros((0, 3))
    xyz = backproject_depth(depth_m, K, T_world_cam, mask=mask).xyz.astype(np.float64)
    return xyz[first_per_voxel(xyz, OBSTACLE_VOXEL_M)]

"""Pinhole projection of points into many candidate cameras at once.

A planner that scores a candidate view by simulating its capture needs, for every point it knows and every
candidate, the pixel the point falls on (or none: outside the image or the depth range) and its depth.
Poses are `T_world_cam` (OpenCV camera: x right, y down, z forward), world frame in metres.
"""

from __future__ import annotations

import numpy as np


def world_to_camera(points_world: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """Points (N,3) world → camera coordinates (C,N,3) float32 for poses (C,4,4)."""
    R = np.asarray(T_world_cam, np.float64)[:, :3, :3]
    t = np.asarray(T_world_cam, np.float64)[:, :3, 3]
    p = np.asarray(points_world, np.float64).reshape(-1, 3)
    return (np.einsum("nk,ckj->cnj", p, R) - np.einsum("ck,ckj->cj", t, R)[:, None, :]).astype(np.float32)


def project(points_cam: np.ndarray, K: np.ndarray, width_px: int, height_px: int, near_m: float, far_m: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Pixel index (C,N) int64 (row-major, −1 outside the image or the depth range) and depth z (C,N) float32."""
    x, y, z = points_cam[..., 0], points_cam[..., 1], points_cam[..., 2]
    ok = (z > near_m) & (z < far_m)
    zs = np.where(ok, z, 1.0)
    u = np.floor(K[0, 0] * x / zs + K[0, 2])
    v = np.floor(K[1, 1] * y / zs + K[1, 2])
    ok &= (u >= 0) & (u < width_px) & (v >= 0) & (v < height_px)
    pix = np.where(ok, v * width_px + u, -1).astype(np.int64)
    return pix, z

"""Projection of world points into a pinhole camera and back-projection of depth images.

Conventions (docs/architecture.md): OpenCV camera (x right, y down, z forward); `T_world_cam` (4,4) maps camera
to world; depth is planar z in metres with 0 = no measurement; pixel (v, u) has its centre at
(u + 0.5, v + 0.5), the convention of Open3D `create_rays_pinhole`.
"""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LabeledPoints


def project_points(xyz_world: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Project world points (N,3) m. Returns (uv (N,2) float64 continuous pixel coordinates, z (N,)
    float64 camera-frame depth in m); the pixel index of a point is floor(uv). Points behind the camera
    (z ≤ 0) get uv = NaN."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    p = (np.asarray(xyz_world, dtype=np.float64) - T[:3, 3]) @ T[:3, :3]   # = R^T (x - t)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K[0, 0] * p[:, 0] / z + K[0, 2], K[1, 1] * p[:, 1] / z + K[1, 2]], axis=1)
    uv[z <= 0] = np.nan
    return uv, z


def pixel_indices_batch(xyz_world: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, width_px: int,
                        height_px: int, near_m: float, far_m: float) -> tuple[np.ndarray, np.ndarray]:
    """`project_points` for many poses (C,4,4) at once: the row-major pixel index (C,N) int64 of each world point
    (N,3) m in each image (−1 outside it or outside the depth range near_m … far_m) and its depth z (C,N) float32.
    Camera coordinates are float32 (a point within ~1e-5 px of a pixel border may fall on either side)."""
    T = np.asarray(T_world_cam, np.float64).reshape(-1, 4, 4)
    R, t = T[:, :3, :3], T[:, :3, 3]
    p = np.asarray(xyz_world, np.float64).reshape(-1, 3)
    cam = (np.matmul(p[None], R) - np.matmul(t[:, None, :], R)).astype(np.float32)
    x, y, z = cam[..., 0], cam[..., 1], cam[..., 2]
    ok = (z > near_m) & (z < far_m)
    zs = np.where(ok, z, 1.0)
    u = np.floor(K[0, 0] * x / zs + K[0, 2])
    v = np.floor(K[1, 1] * y / zs + K[1, 2])
    ok &= (u >= 0) & (u < width_px) & (v >= 0) & (v < height_px)
    return np.where(ok, v * width_px + u, -1).astype(np.int64), z


def pixel_grid_uv(height_px: int, width_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous coordinates of the pixel centres: u (W,) = 0.5 … W−0.5, v (H,) = 0.5 … H−0.5."""
    return np.arange(width_px) + 0.5, np.arange(height_px) + 0.5


def backproject_depth(depth_m: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
                      semantic: np.ndarray | None = None, instance: np.ndarray | None = None,
                      rgb: np.ndarray | None = None, mask: np.ndarray | None = None,
                      max_depth_m: float | None = None) -> LabeledPoints:
    """World-frame labelled points of every pixel with depth > 0 (and `mask`, and depth ≤ max_depth_m).

    depth_m (H,W) float planar z m; semantic (H,W) uint8 / instance (H,W) uint16 / rgb (H,W,3) uint8
    optional (missing labels are 0). Points are in row-major pixel order. xyz float32 (computed in
    float64, so a projected-then-back-projected point is recovered to float32 precision)."""
    depth = np.asarray(depth_m)
    H, W = depth.shape
    valid = depth > 0
    if max_depth_m is not None:
        valid &= depth <= max_depth_m
    if mask is not None:
        valid &= np.asarray(mask, dtype=bool)
    vv, uu = np.nonzero(valid)
    z = depth[vv, uu].astype(np.float64)
    K = np.asarray(K, dtype=np.float64)
    x = (uu + 0.5 - K[0, 2]) / K[0, 0] * z
    y = (vv + 0.5 - K[1, 2]) / K[1, 1] * z
    T = np.asarray(T_world_cam, dtype=np.float64)
    xyz = np.stack([x, y, z], axis=1) @ T[:3, :3].T + T[:3, 3]
    n = len(z)
    sem = semantic[vv, uu] if semantic is not None else np.zeros(n, np.uint8)
    ins = instance[vv, uu] if instance is not None else np.zeros(n, np.uint16)
    col = rgb[vv, uu] if rgb is not None else None
    return LabeledPoints(xyz, sem, ins, col)

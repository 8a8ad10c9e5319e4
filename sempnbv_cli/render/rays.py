"""Pinhole ray bundles in the Open3D RaycastingScene layout.

The rays are exactly those of `RaycastingScene.create_rays_pinhole(K, extrinsic, W, H)` (OpenCV camera,
pixel centres at (u + 0.5, v + 0.5), unnormalised directions with camera-frame z = 1, so a hit distance
t is the planar depth), built in numpy from a cached camera-frame direction grid, which is about twice
as fast as Open3D's own for 640 × 360.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sempnbv_cli.sensors.intrinsics import CameraIntrinsics


@lru_cache(maxsize=8)
def _camera_directions_h(width_px: int, height_px: int, fx: float, fy: float, cx: float, cy: float,
                         dtype: str = "float32") -> np.ndarray:
    """Homogeneous camera-frame directions (H·W, 4) `dtype`: [(u+0.5−cx)/fx, (v+0.5−cy)/fy, 1, 1], computed
    in float64 and stored in `dtype`."""
    d = np.empty((height_px, width_px, 4), dtype=dtype)
    d[..., 0] = ((np.arange(width_px) + 0.5 - cx) / fx)[None, :]
    d[..., 1] = ((np.arange(height_px) + 0.5 - cy) / fy)[:, None]
    d[..., 2:] = 1.0
    d = d.reshape(-1, 4)
    d.flags.writeable = False
    return d


def camera_directions(intrinsics: CameraIntrinsics, dtype: str = "float32") -> np.ndarray:
    """Camera-frame ray directions (H,W,3) with z = 1 (a read-only view of a cached grid): float32 for the
    mesh backend, float64 for the exact analytic caster (`primitives`)."""
    i = intrinsics
    d = _camera_directions_h(i.width_px, i.height_px, float(i.fx), float(i.fy), float(i.cx), float(i.cy),
                             dtype)
    return d[:, :3].reshape(i.height_px, i.width_px, 3)


def pinhole_rays(intrinsics: CameraIntrinsics, T_world_cam: np.ndarray, out: np.ndarray | None = None
                 ) -> np.ndarray:
    """Rays (H,W,6) float32 [origin, direction] in world frame for the camera pose T_world_cam (4,4).

    One matrix product [d_cam, 1] @ [[0, Rᵀ], [t, 0]] writes origins and directions at once.
    `out` (H,W,6) float32 C-contiguous may be passed to reuse memory."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    i = intrinsics
    d = _camera_directions_h(i.width_px, i.height_px, float(i.fx), float(i.fy), float(i.cx), float(i.cy))
    if out is None:
        out = np.empty((i.height_px, i.width_px, 6), dtype=np.float32)
    elif out.shape != (i.height_px, i.width_px, 6) or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ValueError("pinhole_rays: `out` must be a C-contiguous (H,W,6) float32 array")
    M = np.zeros((4, 6), dtype=np.float32)
    M[:3, 3:] = T[:3, :3].T
    M[3, :3] = T[:3, 3]
    np.matmul(d, M, out=out.reshape(-1, 6))
    return out

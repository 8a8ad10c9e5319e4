"""Point z-buffers: what a camera would see of a point set, for many candidate poses at once.

A planner that scores a candidate view by simulating its capture projects the points it knows (observed and
predicted surface) into the candidate's image with a z-buffer, so that occlusion, the field of view, the
depth range and the pixel footprint count as they will in the real image. Points are splatted over a
`splat_px` × `splat_px` block, so that a cloud sampled more coarsely than the pixels still occludes what lies
behind it. Poses are `T_world_cam` (OpenCV camera: x right, y down, z forward), world frame in metres.
"""

from __future__ import annotations

import numpy as np

#: Candidates rendered per batch (bounds the z-buffer memory: batch × H × W float32).
BATCH = 64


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


def zbuffers(points_world: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray, width_px: int, height_px: int,
             near_m: float = 0.02, far_m: float = 1.5, splat_px: int = 2) -> np.ndarray:
    """Nearest depth per pixel (C,H,W) float32 (inf where no point falls) of points (N,3) world seen from poses
    (C,4,4) with intrinsics K (3,3) at width_px × height_px; each point covers splat_px × splat_px pixels."""
    import torch

    C, HW = len(T_world_cam), int(width_px) * int(height_px)
    out = np.full((C, height_px, width_px), np.inf, np.float32)
    if len(points_world) == 0 or C == 0:
        return out
    offsets = [(du, dv) for du in range(splat_px) for dv in range(splat_px)]
    for s in range(0, C, BATCH):
        cam = world_to_camera(points_world, T_world_cam[s:s + BATCH])
        pix, z = project(cam, K, width_px, height_px, near_m, far_m)
        col, row = pix % width_px, pix // width_px
        idx, val = [], []
        base = (np.arange(len(cam), dtype=np.int64) * HW)[:, None]
        for du, dv in offsets:
            ok = (pix >= 0) & (col + du < width_px) & (row + dv < height_px)
            idx.append((base + pix + du + dv * width_px)[ok])
            val.append(z[ok])
        flat = torch.full((len(cam) * HW,), float("inf"))
        flat.scatter_reduce_(0, torch.from_numpy(np.concatenate(idx)), torch.from_numpy(np.concatenate(val)),
                             reduce="amin", include_self=True)
        out[s:s + len(cam)] = flat.numpy().reshape(len(cam), height_px, width_px)
    return out


def visible_points(points_world: np.ndarray, zbuf: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray,
                   tol_m: float, near_m: float = 0.02, far_m: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Which points (T,3) world each pose (C,4,4) sees through its z-buffer (C,H,W): (C,T) bool (in the image,
    in range, no more than tol_m behind the nearest surface there) and their depth (C,T) float32 m."""
    C, H, W = zbuf.shape
    vis = np.zeros((C, len(points_world)), bool)
    depth = np.zeros((C, len(points_world)), np.float32)
    for s in range(0, C, BATCH):
        cam = world_to_camera(points_world, T_world_cam[s:s + BATCH])
        pix, z = project(cam, K, W, H, near_m, far_m)
        flat = zbuf[s:s + len(cam)].reshape(len(cam), -1)
        front = np.take_along_axis(flat, np.maximum(pix, 0), axis=1)
        vis[s:s + len(cam)] = (pix >= 0) & (z <= front + tol_m)
        depth[s:s + len(cam)] = z
    return vis, depth

"""Camera poses: look-at construction and rigid-transform helpers.

Cameras follow OpenCV (x right, y down, z forward). A pose `T_world_cam` (4×4 float64) maps camera-frame
points to the world frame: p_world = R @ p_cam + t, with the columns of R the camera axes in world frame.
The world frame is z up.
"""

from __future__ import annotations

import numpy as np

WORLD_UP = np.array([0.0, 0.0, 1.0])
#: When |cos(view, up)| exceeds this (within ≈ 2.6° of vertical), the up vector is switched.
NEAR_VERTICAL_COS = 0.999
#: The up vector used for (near-)vertical views: image "up" then points along world +y.
VERTICAL_VIEW_UP = np.array([0.0, 1.0, 0.0])


def look_at_batch(eyes: np.ndarray, targets: np.ndarray, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """Poses (N,4,4) float64 of cameras at `eyes` (N,3) m looking at `targets` ((N,3) or (3,)) m.

    The camera z axis points from the eye to the target; x = normalize(z × up) (image right);
    y = z × x (image down), so world `up` appears towards the top of the image. Views within ≈ 2.6° of
    `up` use VERTICAL_VIEW_UP instead (so straight-down and straight-up views stay well-defined).
    Raises ValueError where eye == target.
    """
    eyes = np.atleast_2d(np.asarray(eyes, dtype=np.float64))
    targets = np.broadcast_to(np.asarray(targets, dtype=np.float64), eyes.shape)
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    z = targets - eyes
    dist = np.linalg.norm(z, axis=1, keepdims=True)
    if np.any(dist < 1e-12):
        raise ValueError("look_at: eye and target coincide")
    z = z / dist
    ups = np.broadcast_to(up, z.shape).copy()
    vertical = np.abs(z @ up) > NEAR_VERTICAL_COS
    if vertical.any():
        alt = VERTICAL_VIEW_UP if abs(VERTICAL_VIEW_UP @ up) < 0.5 else np.array([1.0, 0.0, 0.0])
        ups[vertical] = alt
    x = np.cross(z, ups)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    T = np.zeros((len(eyes), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3] = x, y, z, eyes
    T[:, 3, 3] = 1.0
    return T


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """T_world_cam (4,4) float64 of a camera at `eye` (3,) m whose optical axis (+z) points at `target`."""
    return look_at_batch(np.asarray(eye, dtype=np.float64)[None], np.asarray(target, dtype=np.float64),
                         up)[0]


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s) T (...,4,4): [Rᵀ, −Rᵀt]."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def extrinsic_from_pose(T_world_cam: np.ndarray) -> np.ndarray:
    """The world→camera extrinsic matrix (4,4) float64, T_cam_world = inverse(T_world_cam)."""
    return invert_rigid(T_world_cam)


def camera_centre(T_world_cam: np.ndarray) -> np.ndarray:
    """Camera centre(s) in world frame, (...,3)."""
    return np.asarray(T_world_cam)[..., :3, 3]


def optical_axis(T_world_cam: np.ndarray) -> np.ndarray:
    """Unit optical axis (camera +z) in world frame, (...,3)."""
    return np.asarray(T_world_cam)[..., :3, 2]

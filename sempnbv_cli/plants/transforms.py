"""Small rigid-transform helpers for placing organs: rotations, frames from directions."""

from __future__ import annotations

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation (3,3) about unit `axis` by `angle` radians."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def frame_from_dir(forward: np.ndarray, up_hint: np.ndarray | None = None) -> np.ndarray:
    """Rotation (3,3) whose columns (x, y, z) are: x = forward, z ⟂ x as close to `up_hint` as
    possible (default world z), y = z × x. Well-defined for vertical `forward` (falls back to +x)."""
    x = np.asarray(forward, dtype=np.float64)
    x = x / np.linalg.norm(x)
    up = np.array([0.0, 0.0, 1.0]) if up_hint is None else np.asarray(up_hint, dtype=np.float64)
    z = up - np.dot(up, x) * x
    if np.linalg.norm(z) < 1e-6:
        alt = np.array([1.0, 0.0, 0.0]) if abs(x[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        z = alt - np.dot(alt, x) * x
    z = z / np.linalg.norm(z)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def make_T(R: np.ndarray | None = None, t: np.ndarray | None = None, scale: float = 1.0) -> np.ndarray:
    """4×4 transform x ↦ scale·R·x + t."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, :3] *= scale
    if t is not None:
        T[:3, 3] = t
    return T


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4×4 transform to (N,3) points."""
    return points @ T[:3, :3].T + T[:3, 3]

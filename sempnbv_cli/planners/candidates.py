"""PCA view candidates of WholeNBV/SemP-NBV (docs/planners.md, the authors' `pca`).

The three principal axes e0, e1, e2 of P_n plus the four diagonals e0 ± e1 ± e2 (each given the mean
eigenvalue) are sorted by eigenvalue, largest first (ties among the diagonals: later one first, as the
authors' reversed argsort). Each normalised axis a_k gives two cameras at c ± radius·a_k (candidate 2k is +,
2k+1 is −), c = mean(P_n), all looking at c: the 6 "face" and 8 "corner" directions of the PCA box, 14 views.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sempnbv_cli.sensors.poses import look_at_batch

N_AXES = 7
N_CANDIDATES = 2 * N_AXES
#: Signs of (e0, e1, e2) in the four diagonal axes, in the authors' order.
DIAGONAL_SIGNS = np.array([[1, 1, 1], [1, -1, 1], [1, 1, -1], [1, -1, -1]], dtype=np.float64)


@dataclass
class CandidateSet:
    """14 candidate views around P_n.

    centre_xyz (3,) float64 m: mean(P_n), the look-at point; principal_axes (3,3): rows e0, e1, e2 (unit,
    orthonormal, eigenvalue descending) with principal_values (3,); axes (7,3) unit rows in sort order with
    axis_values (7,) and is_principal (7,) bool; eyes_xyz (14,3) m; T_world_cam (14,4,4) float64; axis_of
    (14,) int: candidate → axis row."""

    centre_xyz: np.ndarray
    principal_axes: np.ndarray
    principal_values: np.ndarray
    axes: np.ndarray
    axis_values: np.ndarray
    is_principal: np.ndarray
    eyes_xyz: np.ndarray
    T_world_cam: np.ndarray
    axis_of: np.ndarray

    def __len__(self) -> int:
        return len(self.eyes_xyz)


def pca_axes(points_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean (3,), eigenvalues (3,) descending and unit eigenvectors (3,3) as rows of the sample covariance
    of points (N,3), N ≥ 2."""
    xyz = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    if len(xyz) < 2:
        raise ValueError(f"pca_axes: need at least 2 points, got {len(xyz)}")
    centre = xyz.mean(axis=0)
    vals, vecs = np.linalg.eigh(np.cov(xyz - centre, rowvar=False))
    order = np.argsort(vals, kind="stable")[::-1]
    return centre, vals[order], vecs[:, order].T


def candidate_set(pn_xyz: np.ndarray, radius_m: float) -> CandidateSet:
    """The 14 PCA candidates of P_n (N,3), N ≥ 2, at `radius_m` from mean(P_n)."""
    centre, vals, vecs = pca_axes(pn_xyz)
    diag = DIAGONAL_SIGNS @ vecs
    diag /= np.linalg.norm(diag, axis=1, keepdims=True)
    all_axes = np.vstack([vecs, diag])
    all_values = np.concatenate([vals, np.full(4, vals.mean())])
    order = np.argsort(all_values, kind="stable")[::-1]
    axes = all_axes[order]
    signs = np.tile([1.0, -1.0], N_AXES)
    axis_of = np.repeat(np.arange(N_AXES), 2)
    eyes = centre + radius_m * signs[:, None] * axes[axis_of]
    return CandidateSet(centre_xyz=centre, principal_axes=vecs, principal_values=vals, axes=axes,
                        axis_values=all_values[order], is_principal=order < 3, eyes_xyz=eyes,
                        T_world_cam=look_at_batch(eyes, centre), axis_of=axis_of)

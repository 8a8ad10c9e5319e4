"""View candidates: the PCA candidates of WholeNBV/SemP-NBV, and the rich set of distances and aims.

PCA candidates (docs/planners.md, the authors' `pca`):
The three principal axes e0, e1, e2 of P_n plus the four diagonals e0 ± e1 ± e2 (each given the mean
eigenvalue) are sorted by eigenvalue, largest first (ties among the diagonals: later one first, as the
authors' reversed argsort). Each normalised axis a_k gives two cameras at c ± radius·a_k (candidate 2k is +,
2k+1 is −), c = mean(P_n), all looking at c: the 6 "face" and 8 "corner" directions of the PCA box, 14 views.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sempnbv_cli.sensors.poses import look_at_batch
from sempnbv_cli.sensors.samplers import hemisphere_grid

N_AXES = 7
N_CANDIDATES = 2 * N_AXES
#: Signs of (e0, e1, e2) in the four diagonal axes, in the authors' order.
#: Cameras must be higher than this (world z, m; the ground is z = 0) and than the lowest observed plant
#: point (≈ the soil surface inside the pot rim): views from under the pot or the leaves are not taken.
GROUND_CLEARANCE_M = 0.05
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


@dataclass
class RichCandidates:
    """Candidate views with distance and aim: every direction of the 5 × 16 hemisphere grid plus straight down,
    at every radius, towards every aim point (the camera sits `radius` from its aim, looking at it).

    T_world_cam (K,4,4) float64; eyes_xyz (K,3) m; aims_xyz (A,3) m with aim_of (K,) int (row of aims_xyz);
    radius_m (K,) m; direction_of (K,) int (0 … 79 grid, 80 top)."""

    T_world_cam: np.ndarray
    eyes_xyz: np.ndarray
    aims_xyz: np.ndarray
    aim_of: np.ndarray
    radius_m: np.ndarray
    direction_of: np.ndarray

    def __len__(self) -> int:
        return len(self.eyes_xyz)

    def subset(self, keep: np.ndarray) -> RichCandidates:
        """The candidates where `keep` (K,) bool holds, in order."""
        return RichCandidates(self.T_world_cam[keep], self.eyes_xyz[keep], self.aims_xyz, self.aim_of[keep],
                              self.radius_m[keep], self.direction_of[keep])

    def label(self, i: int) -> str:
        """'r0.30/d17/a0': radius, direction and aim of candidate i."""
        return f"r{self.radius_m[i]:.2f}/d{self.direction_of[i]}/a{self.aim_of[i]}"


def view_directions() -> np.ndarray:
    """Unit directions (81,3) from the aim to the camera: the paper's 5 × 16 grid (π/20 … 9π/20 from the
    zenith), then straight up (the top-down view)."""
    eyes, _, _ = hemisphere_grid(np.zeros(3), 1.0)
    return np.vstack([eyes, [0.0, 0.0, 1.0]])


def rich_candidates(aims_xyz: np.ndarray, radii_m: tuple[float, ...] | list[float],
                    aim_radii_m: tuple[float, ...] | list[float] | None = None) -> RichCandidates:
    """Every direction × radius × aim (aims (A,3) m, first the plant point), radius-major within each aim: the
    first aim at `radii_m`, the others at `aim_radii_m` (None or empty: `radii_m` too). The poses at one radius
    around an aim are bit-identical to the paper's grid and top-down view there (`hemisphere_grid`,
    `top_down_pose`), so renders cached for those poses are shared."""
    aims = np.asarray(aims_xyz, np.float64).reshape(-1, 3)
    first = [float(r) for r in radii_m]
    others = [float(r) for r in aim_radii_m] if aim_radii_m else first
    n_dir = len(view_directions())
    eyes, T, a, r = [], [], [], []
    for ai, aim in enumerate(aims):
        for radius in first if ai == 0 else others:
            grid = hemisphere_grid(aim, radius)[0]
            e = np.vstack([grid, aim + [0.0, 0.0, radius]])
            eyes.append(e)
            T.append(look_at_batch(e, aim))
            a.append(np.full(n_dir, ai))
            r.append(np.full(n_dir, radius))
    return RichCandidates(np.concatenate(T), np.concatenate(eyes), aims, np.concatenate(a), np.concatenate(r),
                          np.tile(np.arange(n_dir), len(r)))


def weighted_centroids(xyz: np.ndarray, weight: np.ndarray, k: int, iterations: int = 10) -> np.ndarray:
    """Centres (≤ k,3) m of k weighted clusters of the points (N,3) m (Lloyd's k-means, weights (N,) ≥ 0), seeded
    deterministically: the heaviest point, then each next seed the point farthest from the seeds so far."""
    xyz, w = np.asarray(xyz, np.float64).reshape(-1, 3), np.asarray(weight, np.float64).reshape(-1)
    if k <= 0 or len(xyz) == 0 or w.sum() <= 0:
        return np.zeros((0, 3))
    seeds = [int(np.argmax(w))]
    d = np.linalg.norm(xyz - xyz[seeds[0]], axis=1)
    for _ in range(1, min(k, len(xyz))):
        seeds.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(xyz - xyz[seeds[-1]], axis=1))
    centres = xyz[seeds]
    for _ in range(iterations):
        label = cKDTree(centres).query(xyz)[1]
        mass = np.bincount(label, w, len(centres))
        sums = np.stack([np.bincount(label, w * xyz[:, j], len(centres)) for j in range(3)], axis=1)
        keep = mass > 0
        centres = sums[keep] / mass[keep, None]
    return centres


def min_camera_z(observed_xyz: np.ndarray) -> float:
    """Lowest admissible camera height (world z, m): above GROUND_CLEARANCE_M and the lowest observed point."""
    xyz = np.asarray(observed_xyz).reshape(-1, 3)
    return max(GROUND_CLEARANCE_M, float(xyz[:, 2].min())) if len(xyz) else GROUND_CLEARANCE_M


def admissible_rich(aims_xyz: np.ndarray, radii_m: list[float], observed_xyz: np.ndarray,
                    clearance_of: Callable[[np.ndarray], np.ndarray], clearance_m: float,
                    aim_radii_m: list[float] | None = None) -> tuple[RichCandidates, np.ndarray, np.ndarray]:
    """The rich candidates around the aim points (A,3) m (the plant point first, at `radii_m`; the others at
    `aim_radii_m`, default `radii_m`), and per candidate (K,) bool:
    is its camera above the pot (`min_camera_z` of the observed cloud), and does it keep `clearance_m` from the
    obstacles, whose distance from camera centres (K,3) `clearance_of` gives (K,) m (observed points for a
    planner, true meshes for the oracle: the same rule on different knowledge)."""
    cands = rich_candidates(np.asarray(aims_xyz, np.float64).reshape(-1, 3), radii_m, aim_radii_m)
    high = cands.eyes_xyz[:, 2] > min_camera_z(observed_xyz)
    clear = np.asarray(clearance_of(cands.eyes_xyz)) >= clearance_m
    return cands, high, clear


def obstacle_distance(obstacles_xyz: np.ndarray, bound_m: float) -> Callable[[np.ndarray], np.ndarray]:
    """eyes (K,3) → distance (K,) m to the nearest obstacle point (N,3) m, inf beyond `bound_m` (k-d tree)."""
    obs = np.asarray(obstacles_xyz, np.float64).reshape(-1, 3)
    if len(obs) == 0:
        return lambda eyes: np.full(len(eyes), np.inf)
    tree = cKDTree(obs)
    return lambda eyes: tree.query(np.asarray(eyes, np.float64).reshape(-1, 3), distance_upper_bound=bound_m)[0]


def clearance_ok(eyes_xyz: np.ndarray, obstacles_xyz: np.ndarray, clearance_m: float) -> np.ndarray:
    """(K,) bool: is each camera centre (K,3) at least clearance_m from every obstacle point (N,3) m?"""
    if clearance_m <= 0:
        return np.ones(len(np.asarray(eyes_xyz).reshape(-1, 3)), bool)
    return obstacle_distance(obstacles_xyz, clearance_m)(eyes_xyz) >= clearance_m

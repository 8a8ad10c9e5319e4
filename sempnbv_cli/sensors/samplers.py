"""View samplers: the paper's random dataset views and hemisphere grids (even-space baseline).

Spherical convention: polar angle φ from world +z (φ = 0 is straight above the centre), azimuth θ from
world +x towards +y; eye = centre + r·(sinφ cosθ, sinφ sinθ, cosφ).
"""

from __future__ import annotations

import math

import numpy as np

from sempnbv_cli.sensors.poses import look_at_batch

#: The paper's camera distance for dataset views and the even-space grid (m).
VIEW_RADIUS_M = 0.40
#: Side of the cube around the plant centre that dataset views aim at (m).
AIM_CUBE_M = 0.10


def spherical_to_cartesian(radius_m: float, phi_rad: np.ndarray, theta_rad: np.ndarray) -> np.ndarray:
    """Offsets (N,3) float64 m for polar angles φ and azimuths θ (radians, broadcastable)."""
    phi, theta = np.broadcast_arrays(np.asarray(phi_rad, float), np.asarray(theta_rad, float))
    s = np.sin(phi)
    return radius_m * np.stack([s * np.cos(theta), s * np.sin(theta), np.cos(phi)], axis=-1).reshape(-1, 3)


def sample_hemisphere_points(rng: np.random.Generator, n: int, centre: np.ndarray,
                             radius_m: float = VIEW_RADIUS_M) -> np.ndarray:
    """n points (n,3) float64 uniform (by area) on the upper half (z ≥ centre z) of a sphere."""
    cos_phi = rng.uniform(0.0, 1.0, n)       # uniform in cos φ ⇔ uniform area on a sphere zone
    theta = rng.uniform(0.0, 2.0 * math.pi, n)
    return np.asarray(centre, float) + spherical_to_cartesian(radius_m, np.arccos(cos_phi), theta)


def sample_dataset_views(rng: np.random.Generator, n: int, centre: np.ndarray,
                         radius_m: float = VIEW_RADIUS_M, aim_cube_m: float = AIM_CUBE_M) -> np.ndarray:
    """The paper's dataset views: n poses T_world_cam (n,4,4) float64.

    Each camera is uniform on the upper hemisphere of radius `radius_m` around `centre` (3,) m, and its
    optical axis aims at a uniform random point of the axis-aligned cube of side `aim_cube_m` centred on
    `centre`."""
    eyes = sample_hemisphere_points(rng, n, centre, radius_m)
    targets = np.asarray(centre, float) + rng.uniform(-0.5, 0.5, (n, 3)) * aim_cube_m
    return look_at_batch(eyes, targets)


def hemisphere_grid(centre: np.ndarray, radius_m: float = VIEW_RADIUS_M, n_rows: int = 5,
                    n_cols: int = 16, phi_min_rad: float = math.pi / 20, phi_max_rad: float = 9 * math.pi / 20
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A grid of eyes on a sphere: `n_rows` polar angles linspace(φmin, φmax) × `n_cols` azimuths
    θ_j = j·2π/n_cols. Returns (eyes (K,3) float64 m, phi (K,) rad, theta (K,) rad), K = rows·cols, in the
    paper's flat order (φ iterates first): index k → row k mod n_rows, column k div n_rows.

    The defaults are the paper's even-space grid: r = 0.40 m, 5 × 16, π/20 ≤ φ ≤ 9π/20."""
    phis = np.linspace(phi_min_rad, phi_max_rad, n_rows) if n_rows > 1 else np.array([phi_min_rad])
    thetas = np.arange(n_cols) * (2.0 * math.pi / n_cols)
    k = np.arange(n_rows * n_cols)
    phi, theta = phis[k % n_rows], thetas[k // n_rows]
    eyes = np.asarray(centre, float) + spherical_to_cartesian(radius_m, phi, theta)
    return eyes, phi, theta


def hemisphere_grid_poses(centre: np.ndarray, target: np.ndarray | None = None, **grid_kwargs
                          ) -> np.ndarray:
    """Poses (K,4,4) of `hemisphere_grid(centre, **grid_kwargs)` looking at `target` (default: centre)."""
    eyes, _, _ = hemisphere_grid(centre, **grid_kwargs)
    return look_at_batch(eyes, np.asarray(centre if target is None else target, float))


def top_down_pose(centre: np.ndarray, radius_m: float = VIEW_RADIUS_M) -> np.ndarray:
    """The straight-down view from `radius_m` above `centre` (the first view of an even-space run)."""
    c = np.asarray(centre, float)
    return look_at_batch((c + [0.0, 0.0, radius_m])[None], c)[0]

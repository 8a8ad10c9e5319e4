"""Point-count standardisation: linear-interpolation upsampling and FPS/upsampling to exactly N points."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.fps import farthest_point_sampling
from sempnbv_cli.geometry.pointsets import select_points
from sempnbv_cli.geometry.types import LabeledPoints


def interpolate_upsample_xyz(xyz: np.ndarray, n_points: int, rng: np.random.Generator,
                             k_neighbours: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Grow xyz (N,3) to exactly `n_points` (≥ N) points: the originals first, then new points on
    segments between random pairs (i, j), i uniform over the points and j uniform among i's
    `k_neighbours` nearest neighbours, at a uniform position t ∈ [0, 1).

    Returns (xyz_out (n_points,3) float32, source (n_points,) int64: the input point each output point
    takes its labels from, i.e. the nearer end of its segment). With one input point, it is repeated."""
    xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    n = len(xyz)
    if n == 0:
        raise ValueError("interpolate_upsample_xyz: empty point cloud")
    if n_points < n:
        raise ValueError(f"interpolate_upsample_xyz: n_points {n_points} < {n} input points")
    m = n_points - n
    src = np.arange(n_points, dtype=np.int64)
    if m == 0:
        return xyz.copy(), src
    i = rng.integers(0, n, m)
    if n == 1:
        src[n:] = 0
        return np.repeat(xyz, n_points, axis=0), src
    from scipy.spatial import cKDTree

    k = int(min(max(k_neighbours, 1), n - 1))
    _, nbr = cKDTree(xyz).query(xyz, k=k + 1)          # column 0 is (usually) the point itself
    nbr = nbr.reshape(n, k + 1)
    j = nbr[i, 1 + rng.integers(0, k, m)]
    t = rng.random(m, dtype=np.float32)[:, None]
    new = xyz[i] + t * (xyz[j] - xyz[i])
    src[n:] = np.where(t[:, 0] < 0.5, i, j)
    return np.concatenate([xyz, new]), src


def upsample_points(points: LabeledPoints, n_points: int, rng: np.random.Generator,
                    k_neighbours: int = 4) -> LabeledPoints:
    """LabeledPoints grown to exactly `n_points` by interpolate_upsample_xyz; new points take the labels
    (and rgb) of the nearer segment end."""
    xyz, src = interpolate_upsample_xyz(points.xyz, n_points, rng, k_neighbours)
    rgb = points.rgb[src] if points.rgb is not None else None
    return LabeledPoints(xyz, points.semantic[src], points.instance[src], rgb)


def resample_to_n(points: LabeledPoints, n_points: int, rng: np.random.Generator,
                  k_neighbours: int = 4) -> LabeledPoints:
    """Exactly `n_points` points: FPS (from index 0) if there are more, interpolation upsampling if
    fewer, unchanged if equal."""
    n = len(points)
    if n > n_points:
        return select_points(points, farthest_point_sampling(points.xyz, n_points))
    if n < n_points:
        return upsample_points(points, n_points, rng, k_neighbours)
    return points

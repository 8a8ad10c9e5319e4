"""Hidden point removal (HPR; Katz, Tal, Basri, SIGGRAPH 2007) with Open3D's semantics, on scipy's Qhull.

Open3D's `PointCloud.hidden_point_removal(camera, radius)` translates the cloud so the camera is the origin,
flips every point q across the sphere of radius R (q' = q·(2R/‖q‖ − 1), so ‖q'‖ = 2R − ‖q‖), appends the
origin and takes the convex hull (`Qhull::ComputeConvexHull`, options "Qt"; "QJ" only with joggle_inputs). The
visible points are the hull vertices other than the origin. R is an absolute flip radius in the cloud's units
(visibility depends only on R/‖q‖); it must be positive. scipy's `ConvexHull` always adds "Qt", so the numpy
flip below followed by scipy's hull gives the same vertex set (docs/planners.md, HPR).

Speed: hulls are the whole cost (≈ 2–4 µs per hull vertex; the flip is < 1 ms for 16k points). We first
run Qhull with "Q0" (no facet merging, ≈ 15–20 % cheaper). On the random, plant-like and planner clouds of
the tests and benchmark it gives exactly Open3D's vertex set; where Qhull meets a precision problem without
merging it raises, and the hull is recomputed with the default options, i.e. Open3D's ("Qt"). Regular grids
of points do that (symmetric quadruples are coplanar after the flip), so `HPRCache` and
`hidden_point_removal_many` stop trying "Q0" on a cloud once it failed.

Caveats: exact duplicate points give only one hull vertex (deduplicate or voxelise first); a point exactly
at the camera has no flip and is reported visible; if the default hull fails too (fewer than 4 points, flat
input), it is retried with "QJ" (Open3D's joggle_inputs), and if that fails every point is reported visible
(docs/planners.md, HPR).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import ConvexHull, QhullError

#: Qhull options tried in order: no merging (fast), scipy's default = Open3D's "Qt", joggled (Open3D's
#: joggle_inputs). scipy adds "Qt" to each.
FAST_OPTIONS = "Q0"
EXACT_OPTIONS = ""
JOGGLE_OPTIONS = "QJ"
#: Points closer than this to the camera (in the cloud's units) are not flipped and count as visible.
AT_CAMERA_TOL = 1e-12


def camera_frame_vectors(points_xyz: np.ndarray, camera_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera-centred vectors q = p − C (N,3) float64 and their norms ‖q‖ (N,) float64."""
    q = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3) - np.asarray(camera_xyz, dtype=np.float64)
    return q, np.sqrt(np.einsum("ij,ij->i", q, q))


def spherical_flip(q: np.ndarray, norms: np.ndarray, radius_m: float) -> np.ndarray:
    """Flipped points q' = q·(2R/‖q‖ − 1) (N,3) float64 of camera-centred q (N,3) with norms (N,) (> 0)."""
    return q * (2.0 * radius_m / norms - 1.0)[:, None]


def hull_vertices(points: np.ndarray, try_fast: bool = True) -> tuple[np.ndarray, bool]:
    """Sorted vertex indices (int64) of the 3-D convex hull of points (M,3) float64, and whether the fast
    "Q0" hull succeeded. Tries "Q0" (if try_fast), then the default "Qt", then "QJ"; if all fail, returns all
    indices (the caller treats them as visible)."""
    options = (FAST_OPTIONS, EXACT_OPTIONS, JOGGLE_OPTIONS) if try_fast else (EXACT_OPTIONS, JOGGLE_OPTIONS)
    for opt in options:
        try:
            hull = ConvexHull(points, qhull_options=opt or None)
        except (QhullError, ValueError):
            continue
        return np.sort(hull.vertices).astype(np.int64), opt == FAST_OPTIONS
    return np.arange(len(points), dtype=np.int64), False


def _visible_from_flip(q: np.ndarray, norms: np.ndarray, radius_m: float, try_fast: bool = True
                       ) -> tuple[np.ndarray, bool]:
    """HPR indices from camera-centred vectors q (N,3) and norms (N,), and whether the fast hull worked."""
    at_camera = norms <= AT_CAMERA_TOL
    if at_camera.any():
        keep = np.flatnonzero(~at_camera)
        vis, fast = _visible_from_flip(q[keep], norms[keep], radius_m, try_fast)
        return np.union1d(keep[vis], np.flatnonzero(at_camera)).astype(np.int64), fast
    n = len(q)
    if n == 0:
        return np.zeros(0, dtype=np.int64), try_fast
    flipped = np.empty((n + 1, 3))
    flipped[:n] = spherical_flip(q, norms, radius_m)
    flipped[n] = 0.0                                    # the camera: Open3D appends the origin to the hull
    v, fast = hull_vertices(flipped, try_fast)
    return v[v < n], fast


def _check_radius(radius_m: float) -> float:
    r = float(radius_m)
    if not (r > 0.0 and np.isfinite(r)):
        raise ValueError(f"hidden_point_removal: radius_m must be positive and finite, got {radius_m}")
    return r


def hidden_point_removal(points_xyz: np.ndarray, camera_xyz: np.ndarray, radius_m: float) -> np.ndarray:
    """Indices (sorted, int64) of the points (N,3) visible from camera (3,) by HPR with flip radius
    `radius_m` (absolute, same units as the points). Equals Open3D's `hidden_point_removal(camera, radius)[1]`
    as a set. ValueError if radius_m ≤ 0."""
    r = _check_radius(radius_m)
    q, norms = camera_frame_vectors(points_xyz, camera_xyz)
    return _visible_from_flip(q, norms, r)[0]


def hidden_point_removal_many(points_xyz: np.ndarray, cameras_xyz: np.ndarray,
                              radii_m: Sequence[float] | np.ndarray) -> list[np.ndarray]:
    """HPR of one cloud (N,3) for many (camera, radius) pairs: cameras (V,3), radii (V,). Returns V sorted
    int64 index arrays, as `hidden_point_removal` would. The camera-centred vectors and norms are computed
    once per distinct camera, so each further radius costs one multiply plus its hull."""
    cams = np.asarray(cameras_xyz, dtype=np.float64).reshape(-1, 3)
    radii = [_check_radius(r) for r in np.broadcast_to(np.asarray(radii_m, dtype=np.float64), (len(cams),))]
    pts = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    ucams, inverse = np.unique(cams, axis=0, return_inverse=True)
    frames = [camera_frame_vectors(pts, c) for c in ucams]
    out, try_fast = [], True
    for k, r in zip(inverse.reshape(-1), radii):
        vis, try_fast = _visible_from_flip(*frames[k], r, try_fast)
        out.append(vis)
    return out


class HPRCache:
    """Visible sets of one fixed cloud (N,3) from a fixed list of views, memoised per (view index, radius):
    the radius searches revisit radii. Counts the hulls computed; stops trying the fast hull once it failed."""

    def __init__(self, points_xyz: np.ndarray, cameras_xyz: np.ndarray) -> None:
        self.points_xyz = np.ascontiguousarray(points_xyz, dtype=np.float64).reshape(-1, 3)
        self.cameras_xyz = np.asarray(cameras_xyz, dtype=np.float64).reshape(-1, 3)
        self._frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._visible: dict[tuple[int, float], np.ndarray] = {}
        self.n_hulls = 0
        self.try_fast = True

    def visible(self, view: int, radius_m: float) -> np.ndarray:
        """Sorted int64 indices of the cloud's points visible from view `view` at flip radius `radius_m`."""
        key = (int(view), float(radius_m))
        hit = self._visible.get(key)
        if hit is not None:
            return hit
        r = _check_radius(radius_m)
        if key[0] not in self._frames:
            self._frames[key[0]] = camera_frame_vectors(self.points_xyz, self.cameras_xyz[key[0]])
        out, self.try_fast = _visible_from_flip(*self._frames[key[0]], r, self.try_fast)
        self.n_hulls += 1
        self._visible[key] = out
        return out

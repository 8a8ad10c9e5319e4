"""A world-anchored voxel grid: voxel index = floor(xyz / voxel_m), independent of the cloud's bounds.

Because the grid origin is the world origin, adding far-away points never changes the voxels of the
others (unlike Open3D's legacy VoxelGrid, anchored at the current cloud's min bound), so counts of observed
voxels only grow as frames are fused. Keys pack the three int indices into one int64 (21 bits per axis,
±2^20 voxels: ±1 km at 1 mm).
"""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LabeledPoints

#: Voxel (m) of the neighbours' obstacle points that fusion hands the planners (one point per voxel): clearance
#: and the occlusion of a simulated capture need no finer grid.
OBSTACLE_VOXEL_M = 0.005

_BITS = 21
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1


def voxel_indices(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """Integer voxel indices (N,3) int64 = floor(xyz / voxel_m), xyz (N,3) m (computed in float64)."""
    return np.floor(np.asarray(xyz, dtype=np.float64).reshape(-1, 3) / voxel_m).astype(np.int64)


def pack_voxel_indices(ijk: np.ndarray) -> np.ndarray:
    """One int64 key per voxel index row (N,3); raises ValueError outside ±2^20."""
    ijk = np.asarray(ijk, dtype=np.int64).reshape(-1, 3)
    if len(ijk) and (ijk.min() < -_OFFSET or ijk.max() >= _OFFSET):
        raise ValueError("voxel index out of the packable range (±2^20 voxels per axis)")
    s = ijk + _OFFSET
    return (s[:, 0] << (2 * _BITS)) | (s[:, 1] << _BITS) | s[:, 2]


def unpack_voxel_keys(keys: np.ndarray) -> np.ndarray:
    """Inverse of pack_voxel_indices: (N,) int64 → (N,3) int64."""
    k = np.asarray(keys, dtype=np.int64)
    return np.stack([(k >> (2 * _BITS)) & _MASK, (k >> _BITS) & _MASK, k & _MASK], axis=1) - _OFFSET


def voxel_keys(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """Packed world-anchored voxel keys (N,) int64 of points (N,3) m."""
    return pack_voxel_indices(voxel_indices(xyz, voxel_m))


def voxel_centres(keys: np.ndarray, voxel_m: float) -> np.ndarray:
    """Centres (N,3) float64 m of the voxels with these keys."""
    return (unpack_voxel_keys(keys) + 0.5) * voxel_m


def unique_voxel_keys(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """Sorted unique keys of the voxels occupied by the points."""
    return np.unique(voxel_keys(xyz, voxel_m))


def first_per_voxel(xyz: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices (V,) int64 of the first point (in order) of each `voxel_m` voxel of xyz (N,3) m, in voxel-key
    order: a deterministic one-point-per-voxel subsample that keeps real points."""
    return np.unique(voxel_keys(xyz, voxel_m), return_index=True)[1]


def count_unique_voxels(xyz: np.ndarray, voxel_m: float) -> int:
    """Number of distinct world-anchored voxels occupied by the points (the paper's "observed points")."""
    return len(unique_voxel_keys(xyz, voxel_m))


#: Above this many (group, value) cells the majority vote sorts instead of counting in a dense table.
_DENSE_VOTES = 1 << 24


def majority_per_group(inverse: np.ndarray, values: np.ndarray, n_groups: int) -> np.ndarray:
    """Most frequent value per group (ties → the smallest value; 0 for an empty group); inverse (N,) in
    [0, n_groups), values (N,) non-negative integers. Returns (n_groups,) of values' dtype."""
    vmax = int(values.max()) + 1 if len(values) else 1
    pair = inverse.astype(np.int64) * vmax + values.astype(np.int64)
    if n_groups * vmax <= _DENSE_VOTES:      # few labels (organs): one bincount, argmax takes the first maximum
        votes = np.bincount(pair, minlength=n_groups * vmax).reshape(n_groups, vmax)
        return np.argmax(votes, axis=1).astype(values.dtype)
    upair, counts = np.unique(pair, return_counts=True)
    group, val = upair // vmax, upair % vmax
    order = np.lexsort((val, -counts, group))       # by group, then count desc, then value asc
    g_sorted = group[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = g_sorted[1:] != g_sorted[:-1]
    out = np.zeros(n_groups, dtype=values.dtype)
    out[g_sorted[first]] = val[order][first]
    return out


def voxel_downsample(points: LabeledPoints, voxel_m: float, label_mode: str = "majority",
                     position: str = "centroid", return_inverse: bool = False
                     ) -> LabeledPoints | tuple[LabeledPoints, np.ndarray]:
    """One point per occupied world-anchored voxel, in ascending key order.

    position: "centroid" (mean of the voxel's points) or "centre" (the voxel centre).
    label_mode: "majority" (most frequent semantic and instance label per voxel, ties → smallest id) or
    "first" (labels of the first input point in the voxel). rgb (if any) is averaged.
    With return_inverse, also the voxel (output row) of every input point, (N,) int64."""
    if label_mode not in ("majority", "first"):
        raise ValueError(f"label_mode must be 'majority' or 'first', not {label_mode!r}")
    if position not in ("centroid", "centre"):
        raise ValueError(f"position must be 'centroid' or 'centre', not {position!r}")
    keys = voxel_keys(points.xyz, voxel_m)
    ukeys, first_idx, inverse = np.unique(keys, return_index=True, return_inverse=True)
    n = len(ukeys)
    if position == "centre":
        xyz = voxel_centres(ukeys, voxel_m)
    else:
        counts = np.bincount(inverse, minlength=n).astype(np.float64)
        p = points.xyz.astype(np.float64)
        xyz = np.stack([np.bincount(inverse, p[:, i], n) for i in range(3)], axis=1) / counts[:, None]
    if label_mode == "first":
        sem, ins = points.semantic[first_idx], points.instance[first_idx]
    else:
        sem = majority_per_group(inverse, points.semantic, n)
        ins = majority_per_group(inverse, points.instance, n)
    rgb = None
    if points.rgb is not None:
        counts = np.bincount(inverse, minlength=n).astype(np.float64)
        c = points.rgb.astype(np.float64)
        rgb = np.stack([np.bincount(inverse, c[:, i], n) for i in range(3)], axis=1) / counts[:, None]
        rgb = np.clip(np.rint(rgb), 0, 255)
    out = LabeledPoints(xyz, sem, ins, rgb)
    return (out, inverse) if return_inverse else out


class VoxelSet:
    """A growing set of occupied world-anchored voxels (sorted unique int64 keys) at one voxel size."""

    def __init__(self, voxel_m: float, xyz: np.ndarray | None = None) -> None:
        self.voxel_m = float(voxel_m)
        self.keys = np.zeros(0, dtype=np.int64)
        if xyz is not None:
            self.add(xyz)

    def __len__(self) -> int:
        return len(self.keys)

    def add(self, xyz: np.ndarray) -> int:
        """Add points (N,3) m; returns how many voxels were new."""
        k = unique_voxel_keys(xyz, self.voxel_m)
        before = len(self.keys)
        self.keys = np.union1d(self.keys, k)
        return len(self.keys) - before

    def new_count(self, xyz: np.ndarray) -> int:
        """How many voxels the points would add (the set is not changed)."""
        k = unique_voxel_keys(xyz, self.voxel_m)
        return int(len(k) - np.isin(k, self.keys, assume_unique=True).sum())

    def contains(self, xyz: np.ndarray) -> np.ndarray:
        """(N,) bool: is each point's voxel in the set."""
        k = voxel_keys(xyz, self.voxel_m)
        pos = np.searchsorted(self.keys, k)
        pos = np.minimum(pos, max(len(self.keys) - 1, 0))
        return (self.keys[pos] == k) if len(self.keys) else np.zeros(len(k), dtype=bool)

    def intersection_count(self, other: VoxelSet) -> int:
        """|self ∩ other| (same voxel size required)."""
        if abs(other.voxel_m - self.voxel_m) > 1e-12:
            raise ValueError("VoxelSet.intersection_count: different voxel sizes")
        return len(np.intersect1d(self.keys, other.keys, assume_unique=True))

    def centres(self) -> np.ndarray:
        """Voxel centres (N,3) float64 m."""
        return voxel_centres(self.keys, self.voxel_m)

"""The fused target cloud of an episode: captures accumulated in the world frame on a 1 mm voxel grid.

One point per occupied world-anchored voxel (geometry.voxels): the centroid of every point that fell into it
over all frames, and the organ label most of them carried (ties → the smaller id), so a voxel's label does not
depend on the order or grouping of the frames. This is the authors' "1 mm voxel downsample after every image",
without their per-cloud grid anchoring.

Multi-view consistency (stereo depth, `min_views` > 1): each `add` is one view, and a voxel is kept only once
`min_views` distinct views have put a point into its coarser world-anchored consistency cell
(`consistency_voxel_m`): depth noise and flying pixels rarely land in the same place from two viewpoints, while
true surface does. The labels still come from every point of the voxel. With `min_views` 1 every voxel is kept
and the cloud does not depend on how points are grouped into frames.
"""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.geometry.voxels import voxel_centres, voxel_keys

#: Semantic ids counted per voxel (0 background … 3 flower).
N_LABELS = 4


class FusedCloud:
    """Accumulates labelled world-frame points (one instance) on a world-anchored grid of `voxel_m`; with
    `min_views` > 1 only the voxels whose `consistency_voxel_m` cell that many views agree on are kept."""

    def __init__(self, voxel_m: float, instance: int, min_views: int = 1, consistency_voxel_m: float = 0.004) -> None:
        self.voxel_m = float(voxel_m)
        self.instance = int(instance)
        self.min_views = int(min_views)
        self.consistency_voxel_m = float(consistency_voxel_m)
        self.keys = np.zeros(0, np.int64)              # (M,) sorted unique voxel keys
        self._sum_xyz = np.zeros((0, 3), np.float64)   # (M,3) sum of the points per voxel
        self._votes = np.zeros((0, N_LABELS), np.int64)  # (M,4) points per semantic label per voxel
        self._cells = np.zeros(0, np.int64)            # (C,) sorted unique consistency-cell keys
        self._cell_views = np.zeros(0, np.int64)       # (C,) distinct views that hit each cell
        self._kept = np.zeros(0, bool)                 # (M,) voxel passed the multi-view test

    def __len__(self) -> int:
        """Kept voxels."""
        return int(self._kept.sum())

    def _cells_of(self, keys: np.ndarray) -> np.ndarray:
        """Consistency-cell keys (M,) int64 of voxel keys (M,) (the cell holding each voxel's centre)."""
        return voxel_keys(voxel_centres(keys, self.voxel_m), self.consistency_voxel_m)

    def _count_views(self, keys: np.ndarray) -> None:
        """One more view for every consistency cell that this view's voxel keys (N,) fall into."""
        cells = np.unique(self._cells_of(np.unique(keys)))
        merged = np.union1d(self._cells, cells)
        views = np.zeros(len(merged), np.int64)
        views[np.searchsorted(merged, self._cells)] = self._cell_views
        views[np.searchsorted(merged, cells)] += 1
        self._cells, self._cell_views = merged, views

    def _passes(self, keys: np.ndarray) -> np.ndarray:
        """(M,) bool: the voxels of `keys` whose consistency cell has been seen by ≥ min_views views."""
        if self.min_views <= 1:
            return np.ones(len(keys), bool)
        if len(self._cells) == 0:
            return np.zeros(len(keys), bool)
        cells = self._cells_of(keys)
        at = np.minimum(np.searchsorted(self._cells, cells), len(self._cells) - 1)
        return (self._cells[at] == cells) & (self._cell_views[at] >= self.min_views)

    def add(self, points: LabeledPoints) -> int:
        """Fuse a frame's (a view's) points; returns how many voxels were newly kept."""
        return len(self.add_view(points))

    def add_view(self, points: LabeledPoints) -> LabeledPoints:
        """Fuse one view's points (N,) world frame; returns the voxels kept for the first time (centroids and
        labels as they are now), in ascending key order."""
        if len(points) == 0:
            return self._select(np.zeros(0, np.int64))
        k = voxel_keys(points.xyz, self.voxel_m)
        keys, inv = np.unique(np.concatenate([self.keys, k]), return_inverse=True)
        m = len(keys)
        old, new = inv[:len(self.keys)], inv[len(self.keys):]
        xyz = points.xyz.astype(np.float64)
        sum_xyz = np.zeros((m, 3))
        sum_xyz[old] = self._sum_xyz
        sum_xyz += np.stack([np.bincount(new, xyz[:, i], m) for i in range(3)], axis=1)
        votes = np.zeros((m, N_LABELS), np.int64)
        votes[old] = self._votes
        sem = np.minimum(points.semantic.astype(np.int64), N_LABELS - 1)
        votes += np.bincount(new * N_LABELS + sem, minlength=m * N_LABELS).reshape(m, N_LABELS)
        was_kept = np.zeros(m, bool)
        was_kept[old] = self._kept
        self.keys, self._sum_xyz, self._votes = keys, sum_xyz, votes
        if self.min_views > 1:
            self._count_views(k)
        self._kept = self._passes(keys)
        return self._select(np.flatnonzero(self._kept & ~was_kept))

    def _select(self, rows: np.ndarray) -> LabeledPoints:
        """The voxels at `rows` (R,) int: centroids, majority labels (ties → the smaller id), the instance."""
        votes = self._votes[rows]
        xyz = self._sum_xyz[rows] / np.maximum(votes.sum(axis=1), 1)[:, None]
        semantic = np.argmax(votes, axis=1).astype(np.uint8)   # argmax takes the first maximum
        return LabeledPoints(xyz, semantic, np.full(len(xyz), self.instance, np.uint16))

    def points(self, kept_only: bool = True) -> LabeledPoints:
        """The fused cloud (M,) of the kept voxels (every voxel with kept_only False) in ascending voxel-key
        order: centroids, majority labels, the instance id."""
        return self._select(np.flatnonzero(self._kept) if kept_only else np.arange(len(self.keys)))

    def observed(self) -> LabeledPoints:
        """What a planner sees: the kept voxels, or, before any two views agree on anything (multi-view
        consistency), every voxel of the first view."""
        return self.points(kept_only=bool(len(self)))

    def state(self) -> dict[str, np.ndarray]:
        """The accumulators (keys (M,) int64, sum_xyz (M,3) float64, votes (M,4) int64, and the multi-view
        counts: cells (C,), cell_views (C,), kept (M,) bool), to save and restore exactly (robot sessions)."""
        return {"keys": self.keys, "sum_xyz": self._sum_xyz, "votes": self._votes, "cells": self._cells,
                "cell_views": self._cell_views, "kept": self._kept}

    @classmethod
    def from_state(cls, voxel_m: float, instance: int, state: dict[str, np.ndarray], min_views: int = 1,
                   consistency_voxel_m: float = 0.004) -> FusedCloud:
        """The cloud that `state()` saved: adding the same frames afterwards gives the same bits."""
        cloud = cls(voxel_m, instance, min_views, consistency_voxel_m)
        cloud.keys = np.asarray(state["keys"], np.int64)
        cloud._sum_xyz = np.asarray(state["sum_xyz"], np.float64).reshape(-1, 3)
        cloud._votes = np.asarray(state["votes"], np.int64).reshape(-1, N_LABELS)
        cloud._cells = np.asarray(state.get("cells", np.zeros(0)), np.int64)
        cloud._cell_views = np.asarray(state.get("cell_views", np.zeros(0)), np.int64)
        cloud._kept = (np.asarray(state["kept"], bool) if "kept" in state else np.ones(len(cloud.keys), bool))
        return cloud

"""The fused target cloud of an episode: captures accumulated in the world frame on a 1 mm voxel grid.

One point per occupied world-anchored voxel (geometry.voxels): the centroid of every point that fell into it
over all frames, and the organ label most of them carried (ties → the smaller id), so a voxel's label does not
depend on the order or grouping of the frames. This is the authors' "1 mm voxel downsample after every image",
without their per-cloud grid anchoring.
"""

from __future__ import annotations

import numpy as np

from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.geometry.voxels import voxel_keys

#: Semantic ids counted per voxel (0 background … 3 flower).
N_LABELS = 4


class FusedCloud:
    """Accumulates labelled world-frame points (one instance) on a world-anchored grid of `voxel_m`."""

    def __init__(self, voxel_m: float, instance: int) -> None:
        self.voxel_m = float(voxel_m)
        self.instance = int(instance)
        self.keys = np.zeros(0, np.int64)              # (M,) sorted unique voxel keys
        self._sum_xyz = np.zeros((0, 3), np.float64)   # (M,3) sum of the points per voxel
        self._votes = np.zeros((0, N_LABELS), np.int64)  # (M,4) points per semantic label per voxel

    def __len__(self) -> int:
        return len(self.keys)

    def add(self, points: LabeledPoints) -> int:
        """Fuse a frame's points; returns how many voxels were new."""
        if len(points) == 0:
            return 0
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
        added = m - len(self.keys)
        self.keys, self._sum_xyz, self._votes = keys, sum_xyz, votes
        return added

    def points(self) -> LabeledPoints:
        """The fused cloud (M,) in ascending voxel-key order: centroids, majority labels, the instance id."""
        counts = self._votes.sum(axis=1)
        xyz = self._sum_xyz / np.maximum(counts, 1)[:, None]
        semantic = np.argmax(self._votes, axis=1).astype(np.uint8)   # argmax takes the first maximum
        return LabeledPoints(xyz, semantic, np.full(len(xyz), self.instance, np.uint16))

    def state(self) -> dict[str, np.ndarray]:
        """The accumulators (keys (M,) int64, sum_xyz (M,3) float64, votes (M,4) int64), to save and restore
        exactly (robot sessions)."""
        return {"keys": self.keys, "sum_xyz": self._sum_xyz, "votes": self._votes}

    @classmethod
    def from_state(cls, voxel_m: float, instance: int, state: dict[str, np.ndarray]) -> FusedCloud:
        """The cloud that `state()` saved: adding the same frames afterwards gives the same bits."""
        cloud = cls(voxel_m, instance)
        cloud.keys = np.asarray(state["keys"], np.int64)
        cloud._sum_xyz = np.asarray(state["sum_xyz"], np.float64).reshape(-1, 3)
        cloud._votes = np.asarray(state["votes"], np.int64).reshape(-1, N_LABELS)
        return cloud

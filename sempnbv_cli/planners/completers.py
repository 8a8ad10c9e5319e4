"""The completion ablation: what stands in for P_p (`--completer model|truth|none`, or a spec suffix `whole/truth`).

- `model`: the completion checkpoint (`models.completion.Completer`);
- `truth`: dense samples of the target's true surface (one per 2 mm voxel), so that a planner is scored as if
  completion were perfect. For an organ's cloud (SemP-NBV's segments) it is that organ's true surface;
- `none`: the observed input itself, so that nothing is predicted new.
All three have the `predict(points_xyz (N,3) m world, organ=None) → (P,3) float32 m world` method the planners
call; `organ` (1 stem, 2 leaf, 3 flower) says that the input is one organ's cloud. It is explicit because no
share of the input can tell: a whole plant's input may hold under 1 % stem points (or none yet) while an
organ's own segment may hold over 10 % of points nearest another organ at the junctions.
`truth` also knows the organs of its surface (`organs(xyz)`), which SimNBV can use with `sim_organ_source:
completer`: the ablation of a completion that predicts organ labels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.geometry.voxels import first_per_voxel
from sempnbv_cli.planners import COMPLETER_MODES

#: Voxel (m) of the true stand-in: one true sample per voxel of the coverage metric's 2 mm.
TRUTH_VOXEL_M = 0.002


class TruthCompleter:
    """P_p = the target's true surface at the metric's resolution: one true sample per 2 mm voxel (the first of
    each voxel in the samples' order), of the whole plant, or of one organ for an organ's cloud."""

    name = "truth"

    def __init__(self, surface: LabeledPoints, voxel_m: float = TRUTH_VOXEL_M) -> None:
        xyz = np.asarray(surface.xyz, np.float64).reshape(-1, 3)
        semantic = np.asarray(surface.semantic).reshape(-1)
        self.surface_xyz = xyz[first_per_voxel(xyz, voxel_m)].astype(np.float32)
        #: per organ id: its own samples, one per voxel (voxels shared with another organ stay in both)
        self.organ_xyz = {}
        for label in np.unique(semantic):
            own = xyz[semantic == label]
            self.organ_xyz[int(label)] = own[first_per_voxel(own, voxel_m)].astype(np.float32)
        self._organ_tree: tuple[cKDTree, np.ndarray] | None = None

    def organs(self, points_xyz: np.ndarray) -> np.ndarray:
        """The organ id (N,) int64 of each point (N,3) m: that of its nearest true sample (of `organ_xyz`)."""
        if self._organ_tree is None:
            labels = np.concatenate([np.full(len(v), k, np.int64) for k, v in self.organ_xyz.items()])
            self._organ_tree = (cKDTree(np.vstack(list(self.organ_xyz.values()))), labels)
        tree, labels = self._organ_tree
        pts = np.asarray(points_xyz, np.float64).reshape(-1, 3)
        return labels[tree.query(pts)[1]] if len(pts) else np.zeros(0, np.int64)

    def predict(self, points_xyz: np.ndarray, organ: int | None = None) -> np.ndarray:
        if organ is None:
            return self.surface_xyz.copy()
        return self.organ_xyz.get(int(organ), np.zeros((0, 3), np.float32)).copy()


class ObservedCompleter:
    """P_p = the input: no point is predicted new."""

    name = "none"

    def predict(self, points_xyz: np.ndarray, organ: int | None = None) -> np.ndarray:
        return np.asarray(points_xyz, np.float32).reshape(-1, 3).copy()


def make_completer(mode: str, ckpt: str | Path | None, device: str, threads: int, surface: LabeledPoints | None
                   ) -> Any:
    """The completer of `mode`: the checkpoint's model, the true `surface` (the target's GT samples) or none."""
    if mode == "model":
        from sempnbv_cli.models.completion.inference import Completer

        return Completer.from_checkpoint(ckpt, device, threads)
    if mode == "truth":
        if surface is None:
            raise ValueError("completer truth needs the target's surface samples")
        return TruthCompleter(surface)
    if mode == "none":
        return ObservedCompleter()
    raise ValueError(f"unknown completer {mode!r}; expected one of {', '.join(COMPLETER_MODES)}")

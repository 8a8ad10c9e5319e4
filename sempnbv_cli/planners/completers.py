"""The completion ablation: what stands in for P_p (`--completer model|truth|none`, or a spec suffix `whole/truth`).

- `model`: the completion checkpoint (`models.completion.Completer`);
- `truth`: dense samples of the target's true surface, so that a planner is scored as if completion were
  perfect. For an organ's cloud (SemP-NBV) it is that organ's true surface: the organs that the input's
  nearest true samples carry (each at least `ORGAN_SHARE` of the input) are returned;
- `none`: the observed input itself, so that nothing is predicted new.
All three have the `predict(points_xyz (N,3) m world) → (P,3) float32 m world` method the planners call.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.planners import COMPLETER_MODES

#: Points a stand-in returns, as the shipped model's output.
OUTPUT_POINTS = 16384
#: An organ is in the input when at least this share of its points lies nearest to that organ's true surface.
ORGAN_SHARE = 0.05


class TruthCompleter:
    """P_p = an even, fixed subsample of the target's true surface samples (the organs of the input)."""

    name = "truth"

    def __init__(self, surface: LabeledPoints, n_points: int = OUTPUT_POINTS, seed: int = 0) -> None:
        xyz = np.asarray(surface.xyz, np.float64)
        keep = np.sort(np.random.default_rng(seed).permutation(len(xyz))[:n_points])
        self.surface_xyz = xyz[keep].astype(np.float32)
        self.surface_semantic = np.asarray(surface.semantic)[keep]
        self._tree = cKDTree(xyz)
        self._all_semantic = np.asarray(surface.semantic)

    def predict(self, points_xyz: np.ndarray) -> np.ndarray:
        xyz = np.asarray(points_xyz, np.float64).reshape(-1, 3)
        if len(xyz) == 0:
            return self.surface_xyz.copy()
        near = self._all_semantic[self._tree.query(xyz)[1]]
        labels = [lab for lab in np.unique(near) if np.mean(near == lab) >= ORGAN_SHARE]
        return self.surface_xyz[np.isin(self.surface_semantic, labels)].copy()


class ObservedCompleter:
    """P_p = the input: no point is predicted new."""

    name = "none"

    def predict(self, points_xyz: np.ndarray) -> np.ndarray:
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

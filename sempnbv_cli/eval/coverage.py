"""Per-view reconstruction metrics on the world-anchored voxel grid (docs/evaluation.md).

Voxel index = floor(xyz / v) with the world origin as grid origin, so adding far-away points never changes
the counts inside a region and the observed set only grows as views are fused. Per voxel size v (keys end
in `voxel_suffix(v)`, e.g. `_2mm`):

- `observed_2mm`: distinct voxels of the fused observed cloud — the paper's "observed points" (Table III);
- `new_2mm`: voxels this view added;
- `coverage_2mm`: |observed ∩ GT| / |GT|, GT = voxels of dense surface samples of the target mesh;
- `coverage_visible_2mm`: the same over the GT voxels visible from at least one candidate pose (when given);
- `efficiency_2mm`: the paper's Fig. 6 (right) efficiency, "the ratio of observed plant pixels being new
  points for each image iteration": new observed points of view t ÷ plant pixels of view t, i.e.
  (observed_v(t) − observed_v(t−1)) / n_pixels(t). The paper plots it from the second view on (see
  `summary.mean_efficiency`); its negative values came from a per-cloud voxel anchor, which cannot happen
  here. A view without plant pixels has efficiency 0.

- `precision_2mm`: the share of the fused cloud's points within τ = v of the true surface (Tanks and Temples /
  DTU precision; one point per 1 mm fused voxel, its first point, against the dense GT surface samples, whose
  spacing of < 1 mm is the distance's resolution);
- `fscore_2mm`: 2PR / (P + R) with P = precision_2mm and R = coverage_2mm (the recall);
- `coverage_stem_2mm`, `coverage_leaf_2mm`, `coverage_flower_2mm`: coverage of each organ's GT voxels (when
  GT labels are given; only organs the plant has).

Plus `new_points`: new 1 mm voxels this view (the fused cloud's resolution), and `n_pixels`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM
from sempnbv_cli.geometry.voxels import unique_voxel_keys, voxel_keys

#: Voxel sizes of the paper's evaluation (2 mm small features, 5 mm large features), m.
METRIC_VOXELS_M = (0.002, 0.005)
#: Resolution of the fused cloud, for `new_points`.
FUSE_VOXEL_M = 0.001
#: Organ ids and names of the per-organ coverage columns.
ORGAN_NAMES = {STEM: "stem", LEAF: "leaf", FLOWER: "flower"}


def voxel_suffix(voxel_m: float) -> str:
    """Metric key suffix for a voxel size: 0.002 → '2mm', 0.0025 → '2.5mm'."""
    mm = voxel_m * 1000.0
    return f"{round(mm)}mm" if abs(mm - round(mm)) < 1e-9 else f"{mm:g}mm"


def _insert_new(keys: np.ndarray, store: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(new keys not in the sorted `store`, updated sorted store) for sorted unique `keys`."""
    new = keys[~np.isin(keys, store, assume_unique=True)]
    return new, np.union1d(store, new)


class CoverageTracker:
    """Fuses views into world-anchored voxel sets and reports the metrics above after each view.

    gt_xyz (M,3) m: dense surface samples of the target plant mesh; visible_gt_xyz (V,3) m: GT points seen
    from at least one candidate pose (e.g. the union of the oracle's ground-truth captures), or None;
    gt_semantic (M,) uint8: the samples' organ ids, for per-organ coverage (None: no organ columns)."""

    def __init__(self, gt_xyz: np.ndarray, voxels_m: tuple[float, ...] = METRIC_VOXELS_M,
                 visible_gt_xyz: np.ndarray | None = None, gt_semantic: np.ndarray | None = None) -> None:
        self.voxels_m = tuple(float(v) for v in voxels_m)
        if len(set(map(voxel_suffix, self.voxels_m))) != len(self.voxels_m):
            raise ValueError(f"CoverageTracker: duplicate voxel sizes {self.voxels_m}")
        self._gt = {v: unique_voxel_keys(gt_xyz, v) for v in self.voxels_m}
        if any(len(k) == 0 for k in self._gt.values()):
            raise ValueError("CoverageTracker: the ground-truth cloud is empty")
        self._visible = None if visible_gt_xyz is None else {
            v: unique_voxel_keys(visible_gt_xyz, v) for v in self.voxels_m}
        self._observed = {v: np.zeros(0, dtype=np.int64) for v in self.voxels_m}
        self._covered = dict.fromkeys(self.voxels_m, 0)
        self._covered_visible = dict.fromkeys(self.voxels_m, 0)
        self._fused = np.zeros(0, dtype=np.int64)
        gt = np.asarray(gt_xyz, dtype=np.float64).reshape(-1, 3)
        self._gt_tree = cKDTree(gt)
        #: per voxel size: fused 1 mm voxels whose point lies within τ of the GT surface
        self._precise = dict.fromkeys(self.voxels_m, 0)
        self._organs: dict[str, dict[float, np.ndarray]] = {}
        if gt_semantic is not None:
            sem = np.asarray(gt_semantic).reshape(-1)
            if len(sem) != len(gt):
                raise ValueError(f"CoverageTracker: {len(sem)} GT labels for {len(gt)} GT samples")
            self._organs = {name: {v: unique_voxel_keys(gt[sem == label], v) for v in self.voxels_m}
                            for label, name in ORGAN_NAMES.items() if np.any(sem == label)}
        self._organ_covered = {name: dict.fromkeys(self.voxels_m, 0) for name in self._organs}
        #: one record per add_view call
        self.history: list[dict] = []

    def gt_voxel_count(self, voxel_m: float) -> int:
        """|GT surface voxels| at this voxel size (the coverage denominator)."""
        return len(self._gt[float(voxel_m)])

    def observed_keys(self, voxel_m: float) -> np.ndarray:
        """Sorted keys of the observed voxels so far at this voxel size."""
        return self._observed[float(voxel_m)].copy()

    def add_view(self, points_xyz: np.ndarray, n_pixels: int | None = None) -> dict:
        """Fuse one view's target-plant points (N,3) m; n_pixels = its plant pixels (default N, one point per
        valid pixel). Returns the metrics after this view (also appended to `history`)."""
        xyz = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
        n_pixels = len(xyz) if n_pixels is None else int(n_pixels)
        keys, first = np.unique(voxel_keys(xyz, FUSE_VOXEL_M), return_index=True)
        is_new = ~np.isin(keys, self._fused, assume_unique=True)
        self._fused = np.union1d(self._fused, keys[is_new])
        dist = self._gt_tree.query(xyz[first[is_new]])[0] if is_new.any() else np.zeros(0)
        record: dict = {"view": len(self.history) + 1, "n_pixels": n_pixels, "new_points": int(is_new.sum())}
        for v in self.voxels_m:
            s = voxel_suffix(v)
            new, self._observed[v] = _insert_new(unique_voxel_keys(xyz, v), self._observed[v])
            self._covered[v] += int(np.isin(new, self._gt[v], assume_unique=True).sum())
            record[f"observed_{s}"] = int(len(self._observed[v]))
            record[f"new_{s}"] = int(len(new))
            record[f"coverage_{s}"] = self._covered[v] / len(self._gt[v])
            if self._visible is not None:
                self._covered_visible[v] += int(np.isin(new, self._visible[v], assume_unique=True).sum())
                record[f"coverage_visible_{s}"] = (self._covered_visible[v] / len(self._visible[v])
                                                   if len(self._visible[v]) else float("nan"))
            record[f"efficiency_{s}"] = len(new) / n_pixels if n_pixels > 0 else 0.0
            self._precise[v] += int(np.sum(dist <= v))
            precision = self._precise[v] / len(self._fused) if len(self._fused) else 0.0
            recall = record[f"coverage_{s}"]
            record[f"precision_{s}"] = precision
            record[f"fscore_{s}"] = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
            for name, gt_keys in self._organs.items():
                if len(gt_keys[v]):
                    self._organ_covered[name][v] += int(np.isin(new, gt_keys[v], assume_unique=True).sum())
                    record[f"coverage_{name}_{s}"] = self._organ_covered[name][v] / len(gt_keys[v])
        self.history.append(record)
        return record


def evaluate_views(gt_xyz: np.ndarray, views_xyz: list[np.ndarray], voxels_m: tuple[float, ...] = METRIC_VOXELS_M,
                   visible_gt_xyz: np.ndarray | None = None, gt_semantic: np.ndarray | None = None) -> list[dict]:
    """Metrics after each of a sequence of views (list of (N_t,3) m clouds): CoverageTracker in one call."""
    tracker = CoverageTracker(gt_xyz, voxels_m, visible_gt_xyz, gt_semantic)
    return [tracker.add_view(v) for v in views_xyz]

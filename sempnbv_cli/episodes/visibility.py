"""Ground truth per (plant, seed): dense surface samples, what the candidate views can see, the greedy bound.

The candidate set is the oracle's: the 80 poses of the paper's 5 × 16 grid at 0.40 m and the top-down view,
all looking at the plant point. Each is rendered once (GT depth, target instance); a GT sample is *visible*
when its voxel at the finest metric size holds a point of some candidate capture (the GT set of
`coverage_visible_*`). The same captures give S_c = voxels(capture c) ∩ GT voxels, from which the greedy
coverage curve (top-down view forced first, then the reachable grid poses) and its upper bounds on the
optimal k-view coverage follow (docs/evaluation.md, eval.bounds).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.episodes.capture import TargetCamera
from sempnbv_cli.eval.bounds import greedy_bound, online_bound
from sempnbv_cli.eval.coverage import voxel_suffix
from sempnbv_cli.geometry.surface_sampling import sample_surface_density
from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM, LabeledMesh, LabeledPoints
from sempnbv_cli.geometry.voxels import unique_voxel_keys, voxel_keys
from sempnbv_cli.io.atomic import atomic_path
from sempnbv_cli.planners.even import paper_grid_poses
from sempnbv_cli.sensors.samplers import top_down_pose

#: Format tag of the visibility cache files.
FORMAT = "sempnbv.nbv_visibility/1"


def ground_truth_samples(mesh: LabeledMesh, cfg: NBVConfig, plant_id: str, seed: int) -> LabeledPoints:
    """Dense area-uniform samples (gt_points_per_m2) of the target's plant faces; the same for every planner of a
    (plant, seed)."""
    rng = np.random.default_rng([seed, zlib.crc32(plant_id.encode()), zlib.crc32(b"ground-truth")])
    return sample_surface_density(mesh, cfg.gt_points_per_m2, rng, labels=(STEM, LEAF, FLOWER))


def candidate_poses(centre_world: np.ndarray, radius_m: float) -> np.ndarray:
    """The 80 grid poses then the top-down view, (81,4,4) float64 — bit-identical to the oracle's candidates,
    so that its probes hit the memoised renders."""
    return np.concatenate([paper_grid_poses(centre_world, radius_m), top_down_pose(centre_world, radius_m)[None]])


@dataclass
class Visibility:
    """poses (C,4,4); counts (C,) target points per candidate; reachable (C,) bool; visible (M,) bool per GT
    sample; curves: per voxel suffix ('2mm' …) arrays over k = 1 … K views of the greedy coverage, the
    (1 − 1/e) bound and the online bound (K = len of each array)."""

    poses: np.ndarray
    counts: np.ndarray
    reachable: np.ndarray
    visible: np.ndarray
    curves: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    @property
    def top_index(self) -> int:
        return len(self.poses) - 1


def _greedy(sets: list[np.ndarray], n_gt: int, first: int, allowed: np.ndarray, k_max: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Greedy max-coverage over index sets into GT voxels 0 … n_gt−1, with `first` forced as view 1.

    Returns (greedy coverage (K,), (1 − 1/e) bound (K,), online bound (K,)) as fractions of n_gt, K = k_max."""
    member = np.zeros((len(sets), n_gt), dtype=bool)
    for i, s in enumerate(sets):
        member[i, s] = True
    covered = member[first].copy()
    base = covered.sum() / n_gt
    values, gains = [covered.sum()], []
    used = np.zeros(len(sets), dtype=bool)
    used[first] = True
    for _ in range(1, k_max):
        g = (member & ~covered).sum(axis=1)
        cand = allowed & ~used
        gains.append(g[cand])
        if not cand.any() or g[cand].max() <= 0:
            values.append(values[-1])
            continue
        best = int(np.flatnonzero(cand)[np.argmax(g[cand])])    # ties → the first candidate
        used[best] = True
        covered |= member[best]
        values.append(covered.sum())
    gains.append((member & ~covered).sum(axis=1)[allowed & ~used])
    curve = np.asarray(values, np.float64) / n_gt
    ratio = greedy_bound(curve, cap=1.0, base=base)
    # any greedy prefix G_i ⊇ {first} bounds every k-view set: OPT_k ≤ f(G_i) + (k − 1 largest Δ(c | G_i))
    vals = np.asarray(values, np.float64)
    online = np.array([online_bound(vals, gains, k - 1, cap=n_gt) / n_gt for k in range(1, k_max + 1)])
    return curve, np.minimum(ratio, 1.0), np.minimum(online, 1.0)


def compute_visibility(camera: TargetCamera, gt: LabeledPoints, centre_world: np.ndarray, cfg: NBVConfig,
                       is_reachable, k_max: int) -> Visibility:
    """Render the candidates (memoised in `camera`), mark the visible GT samples, and the greedy bound curves
    up to k_max views."""
    poses = candidate_poses(centre_world, cfg.radius_m)
    clouds = [camera.capture_gt(T).xyz for T in poses]
    counts = np.array([len(c) for c in clouds], np.int64)
    reachable = np.array([bool(is_reachable(T)) for T in poses])
    finest = min(cfg.metric_voxels_m)
    hit = unique_voxel_keys(np.concatenate(clouds) if counts.sum() else np.zeros((0, 3)), finest)
    visible = np.isin(voxel_keys(gt.xyz, finest), hit)
    curves = {}
    top = len(poses) - 1
    allowed = reachable.copy()
    allowed[top] = False
    k_max = int(max(1, min(k_max, len(poses))))
    for v in cfg.metric_voxels_m:
        gt_keys = unique_voxel_keys(gt.xyz, v)
        sets = []
        for c in clouds:
            k = unique_voxel_keys(c, v)
            pos = np.searchsorted(gt_keys, k)
            ok = pos < len(gt_keys)
            ok[ok] = gt_keys[pos[ok]] == k[ok]
            sets.append(pos[ok])
        curve, ratio, online = _greedy(sets, len(gt_keys), top, allowed, k_max)
        curves[voxel_suffix(v)] = {"greedy": curve, "bound": ratio, "online_bound": online}
    return Visibility(poses, counts, reachable, visible, curves)


def save_visibility(path: Path, vis: Visibility) -> Path:
    """Write atomically (npz): the visible mask bit-packed, curves flattened as `<suffix>/<name>`."""
    arrays = {"format": np.array(FORMAT), "poses": vis.poses, "counts": vis.counts, "reachable": vis.reachable,
              "n_gt": np.array(len(vis.visible)), "visible": np.packbits(vis.visible)}
    for s, d in vis.curves.items():
        for name, a in d.items():
            arrays[f"{s}/{name}"] = a
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    return path


def load_visibility(path: Path) -> Visibility | None:
    """Read a cache file; None if it is missing, unreadable or of another format (then it is recomputed)."""
    try:
        with np.load(path) as z:
            if str(z["format"]) != FORMAT:
                return None
            n = int(z["n_gt"])
            curves: dict[str, dict[str, np.ndarray]] = {}
            for key in z.files:
                if "/" in key:
                    s, name = key.split("/", 1)
                    curves.setdefault(s, {})[name] = z[key]
            return Visibility(z["poses"], z["counts"], z["reachable"].astype(bool),
                              np.unpackbits(z["visible"])[:n].astype(bool), curves)
    except (OSError, KeyError, ValueError):
        return None

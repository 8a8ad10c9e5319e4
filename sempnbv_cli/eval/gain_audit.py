"""SimNBV's estimated gain against the true gain, per candidate: where the planner's estimate goes wrong.

At a planning step, every admissible rich candidate gets SimNBV's simulated gain under each completion mode
(model, truth, none) and its true gain: the ground-truth voxels (2 mm) that a capture from it would newly
cover, from a ground-truth render. The summary per step says how well the estimate ranks the candidates
(Spearman's ρ), how much of the best true gain the estimate's pick gets, and how the picks split by radius.
With the stems' GT voxels, the same for the stems alone: the estimate counts only the targets labelled stem,
the truth only new stem voxels, so that one sees whether the planner knows where the hidden stems are.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.stats import spearmanr

from sempnbv_cli.geometry.types import STEM
from sempnbv_cli.geometry.voxels import unique_voxel_keys
from sempnbv_cli.planners.base import PlanContext
from sempnbv_cli.planners.sim import FreeSpace, SimNBVPlanner, find_targets, simulated_gain


def new_gt_keys(poses: np.ndarray, capture_xyz: Callable[[np.ndarray], np.ndarray], gt_keys: np.ndarray,
                covered_keys: np.ndarray, voxel_m: float) -> list[np.ndarray]:
    """Per pose (K,4,4), the sorted `voxel_m` keys its capture would newly cover: inside the sorted GT keys
    `gt_keys` and not in `covered_keys`."""
    out = []
    for T in poses:
        keys = unique_voxel_keys(np.asarray(capture_xyz(T), np.float64).reshape(-1, 3), voxel_m)
        keys = keys[np.isin(keys, gt_keys, assume_unique=True)]
        out.append(keys[~np.isin(keys, covered_keys, assume_unique=True)])
    return out


def audit_step(ctx: PlanContext, planner: SimNBVPlanner, completers: dict[str, Any],
               capture_xyz: Callable[[np.ndarray], np.ndarray], gt_keys: np.ndarray, voxel_m: float = 0.002,
               gt_stem_keys: np.ndarray | None = None) -> list[dict[str, Any]]:
    """One row per admissible candidate (those of the first completion mode): label, radius, the true gain and
    the estimated gain `est_<mode>` for each completer (None for `none`), each scored on all targets. With the
    sorted stem GT keys `gt_stem_keys` (a subset of `gt_keys`), also `true_stem_gain` (new stem voxels),
    `est_stem_<mode>` (the gain of the stem-labelled targets alone), `stem_targets_<mode>` and
    `missing_stem_voxels`."""
    covered = unique_voxel_keys(ctx.observed.xyz, voxel_m)
    covered = covered[np.isin(covered, gt_keys, assume_unique=True)]
    cands, estimates, stem_targets = None, {}, {}
    for mode, completer in completers.items():
        targets = find_targets(ctx, planner.predict(ctx.observed.xyz, completer), planner.options,
                               planner.organ_exponent, FreeSpace())
        if cands is None:
            cands, _ = planner.candidates(ctx, targets)
        estimates[mode] = simulated_gain(cands, targets, ctx.intrinsics, len(targets.xyz))
        if gt_stem_keys is not None:
            stems = targets.subset(targets.organ == STEM)
            estimates[f"stem_{mode}"] = simulated_gain(cands, stems, ctx.intrinsics, len(stems.xyz))
            stem_targets[mode] = len(stems.xyz)
    new = new_gt_keys(cands.T_world_cam, capture_xyz, gt_keys, covered, voxel_m)
    step_stems = {} if gt_stem_keys is None else (
        {"missing_stem_voxels": int((~np.isin(gt_stem_keys, covered, assume_unique=True)).sum())}
        | {f"stem_targets_{m}": n for m, n in stem_targets.items()})
    rows = []
    for i in range(len(cands)):
        row = {"candidate": cands.label(i), "radius_m": float(cands.radius_m[i]), "true_gain": len(new[i])}
        if gt_stem_keys is not None:
            row["true_stem_gain"] = int(np.isin(new[i], gt_stem_keys, assume_unique=True).sum())
            row.update(step_stems)
        row.update({f"est_{m}": float(e[i]) for m, e in estimates.items()})
        rows.append(row)
    return rows


def summarise_step(rows: list[dict[str, Any]], modes: list[str], organ: str = "") -> dict[str, Any]:
    """Per mode: Spearman's ρ of estimated vs true gain, the true gain of the estimate's pick as a share of the
    best true gain, and the picked radius (NaN where the estimate is the same for every candidate, e.g. no
    stem target at all); plus the best candidate's radius. `organ` "stem": the stem columns
    (`true_stem_gain`, `est_stem_<mode>`) instead of the whole plant's."""
    prefix = f"{organ}_" if organ else ""
    true = np.array([r[f"true_{prefix}gain"] for r in rows], float)
    best = int(np.argmax(true))
    out: dict[str, Any] = {"candidates": len(rows), "best_true_gain": int(true[best]),
                           "best_radius_m": rows[best]["radius_m"]}
    for m in modes:
        est = np.array([r[f"est_{prefix}{m}"] for r in rows], float)
        pick = int(np.argmax(est))
        rho = spearmanr(est, true).statistic if np.ptp(est) > 0 and np.ptp(true) > 0 else float("nan")
        informed = np.ptp(est) > 0              # an estimate that is the same everywhere picks nothing
        out |= {f"rho_{m}": float(rho),
                f"pick_share_{m}": float(true[pick] / max(true[best], 1.0)) if informed else float("nan"),
                f"pick_radius_{m}": rows[pick]["radius_m"] if informed else float("nan")}
    return out

"""WholeNBV: the predictive PCA planner on the whole observed plant (docs/planners.md, WholeNBV).

Per call: P_i = completion input of the whole fused target cloud (docs/planners.md, WholeNBV) → P_p = completion →
P_n → 14 PCA candidates around mean(P_n) at the episode's camera distance → per-axis HPR radius search →
score = |V(v, R*)| → candidates by score (ties → higher index) → the first whose camera is above the pot and
that the arm can reach. None reachable: `T_world_cam` None (the camera stays and re-captures, as the
authors' loop). `plan_segment` is the shared pipeline of WholeNBV, SemP-NBV and Pred-NBV-rR.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.fps import farthest_point_sampling
from sempnbv_cli.planners.base import PlanContext, PlanResult
from sempnbv_cli.planners.candidates import CandidateSet, candidate_set, min_camera_z
from sempnbv_cli.planners.prediction import (
    MAX_INPUT_POINTS,
    completion_input,
    predict_complete,
    predicted_new_points,
)
from sempnbv_cli.planners.radius_search import CandidateScores, rank_candidates, score_candidates

#: With fewer predicted-new points than this, P_p (FPS-reduced to 2,000 points to bound the HPR cost) stands
#: in for P_n: the prediction adds nothing new, so the planner looks for the view that sees most of the plant.
MIN_NEW_POINTS = 10
RADIUS_SEARCHES = ("faithful", "log-grid")


@dataclass
class SegmentPlan:
    """The pipeline's result for one cloud (the whole plant or one organ).

    n_observed: |observed| (fused points, 1 mm voxels); input_xyz P_i (M,3), pred_xyz P_p (K,3), pn_xyz P_n
    (the points scored: FPS-capped at options.pn_max_points, or ≤ 2,000 points of P_p if the fallback applied);
    n_new |P_n| before any cap or fallback;
    candidates, scores; order (14,) candidate indices by score; fallback: None or 'pn-from-prediction';
    timings_s per TIMING_KEYS."""

    name: str
    n_observed: int
    input_xyz: np.ndarray
    pred_xyz: np.ndarray
    pn_xyz: np.ndarray
    n_new: int
    candidates: CandidateSet
    scores: CandidateScores
    order: np.ndarray
    fallback: str | None = None
    timings_s: dict[str, float] = field(default_factory=dict)


def plan_segment(name: str, observed_xyz: np.ndarray, completer: Any, options: PlannerOptions, radius_m: float,
                 search: str, const_radius_m: float | None = None, organ: int | None = None) -> SegmentPlan | None:
    """Run completion → P_n → candidates → scoring on one observed cloud (N,3) m (`organ`: its organ id when it
    is one organ's segment). `search` is 'faithful', 'log-grid' or 'const' (with const_radius_m). None when the
    completion input is empty."""
    t0 = time.perf_counter()
    inp = completion_input(observed_xyz)
    if len(inp) == 0:
        return None
    pred = predict_complete(completer, inp, organ)
    t1 = time.perf_counter()
    pn = predicted_new_points(pred, inp, options.pn_margin_m, options.pn_voxel_m)
    n_new, fallback = len(pn), None
    if n_new < MIN_NEW_POINTS:
        pn, fallback = pred[farthest_point_sampling(pred, MAX_INPUT_POINTS)], "pn-from-prediction"
    elif options.pn_max_points and n_new > options.pn_max_points:
        # an even subsample keeps the candidates' score ranking; n_new (the organ ratio) stays the full count
        pn = pn[farthest_point_sampling(pn, options.pn_max_points)]
    cands = candidate_set(pn, radius_m)
    occluders = inp
    if options.hpr_occluder_max_points and len(inp) > options.hpr_occluder_max_points:
        occluders = inp[farthest_point_sampling(inp, options.hpr_occluder_max_points)]
    t2 = time.perf_counter()
    scores = score_candidates(occluders, pn, cands, search, options, const_radius_m)
    t3 = time.perf_counter()
    return SegmentPlan(name, len(observed_xyz), inp, pred, pn, n_new, cands, scores, rank_candidates(scores.scores),
                       fallback, {"completion": t1 - t0, "candidates": t2 - t1, "hpr": t3 - t2})


def near_captured(T_ranked: np.ndarray, ctx: PlanContext) -> np.ndarray:
    """(K,) bool: the camera's direction from the plant point is within options.revisit_min_deg of a captured
    camera's (all False when the option is 0)."""
    if ctx.options.revisit_min_deg <= 0 or len(ctx.captured_T_world_cam) == 0:
        return np.zeros(len(T_ranked), dtype=bool)
    centre = np.asarray(ctx.centre_world, float)

    def unit(T: np.ndarray) -> np.ndarray:
        d = np.asarray(T)[:, :3, 3] - centre
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)

    cos = unit(T_ranked) @ unit(ctx.captured_T_world_cam).T                                # (K, captured)
    return cos.max(axis=1) > np.cos(np.radians(ctx.options.revisit_min_deg))


def choose_reachable(T_ranked: np.ndarray, ctx: PlanContext, z_min: float) -> tuple[int | None, int, int]:
    """First pose of `T_ranked` (K,4,4) whose camera is above z_min, is not a revisit (options.revisit_min_deg)
    and that the arm reaches; if every such pose is a revisit, revisits are allowed. Returns (its index in
    T_ranked or None, how many reachability checks ran, how many poses were below z_min)."""
    tried = low = 0
    revisit = near_captured(T_ranked, ctx)
    for allow_revisits in (False, True):
        for i, T in enumerate(T_ranked):
            if T[2, 3] <= z_min:
                low += 0 if allow_revisits else 1
                continue
            if revisit[i] != allow_revisits:
                continue
            tried += 1
            if ctx.is_reachable(T):
                return i, tried, low
        if not revisit.any():
            break
    return None, tried, low


def segment_info(seg: SegmentPlan) -> dict[str, Any]:
    """Diagnostics of one segment for PlanResult.info."""
    return {"n_observed": seg.n_observed, "n_input": len(seg.input_xyz), "n_new": seg.n_new,
            "scores": seg.scores.scores.tolist(), "axis_radii_m": seg.scores.radii_m.tolist(),
            "axis_losses": [None if np.isnan(x) else float(x) for x in seg.scores.losses],
            "n_hulls": seg.scores.n_hulls, "fallback": seg.fallback}


def result_from_segment(seg: SegmentPlan, ctx: PlanContext, timings: dict[str, float], t_start: float,
                        extra_info: dict[str, Any] | None = None, predicted_xyz: np.ndarray | None = None,
                        choice: tuple[int | None, int, int] | None = None) -> PlanResult:
    """Pick the first admissible reachable candidate of `seg` (or use `choice`, a `choose_reachable` result
    on seg's ranked poses) and package the PlanResult; 'other' time is everything since t_start not already
    in `timings`."""
    ranked = seg.order
    if choice is None:
        choice = choose_reachable(seg.candidates.T_world_cam[ranked], ctx, min_camera_z(ctx.observed.xyz))
    pick, tried, low = choice
    cand = None if pick is None else int(ranked[pick])
    radius = None if cand is None else float(seg.scores.radii_m[seg.candidates.axis_of[cand]])
    info: dict[str, Any] = {"organ": seg.name, "candidate": cand, "n_tried": tried, "n_below_min_z": low,
                            "radius_m": radius, "score": None if cand is None else int(seg.scores.scores[cand]),
                            **segment_info(seg)}
    if extra_info:
        info.update(extra_info)
    timings = dict(timings)
    timings["other"] = max(0.0, time.perf_counter() - t_start - sum(timings.values()))
    T = None if cand is None else seg.candidates.T_world_cam[cand].copy()
    return PlanResult(T, timings, info, seg.pred_xyz if predicted_xyz is None else predicted_xyz)


def no_prediction_result(ctx: PlanContext, t_start: float, reason: str) -> PlanResult:
    """Nothing to predict from (empty completion input): stay put."""
    return PlanResult(None, {"completion": 0.0, "candidates": 0.0, "hpr": 0.0,
                             "other": time.perf_counter() - t_start}, {"reason": reason, "n_tried": 0}, None)


class WholeNBVPlanner:
    """WholeNBV (the paper's base configuration). arg: None, or 'faithful' / 'log-grid' to override
    options.radius_search."""

    needs_completer = True
    needs_ground_truth = False

    def __init__(self, arg: str | None = None, options: PlannerOptions | None = None) -> None:
        self.options = options or PlannerOptions()
        if arg is not None and arg not in RADIUS_SEARCHES:
            raise ValueError(f"whole: argument must be one of {', '.join(RADIUS_SEARCHES)}, got {arg!r}")
        self.search = arg or self.options.radius_search
        self.name = "whole" if arg is None else f"whole:{arg}"

    def plan(self, ctx: PlanContext) -> PlanResult:
        t_start = time.perf_counter()
        if ctx.completer is None:
            raise ValueError(f"{self.name}: PlanContext.completer is required")
        seg = plan_segment("whole", ctx.observed.xyz, ctx.completer, self.options, ctx.radius_m, self.search)
        if seg is None:
            return no_prediction_result(ctx, t_start, "empty completion input")
        return result_from_segment(seg, ctx, seg.timings_s, t_start, {"search": self.search})

"""SemP-NBV: the WholeNBV pipeline per organ segment, then the organ with the largest new-point ratio
(docs/planners.md, SemP-NBV).

Segments are the fused target cloud's semantic classes 1 stem, 2 leaf, 3 flower with at least
`options.min_segment_points` points (a scene labelled `whole` has only class 2, so SemP-NBV is WholeNBV
there). Ratio: `reconstructed` |P_nj| / |P_ij| with |P_ij| the fused organ cloud (1 mm voxels; the authors'
code), or `predicted` |P_nj| / |P_pj| (the paper's text). The chosen organ's candidates are tried in score
order; if none is reachable, the next organ by ratio is tried. arg 'stem' / 'leaf' / 'flower' forces that
organ (StemNBV, LeafNBV, FlowerNBV) and falls back to SemP-NBV when it has too few points. If no organ has
enough points, the whole cloud is planned as WholeNBV.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM
from sempnbv_cli.planners.base import TIMING_KEYS, PlanContext, PlanResult
from sempnbv_cli.planners.candidates import min_camera_z
from sempnbv_cli.planners.whole import (
    SegmentPlan,
    choose_reachable,
    no_prediction_result,
    plan_segment,
    result_from_segment,
    segment_info,
)

ORGANS = {"stem": STEM, "leaf": LEAF, "flower": FLOWER}


def organ_ratio(seg: SegmentPlan, ratio: str) -> float:
    """|P_n| / |P_i| (ratio 'reconstructed', |P_i| = fused organ points) or |P_n| / |P_p| ('predicted')."""
    if ratio == "reconstructed":
        return seg.n_new / max(seg.n_observed, 1)
    if ratio == "predicted":
        return seg.n_new / max(len(seg.pred_xyz), 1)
    raise ValueError(f"unknown organ ratio {ratio!r}")


def rank_organs(segments: list[SegmentPlan], ratio: str) -> list[int]:
    """Segment indices by ratio, highest first (ties → the earlier segment, i.e. the lower semantic id)."""
    r = np.array([organ_ratio(s, ratio) for s in segments])
    return [int(i) for i in np.argsort(-r, kind="stable")]


class SempNBVPlanner:
    """SemP-NBV; arg None (choose the organ) or 'stem' / 'leaf' / 'flower' (forced, with fallback)."""

    needs_completer = True
    needs_ground_truth = False

    def __init__(self, arg: str | None = None, options: PlannerOptions | None = None) -> None:
        self.options = options or PlannerOptions()
        if arg is not None and arg not in ORGANS:
            raise ValueError(f"semp: argument must be one of {', '.join(ORGANS)}, got {arg!r}")
        self.forced = arg
        self.search = self.options.radius_search
        self.name = "semp" if arg is None else f"semp:{arg}"

    def segment_clouds(self, ctx: PlanContext) -> dict[str, np.ndarray]:
        """Observed organ clouds (N_j,3) with at least min_segment_points points, by organ name."""
        out = {}
        for organ, label in ORGANS.items():
            xyz = ctx.observed.xyz[ctx.observed.semantic == label]
            if len(xyz) >= self.options.min_segment_points:
                out[organ] = xyz
        return out

    def plan(self, ctx: PlanContext) -> PlanResult:
        t_start = time.perf_counter()
        if ctx.completer is None:
            raise ValueError(f"{self.name}: PlanContext.completer is required")
        clouds = self.segment_clouds(ctx)
        forced_used = self.forced is not None and self.forced in clouds
        if forced_used:
            clouds = {self.forced: clouds[self.forced]}
        if not clouds:
            clouds = {"whole": ctx.observed.xyz}
        segments: list[SegmentPlan] = []
        timings = dict.fromkeys(TIMING_KEYS[:3], 0.0)
        for organ, xyz in clouds.items():
            seg = plan_segment(organ, xyz, ctx.completer, self.options, ctx.radius_m, self.search,
                               organ=ORGANS[organ])
            if seg is None:
                continue
            segments.append(seg)
            for k, v in seg.timings_s.items():
                timings[k] += v
        if not segments:
            return no_prediction_result(ctx, t_start, "empty completion input")
        ranking = rank_organs(segments, self.options.ratio)
        extra: dict[str, Any] = {
            "forced": self.forced, "forced_used": forced_used, "ratio_kind": self.options.ratio,
            "search": self.search,
            "ratios": {s.name: organ_ratio(s, self.options.ratio) for s in segments},
            "segments": {s.name: segment_info(s) for s in segments},
        }
        predicted = np.vstack([s.pred_xyz for s in segments])
        z_min = min_camera_z(ctx.observed.xyz)
        tried_total = 0
        for rank, j in enumerate(ranking):
            pick, tried, low = choose_reachable(segments[j].candidates.T_world_cam[segments[j].order], ctx, z_min)
            tried_total += tried
            extra["organ_rank"] = rank
            if pick is not None:
                break
        return result_from_segment(segments[j], ctx, timings, t_start, extra, predicted,
                                   choice=(pick, tried_total, low))

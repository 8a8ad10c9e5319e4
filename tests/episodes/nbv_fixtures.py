"""Helpers of the NBV episode tests: a synthetic labelled plant, a tiny config, a scripted test-only planner."""

from __future__ import annotations

import numpy as np

from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM, LabeledMesh
from sempnbv_cli.planners.base import PlanContext, PlanResult

#: Columns that differ between identical runs (wall-clock timings).
TIMING = {"plan_s", "completion_s", "candidates_s", "hpr_s", "other_s", "system_s", "wall_s"}


def quad(centre, u, v, label: int, organ: int) -> LabeledMesh:
    """A two-triangle rectangle centre ± u ± v (m) with one label."""
    c, u, v = (np.asarray(a, float) for a in (centre, u, v))
    verts = np.array([c - u - v, c + u - v, c + u + v, c - u + v])
    return LabeledMesh(verts, [[0, 1, 2], [0, 2, 3]], [label, label], [organ, organ])


def synthetic_plant(seed: int = 0, n_leaves: int = 6, height_m: float = 0.25) -> LabeledMesh:
    """A stem (two crossed vertical strips), tilted leaf blades around it and a flower on top, plant frame."""
    rng = np.random.default_rng(seed)
    parts = [quad([0, 0, height_m / 2], [0.004, 0, 0], [0, 0, height_m / 2], STEM, 0),
             quad([0, 0, height_m / 2], [0, 0.004, 0], [0, 0, height_m / 2], STEM, 0)]
    for i in range(n_leaves):
        a = 2 * np.pi * i / n_leaves + rng.uniform(-0.2, 0.2)
        z = height_m * (0.3 + 0.6 * i / n_leaves)
        d = np.array([np.cos(a), np.sin(a), 0.0])
        side = np.array([-np.sin(a), np.cos(a), 0.0])
        tilt = rng.uniform(0.1, 0.6)
        along = 0.04 * (d * np.cos(tilt) + np.array([0, 0, np.sin(tilt)]))
        parts.append(quad(np.array([0, 0, z]) + 1.2 * along, along, 0.02 * side, LEAF, i + 1))
    parts.append(quad([0, 0, height_m], [0.02, 0, 0], [0, 0.02, 0], FLOWER, n_leaves + 1))
    return LabeledMesh.concatenate(parts, species="synthetic")


def tiny_config(**kw) -> NBVConfig:
    """160 × 90 images, 3 views, sparse GT samples, one worker: an episode takes well under a second."""
    base = dict(planners=["even:27", "random", "oracle"], views=3, seeds=1, width_px=160, height_px=90,
                gt_points_per_m2=5.0e5, workers=1)
    base.update(kw)
    return NBVConfig(**base)


class ScriptedPlanner:
    """Test-only planner: returns the given poses in order (None entries: no reachable candidate)."""

    needs_completer = False
    needs_ground_truth = False

    def __init__(self, poses, name: str = "scripted") -> None:
        self.poses, self.name = list(poses), name
        self.n_views = len(self.poses) + 1
        self.contexts: list[PlanContext] = []

    def plan(self, ctx: PlanContext) -> PlanResult:
        self.contexts.append(ctx)
        T = self.poses[ctx.step - 1]
        return PlanResult(None if T is None else np.array(T), timings_s={"candidates": 0.0}, info={"organ": "leaf"})

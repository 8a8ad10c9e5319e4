"""Random baseline: a uniformly random (by area) reachable camera on the upper view hemisphere.

Spec `random` draws a fresh pose on the hemisphere of radius `ctx.radius_m` around `ctx.centre_world`,
looking at the centre, resampling until the arm can reach it (bounded tries). Spec `random:grid` draws
instead from the 80 poses of the paper's even-space grid not captured yet (docs/planners.md, random:
"random views from the same candidate set").
"""

from __future__ import annotations

import time

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.planners.base import PlanContext, PlanResult
from sempnbv_cli.planners.even import paper_grid_poses
from sempnbv_cli.sensors.poses import look_at_batch
from sempnbv_cli.sensors.samplers import sample_hemisphere_points

#: Draws per plan before giving up (the camera then stays put).
MAX_TRIES = 200


def random_hemisphere_poses(rng: np.random.Generator, n: int, centre_world: np.ndarray, radius_m: float
                            ) -> np.ndarray:
    """n poses (n,4,4) float64 uniform by area on the upper hemisphere around `centre_world`, looking at it."""
    centre = np.asarray(centre_world, float)
    return look_at_batch(sample_hemisphere_points(rng, n, centre, radius_m), centre)


class RandomPlanner:
    """Uniformly random reachable views (spec `random`, or `random:grid` for the even-space grid)."""

    needs_completer = False
    needs_ground_truth = False

    def __init__(self, arg: str | None = None, options: PlannerOptions | None = None,
                 max_tries: int = MAX_TRIES) -> None:
        if arg not in (None, "", "hemisphere", "grid"):
            raise ValueError(f"random planner: argument must be 'hemisphere' or 'grid', not {arg!r}")
        self.mode = "grid" if arg == "grid" else "hemisphere"
        self.options = options or PlannerOptions()
        self.max_tries = int(max_tries)
        self.name = "random:grid" if self.mode == "grid" else "random"

    def plan(self, ctx: PlanContext) -> PlanResult:
        t0 = time.perf_counter()
        if self.mode == "grid":
            poses = paper_grid_poses(ctx.centre_world, ctx.radius_m)
            eyes = poses[:, :3, 3]
            seen = np.asarray(ctx.captured_T_world_cam, float).reshape(-1, 4, 4)[:, :3, 3]
            fresh = np.where(np.min(np.linalg.norm(eyes[:, None] - seen[None], axis=2), axis=1) > 1e-6)[0]
            order = ctx.rng.permutation(fresh)[: self.max_tries]
            candidates = (poses[i] for i in order)
        else:
            candidates = (random_hemisphere_poses(ctx.rng, 1, ctx.centre_world, ctx.radius_m)[0]
                          for _ in range(self.max_tries))
        n_tried = 0
        for T in candidates:
            n_tried += 1
            if ctx.is_reachable(T):
                return PlanResult(T, timings_s={"candidates": time.perf_counter() - t0},
                                  info={"mode": self.mode, "n_tried": n_tried})
        return PlanResult(None, timings_s={"candidates": time.perf_counter() - t0},
                          info={"mode": self.mode, "n_tried": n_tried, "reason": "no reachable pose drawn"})

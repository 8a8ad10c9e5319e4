"""Ground-truth greedy oracle (docs/planners.md, oracle): the upper anchor of the planner comparison.

`oracle:rich` scores SimNBV's rich candidates instead (3 distances × the grid directions), with the same
clearance rule taken against the true plant meshes, so that the distance-choosing planner has a fair anchor.
`oracle:stem` is `oracle:rich` with a new stem voxel counting `options.oracle_stem_weight`: the anchor of an
organ-aware planner, what knowing where the stems are would buy. With `options.oracle_stem_aims` both also
look at the centroids of the true stem that their plant-point candidates see (SimNBV's `sim_stem_aims`).

Candidates: the 80 poses of the paper's even-space grid, the top-down view and
`options.oracle_extra_candidates` random hemisphere poses (drawn once per episode), all looking at the
plant centre, minus those the arm cannot reach. Each candidate c is probed once per episode with
`ctx.simulate_capture` (ground-truth depth → target-plant points S_c, cached); the oracle picks
argmax_c |voxels(S_c) \\ voxels(observed)| at 2 mm on the world-anchored grid. GT depth points lie on the GT
surface, so this is the gain in GT coverage; coverage is monotone submodular, so the greedy curve is within
(1 − 1/e) of the optimal k-view coverage (see `sempnbv_cli.eval.bounds`).
"""

from __future__ import annotations

import time

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import STEM, LabeledPoints
from sempnbv_cli.geometry.voxels import unique_voxel_keys, voxel_centres
from sempnbv_cli.planners.base import PlanContext, PlanResult
from sempnbv_cli.planners.candidates import RichCandidates, admissible_rich, weighted_centroids
from sempnbv_cli.planners.even import GRID_SIZE, paper_grid_poses
from sempnbv_cli.planners.random_views import random_hemisphere_poses
from sempnbv_cli.sensors.samplers import top_down_pose

DEFAULT_VOXEL_M = 0.002


def _parse_voxel_m(arg: str | None) -> float:
    """Oracle spec argument: the scoring voxel in mm ('2', '5mm'); default 2 mm ('rich' and 'stem' select the
    candidates and the weights)."""
    if arg in (None, "", "rich", "stem"):
        return DEFAULT_VOXEL_M
    try:
        mm = float(arg.removesuffix("mm"))
    except ValueError as err:
        raise ValueError(f"oracle planner: argument is the voxel size in mm, not {arg!r}") from err
    if not 0.1 <= mm <= 50:
        raise ValueError(f"oracle planner: voxel size {mm} mm out of 0.1 … 50 mm")
    return mm / 1000.0


def oracle_candidates(centre_world: np.ndarray, radius_m: float, rng: np.random.Generator, n_extra: int
                      ) -> tuple[np.ndarray, list[str]]:
    """The oracle's candidate poses (80 + 1 + n_extra, 4, 4) and a label per pose ('grid:k', 'top', 'random:i')."""
    poses = [paper_grid_poses(centre_world, radius_m), top_down_pose(centre_world, radius_m)[None]]
    labels = [f"grid:{k}" for k in range(GRID_SIZE)] + ["top"]
    if n_extra > 0:
        poses.append(random_hemisphere_poses(rng, n_extra, centre_world, radius_m))
        labels += [f"random:{i}" for i in range(n_extra)]
    return np.concatenate(poses), labels


def rich_oracle_candidates(ctx: PlanContext, options: PlannerOptions, extra_aims_xyz: np.ndarray | None = None
                           ) -> tuple[RichCandidates, np.ndarray]:
    """SimNBV's candidate set: every direction × `candidate_radii_m` looking at the plant point, and × `aim_radii_m`
    looking at each of the extra aims (A,3) m if given; and which are admissible (K,) bool: above the lowest
    observed point and `clearance_m` from the true plant surfaces."""
    if ctx.true_clearance_m is None:
        raise ValueError("oracle:rich needs ctx.true_clearance_m (the true meshes' distance)")
    aims = ctx.centre_world[None] if extra_aims_xyz is None else np.vstack([ctx.centre_world[None], extra_aims_xyz])
    cands, high, clear = admissible_rich(aims, options.candidate_radii_m, ctx.observed.xyz, ctx.true_clearance_m,
                                         options.clearance_m, options.aim_radii_m)
    return cands, clear & high


def _reachable(ctx: PlanContext, poses: np.ndarray, admissible: np.ndarray) -> np.ndarray:
    """(K,) bool: the poses (K,4,4) that are admissible (K,) and that the arm reaches (asked only for those)."""
    return np.array([bool(ok and ctx.is_reachable(T)) for T, ok in zip(poses, admissible)], bool)


class OraclePlanner:
    """Greedy ground-truth coverage over a dense candidate set (spec `oracle`, or `oracle:5` for 5 mm voxels;
    `oracle:rich` over the rich candidates; `oracle:stem` there with stem voxels weighted)."""

    needs_completer = False
    needs_ground_truth = True

    def __init__(self, arg: str | None = None, options: PlannerOptions | None = None) -> None:
        self.voxel_m = _parse_voxel_m(arg)
        self.options = options or PlannerOptions()
        #: `oracle:rich` and `oracle:stem`: the rich candidates of distance and direction (as SimNBV), with the
        #: clearance taken against the true plant meshes
        self.rich = arg in ("rich", "stem")
        #: what a new stem voxel counts (1 but for `oracle:stem`)
        self.stem_weight = self.options.oracle_stem_weight if arg == "stem" else 1.0
        self.name = (f"oracle:{arg}" if self.rich else "oracle" if self.voxel_m == DEFAULT_VOXEL_M
                     else f"oracle:{round(self.voxel_m * 1000, 3):g}")
        #: the candidate set (K,4,4), labels and reachability (K,) bool, fixed at the first plan of the episode
        self.poses: np.ndarray | None = None
        self.labels: list[str] = []
        self.reachable: np.ndarray | None = None
        #: per candidate: sorted unique voxel keys of its GT capture, and of its stem points when stems weigh more
        #: (filled lazily, once per episode)
        self._keys: dict[int, np.ndarray] = {}
        self._stem_keys: dict[int, np.ndarray] = {}
        #: seconds spent in ground-truth captures this episode (part of the "other" timing)
        self.simulate_s = 0.0

    def _ensure_candidates(self, ctx: PlanContext) -> None:
        if self.poses is not None:
            return
        if self.rich:
            cands, admissible = rich_oracle_candidates(ctx, self.options)
            self.poses, self.labels = cands.T_world_cam, [cands.label(i) for i in range(len(cands))]
        else:
            self.poses, self.labels = oracle_candidates(ctx.centre_world, ctx.radius_m, ctx.rng,
                                                          self.options.oracle_extra_candidates)
            admissible = np.ones(len(self.poses), bool)
        self.reachable = _reachable(ctx, self.poses, admissible)
        if self.rich and self.options.oracle_stem_aims:
            self._add_stem_aims(ctx)

    def _add_stem_aims(self, ctx: PlanContext) -> None:
        """Append the rich candidates around the centroids of `oracle_stem_aims` clusters of the true stem that
        the plant-point candidates see (their GT captures' stem points, one per 2 mm voxel): SimNBV's
        `sim_stem_aims` with the true stems in place of the stem-labelled targets."""
        stems = []
        for i in np.flatnonzero(self.reachable):
            pts = self._capture(int(i), ctx)
            stems.append(np.asarray(pts.xyz, np.float64).reshape(-1, 3)[np.asarray(pts.semantic) == STEM])
        stem_xyz = np.vstack(stems) if stems else np.zeros((0, 3))
        voxels = voxel_centres(unique_voxel_keys(stem_xyz, self.voxel_m), self.voxel_m)
        aims = weighted_centroids(voxels, np.ones(len(voxels)), self.options.oracle_stem_aims)
        if not len(aims):
            return
        cands, admissible = rich_oracle_candidates(ctx, self.options, aims)
        new = np.flatnonzero(cands.aim_of > 0)         # the plant point's candidates are there already
        self.poses = np.concatenate([self.poses, cands.T_world_cam[new]])
        self.labels = self.labels + ["stem:" + cands.label(i) for i in new]
        self.reachable = np.concatenate([self.reachable, _reachable(ctx, cands.T_world_cam[new], admissible[new])])

    def capture_keys(self, i: int, ctx: PlanContext) -> np.ndarray:
        """Voxel keys of what candidate i would capture (cached per episode; with weighted stems, also the keys
        of its stem points)."""
        if i not in self._keys:
            self._capture(i, ctx)
        return self._keys[i]

    def _capture(self, i: int, ctx: PlanContext) -> LabeledPoints:
        """Candidate i's GT capture; keeps its voxel keys, and those of its stem points when stems weigh more."""
        t0 = time.perf_counter()
        pts = ctx.simulate_capture(self.poses[i])
        xyz = np.asarray(pts.xyz, np.float64).reshape(-1, 3)
        self._keys[i] = unique_voxel_keys(xyz, self.voxel_m)
        if self.stem_weight != 1.0:
            self._stem_keys[i] = unique_voxel_keys(xyz[np.asarray(pts.semantic) == STEM], self.voxel_m)
        self.simulate_s += time.perf_counter() - t0
        return pts

    def gain(self, i: int, ctx: PlanContext, observed: np.ndarray) -> float:
        """Candidate i's new voxels over the sorted unique `observed` keys, a new stem voxel counting
        `stem_weight` (a voxel holding stem and other points counts as stem)."""
        k = self.capture_keys(i, ctx)
        new = len(k) - int(np.isin(k, observed, assume_unique=True).sum())
        if self.stem_weight == 1.0:
            return new
        s = self._stem_keys[i]
        return new + (self.stem_weight - 1.0) * (len(s) - int(np.isin(s, observed, assume_unique=True).sum()))

    def plan(self, ctx: PlanContext) -> PlanResult:
        if ctx.simulate_capture is None:
            raise ValueError("oracle planner needs ctx.simulate_capture (ground-truth capture probe)")
        t0, simulated_before = time.perf_counter(), self.simulate_s
        self._ensure_candidates(ctx)
        # the captures that choosing the stem aims needs are rendering, "other" like every capture
        t1 = time.perf_counter() - (self.simulate_s - simulated_before)
        observed = unique_voxel_keys(ctx.observed.xyz, self.voxel_m)
        gains: list[float | None] = [None] * len(self.poses)
        for i in np.flatnonzero(self.reachable):
            gains[i] = self.gain(int(i), ctx, observed)
        t2 = time.perf_counter()
        info = {"voxel_m": self.voxel_m, "n_candidates": len(self.poses), "n_reachable": int(self.reachable.sum()),
                "gains": gains, "simulate_s_total": self.simulate_s}
        scored = [(g, i) for i, g in enumerate(gains) if g is not None]
        if not scored:
            return PlanResult(None, timings_s={"candidates": t1 - t0, "other": t2 - t1},
                              info=info | {"best_gain": None, "reason": "no reachable candidate"})
        best_gain = max(g for g, _ in scored)
        best = min(i for g, i in scored if g == best_gain)      # ties → the first candidate
        info |= {"best_gain": best_gain, "best_index": best, "best_label": self.labels[best]}
        return PlanResult(self.poses[best].copy(), timings_s={"candidates": t1 - t0, "other": t2 - t1}, info=info)

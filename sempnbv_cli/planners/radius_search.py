"""HPR radius search and candidate scoring of WholeNBV/SemP-NBV (docs/planners.md, HPR radius search).

Occluders are P_i ∪ P_n (P_i first); the visible predicted-new set V(v, R) of view v is the HPR vertices with
index ≥ |P_i|, mapped into P_n. For the two opposite views (v1, v2) of one PCA axis the loss at a shared
radius is L(R) = FP + FN with FP = |V1 ∩ V2| (seen from both) and FN = |P_n| − |V1 ∪ V2| (seen from neither).
Each axis gets its own radius R*, and each of its two views scores |V(v, R*)|.

Searches: `faithful` is the authors' 9-iteration sign/log step rule with best-so-far; `log-grid` evaluates
log-spaced radii over the same bounds, then bisects (in log R) towards the better neighbour of the best;
`const` uses one radius (the Pred-NBV-rR baselines). Hulls are memoised per (view, R) (`HPRCache`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.hpr import HPRCache
from sempnbv_cli.planners.candidates import N_AXES, CandidateSet

#: The authors' radius bounds (m) and the faithful rule's constants (`hpr_pca_grad_des`).
RADIUS_BOUNDS_M = (10.0, 1.0e5)
FAITHFUL_START_M = (1000.0, 1100.0)
FAITHFUL_NUM_GRAD = 10
FAITHFUL_STEP_RATE = 25.0
#: Flat-loss kick: with |g| < 1 the rule adds this fraction of the current radius to g.
FAITHFUL_FLAT_KICK = 0.05
#: A step may cover at most this fraction of the distance to a bound.
FAITHFUL_BOUND_FRACTION = 0.9
#: The log grid stops after this many consecutive radii worse than the best so far (None: never).
LOG_GRID_PATIENCE: int | None = 2

LossFn = Callable[[float], float]


@dataclass
class RadiusSearchResult:
    """A 1-D radius search: best radius (m) and its loss; `radii_m`/`losses` are the recorded evaluations in
    order (the eligible history); `sequence_m` every radius the rule generated (faithful: also the last,
    unevaluated iterate); `evaluated_m` the distinct radii whose loss was computed."""

    radius_m: float
    loss: float
    radii_m: list[float]
    losses: list[float]
    sequence_m: list[float] = field(default_factory=list)
    evaluated_m: list[float] = field(default_factory=list)


def faithful_radius_search(loss: LossFn, start_m: tuple[float, float] = FAITHFUL_START_M,
                           bounds_m: tuple[float, float] = RADIUS_BOUNDS_M,
                           num_grad: int = FAITHFUL_NUM_GRAD, step_rate: float = FAITHFUL_STEP_RATE
                           ) -> RadiusSearchResult:
    """The authors' rule (docs/planners.md). r = [1000, 1100]; for iteration = num_grad … 2: g = L(r[−2]) − L(r[−1]),
    negated if r[−1] < r[−2]; if |g| < 1, g += 0.05·r[−1]; step = iteration·25·sign(g)·ln|g| clipped to
    [0.9(lo − r[−1]), 0.9(hi − r[−1])]; append r[−1] + step. Only L(r[−2]) is recorded each iteration, and
    the result is the first argmin over that history (best-so-far), not the final iterate."""
    lo, hi = bounds_m
    r = [float(start_m[0]), float(start_m[1])]
    radii: list[float] = []
    losses: list[float] = []
    for iteration in range(num_grad, 1, -1):
        l_prev, l_last = float(loss(r[-2])), float(loss(r[-1]))
        g = l_prev - l_last
        if r[-1] < r[-2]:
            g = -g
        if abs(g) < 1:
            g += FAITHFUL_FLAT_KICK * r[-1]
        radii.append(r[-2])
        losses.append(l_prev)
        step = iteration * step_rate * math.copysign(1.0, g) * math.log(abs(g)) if g != 0 else 0.0
        step = min(max(step, FAITHFUL_BOUND_FRACTION * (lo - r[-1])), FAITHFUL_BOUND_FRACTION * (hi - r[-1]))
        r.append(r[-1] + step)
    best = int(np.argmin(losses))
    return RadiusSearchResult(radii[best], losses[best], radii, losses, r, sorted(set(r[:-1])))


def log_grid_radii(n_points: int, bounds_m: tuple[float, float] = RADIUS_BOUNDS_M) -> np.ndarray:
    """`n_points` radii (m) log-spaced over the bounds, ascending."""
    return np.logspace(math.log10(bounds_m[0]), math.log10(bounds_m[1]), n_points)


def log_grid_radius_search(loss: LossFn, n_points: int, n_refine: int,
                           bounds_m: tuple[float, float] = RADIUS_BOUNDS_M,
                           patience: int | None = LOG_GRID_PATIENCE) -> RadiusSearchResult:
    """Evaluate L on `log_grid_radii(n_points)` in ascending order, then spend `n_refine` evaluations halving
    the bracket around the best radius in log R: each round evaluates the log-midpoints between the current
    best and its two evaluated neighbours (the lower-loss side first, so an odd budget goes there; one side
    at a bound). Best = smallest loss, ties → smallest radius.

    With `patience` k, the grid stops once k consecutive radii after the best are all worse than it: on a
    loss that is unimodal in log R (FP grows and FN shrinks with R) the result is the full grid's, and the
    skipped large radii are the costly hulls (most points are hull vertices there). None: the full grid."""
    logs: list[float] = []
    vals: list[float] = []
    worse = 0
    for x in np.log10(log_grid_radii(n_points, bounds_m)):
        value = float(loss(10.0 ** x))
        worse = worse + 1 if vals and value > min(vals) else 0
        logs.append(float(x))
        vals.append(value)
        if patience is not None and worse >= patience:
            break
    budget = n_refine
    while budget > 0:
        order = np.argsort(logs, kind="stable")
        xs, ls = np.asarray(logs)[order], np.asarray(vals)[order]
        b = int(np.lexsort((xs, ls))[0])
        sides = sorted((j for j in (b - 1, b + 1) if 0 <= j < len(xs)), key=lambda j: (ls[j], xs[j]))
        for j in sides[:budget]:
            x_new = float(0.5 * (xs[b] + xs[j]))
            logs.append(x_new)
            vals.append(float(loss(10.0 ** x_new)))
        budget -= len(sides[:budget])
    radii = [float(10.0 ** x) for x in logs]
    best = int(np.lexsort((np.asarray(radii), np.asarray(vals)))[0])
    return RadiusSearchResult(radii[best], vals[best], radii, vals, radii, sorted(set(radii)))


class PredictedVisibility:
    """V(v, R) for the candidate views of one segment: HPR on P_i ∪ P_n, memoised per (view, R)."""

    def __init__(self, input_xyz: np.ndarray, pn_xyz: np.ndarray, eyes_xyz: np.ndarray) -> None:
        inp = np.asarray(input_xyz, dtype=np.float64).reshape(-1, 3)
        pn = np.asarray(pn_xyz, dtype=np.float64).reshape(-1, 3)
        self.n_input, self.n_new = len(inp), len(pn)
        self.cache = HPRCache(np.vstack([inp, pn]), eyes_xyz)

    @property
    def n_hulls(self) -> int:
        return self.cache.n_hulls

    def visible_new(self, view: int, radius_m: float) -> np.ndarray:
        """Sorted int64 indices into P_n of the predicted-new points visible from `view` at `radius_m`."""
        v = self.cache.visible(view, radius_m)
        return v[v >= self.n_input] - self.n_input

    def axis_loss(self, view_a: int, view_b: int, radius_m: float) -> tuple[int, int, int]:
        """(L, FP, FN) of two opposite views at one radius: FP = |V_a ∩ V_b|, FN = |P_n| − |V_a ∪ V_b|."""
        va, vb = self.visible_new(view_a, radius_m), self.visible_new(view_b, radius_m)
        fp = len(np.intersect1d(va, vb, assume_unique=True))
        fn = self.n_new - (len(va) + len(vb) - fp)
        return fp + fn, fp, fn


@dataclass
class CandidateScores:
    """Scores of the 14 candidates: scores (14,) int64 = |V(v, R*_axis)|; radii_m (7,) R* per axis; losses
    (7,) L(R*) (NaN in const mode); n_hulls; searches: the per-axis search results (empty in const mode)."""

    scores: np.ndarray
    radii_m: np.ndarray
    losses: np.ndarray
    n_hulls: int
    searches: list[RadiusSearchResult]


def score_candidates(input_xyz: np.ndarray, pn_xyz: np.ndarray, cands: CandidateSet, mode: str,
                     options: PlannerOptions, const_radius_m: float | None = None) -> CandidateScores:
    """Score the candidates with the radius search `mode` ('faithful', 'log-grid' or 'const' with
    `const_radius_m`); options give log_grid_points / log_grid_refine."""
    vis = PredictedVisibility(input_xyz, pn_xyz, cands.eyes_xyz)
    scores = np.zeros(len(cands), dtype=np.int64)
    radii = np.zeros(N_AXES)
    losses = np.full(N_AXES, np.nan)
    searches: list[RadiusSearchResult] = []
    for k in range(N_AXES):
        a, b = 2 * k, 2 * k + 1
        if mode == "const":
            if const_radius_m is None:
                raise ValueError("score_candidates: mode 'const' needs const_radius_m")
            r_best = float(const_radius_m)
        else:
            def loss(r: float, a: int = a, b: int = b) -> float:
                return float(vis.axis_loss(a, b, r)[0])

            if mode == "faithful":
                res = faithful_radius_search(loss)
            elif mode == "log-grid":
                res = log_grid_radius_search(loss, options.log_grid_points, options.log_grid_refine)
            else:
                raise ValueError(f"score_candidates: unknown radius search {mode!r}")
            searches.append(res)
            r_best, losses[k] = res.radius_m, res.loss
        radii[k] = r_best
        scores[a] = len(vis.visible_new(a, r_best))
        scores[b] = len(vis.visible_new(b, r_best))
    return CandidateScores(scores, radii, losses, vis.n_hulls, searches)


def rank_candidates(scores: np.ndarray) -> np.ndarray:
    """Candidate indices by score, highest first; ties → the higher index first (the authors' reversed
    argsort)."""
    return np.argsort(np.asarray(scores), kind="stable")[::-1]

import math

import numpy as np
import pytest

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.hpr import hidden_point_removal
from sempnbv_cli.planners.candidates import candidate_set
from sempnbv_cli.planners.radius_search import (
    PredictedVisibility,
    faithful_radius_search,
    log_grid_radii,
    log_grid_radius_search,
    rank_candidates,
    score_candidates,
)


def test_faithful_rule_hand_traced():
    # V-shaped loss with its minimum at 300 m. Hand trace of the authors' rule (docs/planners.md), r = [1000, 1100]:
    #  it=10: L(1000)=700, L(1100)=800, g=-100 → step -250·ln 100 = -1151.3, clipped to 0.9·(10-1100) = -981
    #  it=9:  L(1100)=800, L(119)=181, g=619, r fell → g=-619 → -225·ln 619, clipped to 0.9·(10-119) = -98.1
    #  it=8:  L(119)=181, L(20.9)=279, g=-98, r fell → g=98 → +200·ln 98 = +916.99 → 937.89
    #  it=7:  L(20.9)=279, L(937.89)=638, g=-359 → -175·ln 359 = -1029.6, clipped to 0.9·(10-937.89) → 102.79
    #  … then 19.28, 573.13, 781.08, 380.76, 81.19 (the last one is never evaluated)
    calls = []

    def loss(r):
        calls.append(r)
        return float(round(abs(r - 300.0)))

    res = faithful_radius_search(loss)
    expected = [1000.0, 1100.0, 119.0, 20.9, 937.8935, 102.7893, 19.2789, 573.1310, 781.0752, 380.7598, 81.1866]
    np.testing.assert_allclose(res.sequence_m, expected, atol=1e-3)
    np.testing.assert_allclose(res.radii_m, expected[:9], atol=1e-3)          # L recorded at r[-2] only
    assert res.losses == [700, 800, 181, 279, 638, 197, 281, 273, 481]
    assert res.radius_m == pytest.approx(119.0) and res.loss == 181            # best-so-far, not the last
    assert len(calls) == 18                                                    # 9 iterations × 2 evaluations
    np.testing.assert_allclose(res.evaluated_m, sorted(expected[:10]), atol=1e-3)  # 10 distinct radii


def test_faithful_flat_loss_kick_pushes_radius_up():
    res = faithful_radius_search(lambda r: 5.0)
    # g = 0 → g = 0.05·r[-1] → step = iteration·25·ln(0.05·r[-1]) > 0
    assert res.sequence_m[2] == pytest.approx(1100 + 250 * math.log(55.0))
    assert np.all(np.diff(res.sequence_m[1:]) > 0) and max(res.sequence_m) < 1e5
    assert res.radius_m == 1000.0                                               # first of the ties


def test_log_grid_finds_min_of_u_shaped_loss():
    grid = log_grid_radii(9)
    np.testing.assert_allclose(grid, np.logspace(1, 5, 9))
    for r_min in (15.0, 80.0, 420.0, 7000.0, 9e4):
        def loss(r, r_min=r_min):
            return 1000.0 * (math.log10(r) - math.log10(r_min)) ** 2
        full = log_grid_radius_search(loss, 9, 0, patience=None)
        assert full.radius_m == pytest.approx(grid[np.argmin(np.abs(np.log10(grid / r_min)))])
        refined = log_grid_radius_search(loss, 9, 4, patience=None)
        # two rounds of bracket halving: within a quarter of the 0.5-decade grid step
        assert abs(math.log10(refined.radius_m / r_min)) <= 0.5 / 4 + 1e-9
        assert refined.loss <= full.loss and len(refined.radii_m) == 13
        early = log_grid_radius_search(loss, 9, 4, patience=2)                   # same answer, fewer calls
        assert early.radius_m == pytest.approx(refined.radius_m)
        assert len(early.radii_m) <= len(refined.radii_m)


def test_log_grid_refines_both_sides_of_an_asymmetric_minimum():
    x0 = math.log10(1300.0)

    def loss(r):            # shallow on the left, steep on the right: the left grid neighbour looks better
        x = math.log10(r)
        return 3.0 * (x0 - x) if x < x0 else 30.0 * (x - x0)

    res = log_grid_radius_search(loss, 9, 4)
    # grid best 1000 m; round 1 adds 562 and 1778, round 2 750 and 1333 → 1333 m
    np.testing.assert_allclose(sorted(res.radii_m)[-4:], [1333.52, 1778.28, 3162.28, 10000.0], rtol=1e-4)
    assert res.radius_m == pytest.approx(10 ** 3.125) and abs(math.log10(res.radius_m) - x0) < 0.02


def test_log_grid_early_stop_counts():
    evaluated = []

    def loss(r):
        evaluated.append(r)
        return abs(math.log10(r) - 2.0)           # minimum at 100 m = grid point 3 of 9

    log_grid_radius_search(loss, 9, 0, patience=2)
    np.testing.assert_allclose(evaluated, np.logspace(1, 5, 9)[:5])


def _two_blobs(rng):
    """P_i: a disc at z = 0.30 (observed top); P_n: a disc 3 cm below it plus a side patch."""
    a = rng.uniform(0, 2 * np.pi, 1500)
    r = 0.08 * np.sqrt(rng.uniform(0, 1, 1500))
    disc = np.column_stack([r * np.cos(a), r * np.sin(a), np.full(1500, 0.30)])
    below = disc[:800] + [0, 0, -0.03]
    side = np.column_stack([np.full(300, 0.12), rng.uniform(-0.05, 0.05, 300), rng.uniform(0.22, 0.32, 300)])
    return disc, np.vstack([below, side])


def test_axis_loss_and_scores_match_direct_hpr():
    rng = np.random.default_rng(0)
    inp, pn = _two_blobs(rng)
    cands = candidate_set(pn, 0.4)
    vis = PredictedVisibility(inp, pn, cands.eyes_xyz)
    occl = np.vstack([inp, pn])
    R = 300.0
    v0 = hidden_point_removal(occl, cands.eyes_xyz[0], R)
    v1 = hidden_point_removal(occl, cands.eyes_xyz[1], R)
    a, b = set(v0[v0 >= len(inp)] - len(inp)), set(v1[v1 >= len(inp)] - len(inp))
    L, fp, fn = vis.axis_loss(0, 1, R)
    assert fp == len(a & b) and fn == len(pn) - len(a | b) and L == fp + fn
    np.testing.assert_array_equal(vis.visible_new(0, R), sorted(a))
    # const mode scores = |V(v, R)| per candidate, straight from HPR
    s = score_candidates(inp, pn, cands, "const", PlannerOptions(), const_radius_m=R)
    assert s.scores[0] == len(a) and s.scores[1] == len(b)
    np.testing.assert_allclose(s.radii_m, R)


@pytest.mark.parametrize("mode", ["faithful", "log-grid"])
def test_score_candidates_searches_per_axis(mode):
    rng = np.random.default_rng(1)
    inp, pn = _two_blobs(rng)
    cands = candidate_set(pn, 0.4)
    opts = PlannerOptions(radius_search=mode, log_grid_points=5, log_grid_refine=2)
    s = score_candidates(inp, pn, cands, mode, opts)
    assert len(s.searches) == 7 and s.scores.shape == (14,)
    vis = PredictedVisibility(inp, pn, cands.eyes_xyz)
    for k, res in enumerate(s.searches):
        assert res.radius_m == s.radii_m[k] and res.loss == min(res.losses)
        assert 10.0 <= res.radius_m <= 1e5
        assert vis.axis_loss(2 * k, 2 * k + 1, res.radius_m)[0] == res.loss
        assert s.scores[2 * k] == len(vis.visible_new(2 * k, res.radius_m))
    # memoised: never more hulls than distinct (view, radius) pairs evaluated
    distinct = sum(len(res.evaluated_m) for res in s.searches) * 2
    assert s.n_hulls == distinct


def test_rank_candidates_ties_to_higher_index():
    np.testing.assert_array_equal(rank_candidates(np.array([5, 9, 5, 1, 9])), [4, 1, 2, 0, 3])

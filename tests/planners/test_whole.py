import numpy as np
import pytest
from synth_planning import CENTRE, FakeCompleter, fibonacci_sphere

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.planners.base import TIMING_KEYS, PlanContext
from sempnbv_cli.planners.candidates import GROUND_CLEARANCE_M, min_camera_z
from sempnbv_cli.planners.prediction import completion_input
from sempnbv_cli.planners.whole import WholeNBVPlanner, plan_segment
from sempnbv_cli.sensors.poses import camera_centre, optical_axis
from sempnbv_cli.sensors.samplers import top_down_pose

FAST = PlannerOptions(log_grid_points=5, log_grid_refine=1)
N_PRED = 2500


def _ctx(reachable=lambda T: True, options=FAST) -> PlanContext:
    """The plant is a sphere whose +x half has been observed; the prediction is the full sphere."""
    dense = fibonacci_sphere(4000)
    obs = dense[dense[:, 0] > 0]
    n = len(obs)
    return PlanContext(step=1, n_views=8, centre_world=CENTRE, radius_m=0.4,
                       observed=LabeledPoints(obs, np.full(n, 2), np.ones(n)),
                       captured_T_world_cam=top_down_pose(CENTRE)[None], is_reachable=reachable,
                       rng=np.random.default_rng(0), options=options, completer=FakeCompleter(fibonacci_sphere(N_PRED)))


def test_whole_picks_a_candidate_facing_the_unobserved_side():
    ctx = _ctx()
    res = WholeNBVPlanner(None, FAST).plan(ctx)
    seg = plan_segment("whole", ctx.observed.xyz, FakeCompleter(fibonacci_sphere(N_PRED)), FAST, 0.4, "log-grid")
    cand = res.info["candidate"]
    np.testing.assert_allclose(res.T_world_cam, seg.candidates.T_world_cam[cand])
    assert cand == seg.order[0] and res.info["n_tried"] == 1
    eye = camera_centre(res.T_world_cam)
    assert eye[0] < CENTRE[0] - 0.25                                   # on the unobserved −x side
    pn_mean = seg.pn_xyz.mean(axis=0)
    assert pn_mean[0] < -0.03                                          # P_n is the −x half
    np.testing.assert_allclose(optical_axis(res.T_world_cam), (pn_mean - eye) / np.linalg.norm(pn_mean - eye),
                               atol=1e-9)
    assert res.info["score"] == max(res.info["scores"]) > 0.5 * res.info["n_new"]
    assert res.info["radius_m"] == seg.scores.radii_m[seg.candidates.axis_of[cand]]
    assert set(res.timings_s) == set(TIMING_KEYS) and min(res.timings_s.values()) >= 0
    np.testing.assert_allclose(res.predicted_xyz, fibonacci_sphere(N_PRED), atol=1e-6)
    # the completer saw the completion input: ≤ 2,000 points of the observed half
    inp = ctx.completer.inputs[0]
    assert len(inp) <= 2000 and inp[:, 0].min() > -1e-3
    np.testing.assert_allclose(inp, completion_input(ctx.observed.xyz))


def test_unreachable_candidates_are_skipped():
    first = WholeNBVPlanner(None, FAST).plan(_ctx())
    banned = camera_centre(first.T_world_cam)

    def reach(T):
        return not np.allclose(camera_centre(T), banned)

    ctx = _ctx(reach)
    res = WholeNBVPlanner(None, FAST).plan(ctx)
    assert res.info["n_tried"] == 2 and res.T_world_cam is not None
    assert not np.allclose(camera_centre(res.T_world_cam), banned)
    # the runner-up: the next candidate by score whose camera is high enough
    seg = plan_segment("whole", ctx.observed.xyz, FakeCompleter(fibonacci_sphere(N_PRED)), FAST, 0.4, "log-grid")
    high = [int(i) for i in seg.order if seg.candidates.eyes_xyz[i, 2] > min_camera_z(ctx.observed.xyz)]
    assert high[0] == first.info["candidate"] and res.info["candidate"] == high[1]
    none = WholeNBVPlanner(None, FAST).plan(_ctx(lambda T: False))
    assert none.T_world_cam is None and none.info["candidate"] is None
    assert none.info["n_tried"] + none.info["n_below_min_z"] == 14


def test_low_cameras_are_never_chosen():
    ctx = _ctx()
    z_min = min_camera_z(ctx.observed.xyz)
    assert z_min == pytest.approx(max(GROUND_CLEARANCE_M, ctx.observed.xyz[:, 2].min()))
    seen = []

    def reach(T):
        seen.append(T[2, 3])
        return False

    res = WholeNBVPlanner(None, FAST).plan(_ctx(reach))
    assert min(seen) > z_min                                         # low poses are not even tried
    seg = plan_segment("whole", ctx.observed.xyz, FakeCompleter(fibonacci_sphere(N_PRED)), FAST, 0.4, "log-grid")
    assert res.info["n_below_min_z"] == int((seg.candidates.eyes_xyz[:, 2] <= z_min).sum())


def test_faithful_search_arg_and_bad_arg():
    p = WholeNBVPlanner("faithful", FAST)
    assert p.search == "faithful" and p.name == "whole:faithful" and p.needs_completer
    res = p.plan(_ctx())
    assert res.info["search"] == "faithful" and res.T_world_cam is not None
    # memoised: two hulls per distinct radius of each axis' search (≤ 10: a loss step of exactly ±1 gives
    # the rule a zero step, so a radius can repeat)
    ctx = _ctx()
    seg = plan_segment("whole", ctx.observed.xyz, ctx.completer, FAST, 0.4, "faithful")
    assert res.info["n_hulls"] == 2 * sum(len(r.evaluated_m) for r in seg.scores.searches) <= 140
    with pytest.raises(ValueError):
        WholeNBVPlanner("nonsense", FAST)


def test_empty_observation_stays_put():
    ctx = _ctx()
    ctx.observed = LabeledPoints(np.zeros((0, 3)), np.zeros(0), np.zeros(0))
    res = WholeNBVPlanner(None, FAST).plan(ctx)
    assert res.T_world_cam is None and res.info["n_tried"] == 0


def test_no_new_points_falls_back_to_the_prediction():
    ctx = _ctx()
    inp = completion_input(ctx.observed.xyz)
    ctx.completer = FakeCompleter(inp)                               # the "prediction" adds nothing
    res = WholeNBVPlanner(None, FAST).plan(ctx)
    assert res.info["fallback"] == "pn-from-prediction" and res.info["n_new"] < 10
    assert res.T_world_cam is not None and max(res.info["scores"]) > 0


def test_pn_cap_subsamples_the_scored_points_but_keeps_the_count_and_the_choice():
    """options.pn_max_points FPS-reduces P_n before the HPR search: the scored set shrinks to the cap, n_new
    stays |P_n| (the SemP-NBV organ ratio), and the half-observed sphere still gets a view of its hidden side."""
    ctx = _ctx()
    full = plan_segment("whole", ctx.observed.xyz, FakeCompleter(fibonacci_sphere(N_PRED)),
                        FAST.model_copy(update={"pn_max_points": 0}), 0.4, "log-grid")
    capped_opts = FAST.model_copy(update={"pn_max_points": 300})
    capped = plan_segment("whole", ctx.observed.xyz, FakeCompleter(fibonacci_sphere(N_PRED)), capped_opts, 0.4,
                          "log-grid")
    assert len(full.pn_xyz) > 300 and len(capped.pn_xyz) == 300
    assert capped.n_new == full.n_new == len(full.pn_xyz)
    assert {tuple(p) for p in capped.pn_xyz.round(9)} <= {tuple(p) for p in full.pn_xyz.round(9)}
    res = WholeNBVPlanner(None, capped_opts).plan(_ctx(options=capped_opts))
    assert camera_centre(res.T_world_cam)[0] < CENTRE[0] - 0.25


def test_occluder_cap_reduces_the_hpr_cloud_and_keeps_the_choice(monkeypatch):
    """options.hpr_occluder_max_points FPS-reduces P_i before the HPR search (P_n untouched); the half-observed
    sphere still gets a view of its hidden side."""
    import sempnbv_cli.planners.whole as whole

    seen = []
    real = whole.score_candidates
    monkeypatch.setattr(whole, "score_candidates",
                        lambda occ, pn, *a, **k: seen.append((len(occ), len(pn))) or real(occ, pn, *a, **k))
    ctx = _ctx()
    n_inp = len(completion_input(ctx.observed.xyz))
    for cap, expected in ((0, n_inp), (150, 150)):
        opts = FAST.model_copy(update={"hpr_occluder_max_points": cap})
        res = WholeNBVPlanner(None, opts).plan(_ctx(options=opts))
        assert seen[-1][0] == expected and n_inp > 150
        assert camera_centre(res.T_world_cam)[0] < CENTRE[0] - 0.25
    assert seen[0][1] == seen[-1][1]


def test_revisit_exclusion_skips_candidates_near_captured_views():
    """With options.revisit_min_deg, a candidate within that angle of a captured view is passed over (the next
    admissible one is taken); if all are revisits, the best revisit is still taken."""
    from sempnbv_cli.planners.whole import choose_reachable, near_captured
    from sempnbv_cli.sensors.poses import look_at

    eyes = CENTRE + 0.4 * np.array([[-1.0, 0, 0], [0, -1.0, 0], [1.0, 0, 0]])
    T = np.stack([look_at(e, CENTRE) for e in eyes])
    opts = FAST.model_copy(update={"revisit_min_deg": 20.0})
    captured = look_at(CENTRE + 0.4 * np.array([-0.98, 0.2, 0.0]) / np.hypot(0.98, 0.2), CENTRE)[None]   # 11.5°
    ctx = _ctx(options=opts)
    ctx.captured_T_world_cam = captured
    np.testing.assert_array_equal(near_captured(T, ctx), [True, False, False])
    assert choose_reachable(T, ctx, 0.0)[0] == 1
    ctx.captured_T_world_cam = T                                      # everything captured: take the best anyway
    assert choose_reachable(T, ctx, 0.0)[0] == 0
    ctx.options = FAST.model_copy(update={"revisit_min_deg": 0.0})   # off: the authors' behaviour
    ctx.captured_T_world_cam = captured
    assert choose_reachable(T, ctx, 0.0)[0] == 0

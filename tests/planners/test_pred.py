import numpy as np
import pytest
from synth_planning import CENTRE, FakeCompleter, fibonacci_sphere

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.hpr import hidden_point_removal
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.planners.base import TIMING_KEYS, PlanContext
from sempnbv_cli.planners.pred import (
    PredNBVPlanner,
    PredRingsPlanner,
    nearest_good_candidate,
    parse_radius_arg,
    pixel_gain,
    ring_candidates,
)
from sempnbv_cli.planners.prediction import completion_input, predicted_new_points
from sempnbv_cli.planners.whole import plan_segment
from sempnbv_cli.sensors.poses import camera_centre, look_at, optical_axis
from sempnbv_cli.sensors.samplers import top_down_pose


def _ctx(reachable=lambda T: True, current=None):
    dense = fibonacci_sphere(6000)
    obs = dense[dense[:, 0] > 0]                       # the +x half is observed
    n = len(obs)
    cur = top_down_pose(CENTRE) if current is None else current
    return PlanContext(step=1, n_views=8, centre_world=CENTRE, radius_m=0.4,
                       observed=LabeledPoints(obs, np.full(n, 2), np.ones(n)),
                       captured_T_world_cam=cur[None], is_reachable=reachable,
                       rng=np.random.default_rng(0), options=PlannerOptions(),
                       completer=FakeCompleter(fibonacci_sphere(3000)))


def test_parse_radius_arg():
    assert parse_radius_arg("r100") == 100.0 and parse_radius_arg("r10000") == 1e4 and parse_radius_arg(None) == 100
    for bad in ("100", "r", "r-5", "x100", "r0"):
        with pytest.raises(ValueError):
            parse_radius_arg(bad)


def test_pred_nbv_uses_the_constant_radius():
    ctx = _ctx()
    p = PredNBVPlanner("r1000", PlannerOptions())
    assert p.name == "pred:r1000" and p.needs_completer and not p.needs_ground_truth
    res = p.plan(ctx)
    assert res.info["search"] == "const" and res.info["radius_m"] == 1000.0
    assert res.info["axis_radii_m"] == [1000.0] * 7 and res.info["n_hulls"] == 14
    # the score of the chosen view equals a direct HPR count of P_n behind P_i ∪ P_n at R = 1000
    inp = completion_input(ctx.observed.xyz)
    pn = predicted_new_points(fibonacci_sphere(3000), inp, 0.002, 0.001)
    vis = hidden_point_removal(np.vstack([inp, pn]), camera_centre(res.T_world_cam), 1000.0)
    assert res.info["score"] == int((vis >= len(inp)).sum()) == max(res.info["scores"])
    assert camera_centre(res.T_world_cam)[0] < -0.2                   # facing the unobserved half
    seg = plan_segment("whole", ctx.observed.xyz, ctx.completer, PlannerOptions(), 0.4, "const", 1000.0)
    np.testing.assert_allclose(res.T_world_cam, seg.candidates.T_world_cam[seg.order[0]])


def test_ring_candidates_geometry():
    pred = fibonacci_sphere(2000) + [0, 0, 0.05] * np.linspace(0, 1, 2000)[:, None]   # a little taller than wide
    eyes, poses = ring_candidates(pred)
    assert eyes.shape == (36, 3) and poses.shape == (36, 4, 4)
    c = pred.mean(0)
    r_max = np.linalg.norm(pred - c, axis=1).max()
    h_max = (pred[:, 2] - c[2]).max()
    horiz = np.linalg.norm(eyes[:, :2] - c[:2], axis=1)
    np.testing.assert_allclose(horiz[:12], 1.5 * r_max)
    np.testing.assert_allclose(horiz[12:], 1.2 * r_max)
    np.testing.assert_allclose(eyes[:12, 2], c[2])
    np.testing.assert_allclose(eyes[12:24, 2], c[2] + h_max / 2)
    np.testing.assert_allclose(eyes[24:, 2], c[2] - h_max / 2)
    az = np.degrees(np.arctan2(eyes[:12, 1] - c[1], eyes[:12, 0] - c[0])) % 360
    np.testing.assert_allclose(az, np.arange(0, 360, 30), atol=1e-9)
    ax = optical_axis(poses)
    np.testing.assert_allclose(ax[:, 2], 0.0, atol=1e-12)                       # horizontal cameras
    to_axis = np.column_stack([c[0] - eyes[:, 0], c[1] - eyes[:, 1]])
    np.testing.assert_allclose(ax[:, :2], to_axis / np.linalg.norm(to_axis, axis=1, keepdims=True), atol=1e-12)


def test_pixel_gain_counts_distinct_pixels_of_visible_new_points():
    T = look_at(np.array([0.0, 0.0, 1.0]), np.zeros(3))
    # two new points 0.1 mm apart (same pixel), one new point hidden behind them, one old point
    pts = np.array([[0.0, 0.0, 0.0], [1e-4, 0.0, 0.0], [0.0, 0.0, -0.2], [0.3, 0.3, 0.0]])
    pts = np.vstack([pts, np.random.default_rng(0).uniform(-0.05, 0.05, (40, 3)) + [0.5, 0.5, 0.0]])
    new = np.zeros(len(pts), dtype=bool)
    new[:3] = True
    gain, radius = pixel_gain(pts, new, T)
    vis = hidden_point_removal(pts, T[:3, 3], radius)
    assert 0 in vis and 1 in vis
    assert gain == 1 + int(2 in vis)
    cam = (pts - T[:3, 3]) @ T[:3, :3]
    assert radius == pytest.approx(100 * np.linalg.norm(cam.max(0) - cam.min(0)))


def test_nearest_good_candidate_rule():
    eyes = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]])
    cur = np.zeros(3)
    # normalised = s / (max + 1): candidate 0 is at the current pose (never chosen), 1 is below 90 %
    assert nearest_good_candidate(np.array([100, 50, 95, 99]), eyes, cur) == 2
    assert nearest_good_candidate(np.array([100, 95, 20, 99]), eyes, cur) == 1
    # none above 90 % but the current pose → the farthest
    assert nearest_good_candidate(np.array([100, 10, 20, 30]), eyes, cur) == 3


def test_pred_rings_plan_faces_unobserved_side_and_respects_reachability():
    ctx = _ctx()
    p = PredRingsPlanner(None, PlannerOptions())
    res = p.plan(ctx)
    eyes, poses = ring_candidates(fibonacci_sphere(3000))
    cand = res.info["candidate"]
    np.testing.assert_allclose(res.T_world_cam, poses[cand])
    assert set(res.timings_s) == set(TIMING_KEYS)
    scores = res.info["scores"]
    idx = np.array(list(scores))
    assert cand == idx[nearest_good_candidate(np.array(list(scores.values())), eyes[idx], CENTRE + [0, 0, 0.4])]
    assert scores[cand] > 0.9 * (max(scores.values()) + 1)
    # on the middle ring (1.5 r_max) the view of the unobserved half gains most, the observed side least.
    # (The top and bottom rings sit 2–3 cm from this sphere, where HPR at 100 × diameter also "sees" far-side
    # points: Pred-NBV's false positives on close views, so no side assertion is made for them.)
    mid = [scores[i] for i in range(12)]
    assert int(np.argmax(mid)) in (5, 6, 7) and int(np.argmin(mid)) in (11, 0, 1)
    # only reachable candidates are scored and chosen
    res2 = PredRingsPlanner(None, PlannerOptions()).plan(_ctx(lambda T: T[0, 3] > CENTRE[0]))
    assert camera_centre(res2.T_world_cam)[0] > CENTRE[0]
    assert all(eyes[i, 0] > CENTRE[0] for i in res2.info["scores"])
    none = PredRingsPlanner(None, PlannerOptions()).plan(_ctx(lambda T: False))
    assert none.T_world_cam is None and none.info["n_admissible"] == 0
    with pytest.raises(ValueError):
        PredRingsPlanner("r100", PlannerOptions())

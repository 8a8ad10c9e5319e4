import math

import numpy as np
import pytest

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.planners.base import PlanContext
from sempnbv_cli.planners.even import EvenSpacePlanner, even_view_count, grid_angles, grid_indices

CENTRE = np.array([0.3, -0.2, 0.15])


def _ctx(step, reachable=lambda T: True, seed=0):
    empty = LabeledPoints(np.zeros((0, 3), np.float32), np.zeros(0, np.uint8), np.zeros(0, np.uint16))
    return PlanContext(step=step, n_views=8, centre_world=CENTRE, radius_m=0.4, observed=empty,
                       captured_T_world_cam=np.eye(4)[None], is_reachable=reachable,
                       rng=np.random.default_rng(seed))


def _polar_azimuth_deg(T):
    d = T[:3, 3] - CENTRE
    return (math.degrees(math.acos(d[2] / np.linalg.norm(d))),
            math.degrees(math.atan2(d[1], d[0])) % 360.0)


@pytest.mark.parametrize("n, views", [(2, 40), (4, 20), (11, 8), (38, 3)])
def test_view_counts_and_indices(n, views):
    assert even_view_count(n) == views                       # the paper's 3 … 40 images
    idx = grid_indices(n)
    assert idx == [n * i for i in range(1, views)]
    assert max(idx) < 80 <= max(idx) + n
    assert EvenSpacePlanner(str(n), PlannerOptions()).n_views == views


def test_paper_grid_n11_angles():
    phi, theta = grid_angles(np.array(grid_indices(11)), "paper")
    expected = [(27, 45), (45, 90), (63, 135), (81, 180), (9, 247.5), (27, 292.5), (45, 337.5)]
    np.testing.assert_allclose(np.degrees(np.stack([phi, theta], 1)), expected, atol=1e-9)


def test_paper_grid_n2_is_checkerboard():
    phi, theta = grid_angles(np.array([0] + grid_indices(2)), "paper")
    row = np.rint((np.degrees(phi) - 9.0) / 18.0).astype(int)
    col = np.rint(np.degrees(theta) / 22.5).astype(int)
    # the paper: "n = 2 produces a checkerboard pattern" — exactly the cells with even row + column
    assert set(zip(row.tolist(), col.tolist())) == {(r, c) for r in range(5) for c in range(16) if (r + c) % 2 == 0}


def test_authors_code_grid_wedge_and_n11():
    phi, theta = grid_angles(np.arange(80), "authors-code")
    assert np.degrees(theta).max() <= 90.0 + 1e-9
    assert np.degrees(phi).min() >= 9.0 - 1e-9 and np.degrees(phi).max() <= 64.8 + 1e-9
    phi, theta = grid_angles(np.array(grid_indices(11)), "authors-code")
    expected = [(16.2, 0), (32.4, 22.5), (48.6, 45), (64.8, 45), (9, 67.5), (16.2, 90), (32.4, 90)]
    np.testing.assert_allclose(np.degrees(np.stack([phi, theta], 1)), expected, atol=1e-9)


def test_plan_poses_on_grid_without_jitter():
    opts = PlannerOptions(even_jitter=False)
    planner = EvenSpacePlanner("11", opts)
    for step, (phi, theta) in enumerate([(27, 45), (45, 90), (63, 135), (81, 180)], start=1):
        r = planner.plan(_ctx(step))
        np.testing.assert_allclose(_polar_azimuth_deg(r.T_world_cam), (phi, theta), atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(r.T_world_cam[:3, 3] - CENTRE), 0.4)
        np.testing.assert_allclose(r.T_world_cam[:3, 2], (CENTRE - r.T_world_cam[:3, 3]) / 0.4, atol=1e-12)
        assert r.info["moved_deg"] == 0 and r.info["grid_index"] == 11 * step
        assert set(r.timings_s) <= {"candidates", "other"}


def test_jitter_bounds_and_determinism():
    planner = EvenSpacePlanner(None, PlannerOptions())
    offsets = []
    for seed in range(200):
        r = planner.plan(_ctx(2, seed=seed))
        off = np.array(r.info["target_offset_m"])
        offsets.append(off)
        eye, axis = r.T_world_cam[:3, 3], r.T_world_cam[:3, 2]
        # the optical axis passes through the jittered target; the eye stays on the sphere around the centre
        to_target = CENTRE + off - eye
        np.testing.assert_allclose(axis, to_target / np.linalg.norm(to_target), atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(eye - CENTRE), 0.4)
    offsets = np.array(offsets)
    assert np.all(np.abs(offsets[:, :2]) <= 0.05) and np.all((offsets[:, 2] >= 0) & (offsets[:, 2] <= 0.10))
    assert offsets[:, 0].min() < -0.04 and offsets[:, 0].max() > 0.04 and offsets[:, 2].max() > 0.09
    a, b = planner.plan(_ctx(3, seed=7)), planner.plan(_ctx(3, seed=7))
    np.testing.assert_array_equal(a.T_world_cam, b.T_world_cam)


def test_unreachable_pose_moves_up_meridian():
    def below_70(T):                                         # a fake arm: nothing beyond 70° polar angle
        return _polar_azimuth_deg(T)[0] <= 70.0 + 1e-9

    planner = EvenSpacePlanner("11", PlannerOptions(even_jitter=False))
    r = planner.plan(_ctx(4, reachable=below_70))             # grid index 44: (81°, 180°)
    phi, theta = _polar_azimuth_deg(r.T_world_cam)
    assert r.info["moved_deg"] == 11.0 and r.info["n_tried"] == 12 and r.info["moved"]
    assert phi == pytest.approx(70.0) and theta == pytest.approx(180.0)
    r = planner.plan(_ctx(3, reachable=below_70))             # (63°, 135°) is reachable as is
    assert r.info["moved_deg"] == 0 and _polar_azimuth_deg(r.T_world_cam)[0] == pytest.approx(63.0)


def test_nothing_reachable_keeps_camera():
    r = EvenSpacePlanner("11", PlannerOptions()).plan(_ctx(1, reachable=lambda T: False))
    assert r.T_world_cam is None and r.info["n_tried"] == 28  # 27°, 26°, …, 0°


def test_step_beyond_grid_raises():
    planner = EvenSpacePlanner("38", PlannerOptions())
    planner.plan(_ctx(2))
    with pytest.raises(ValueError, match=r"n=38 gives 3 views"):
        planner.plan(_ctx(3))
    with pytest.raises(ValueError):
        EvenSpacePlanner("x", PlannerOptions())
    with pytest.raises(ValueError, match=r"step must be 1 … 79 .*not 0"):
        EvenSpacePlanner("0", PlannerOptions())
    assert EvenSpacePlanner("79", PlannerOptions()).n_views == 2
    with pytest.raises(ValueError, match=r"step must be 1 … 79 .*not 1000"):   # not a top-down-only episode
        EvenSpacePlanner("1000", PlannerOptions())

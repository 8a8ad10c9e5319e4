import numpy as np
import pytest

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.planners.base import PlanContext
from sempnbv_cli.planners.even import paper_grid_poses
from sempnbv_cli.planners.random_views import RandomPlanner
from sempnbv_cli.sensors.samplers import top_down_pose

CENTRE = np.array([-0.1, 0.4, 0.2])


def _ctx(rng, reachable=lambda T: True, captured=None):
    empty = LabeledPoints(np.zeros((0, 3), np.float32), np.zeros(0, np.uint8), np.zeros(0, np.uint16))
    captured = top_down_pose(CENTRE)[None] if captured is None else captured
    return PlanContext(step=len(captured), n_views=8, centre_world=CENTRE, radius_m=0.4, observed=empty,
                       captured_T_world_cam=captured, is_reachable=reachable, rng=rng)


def test_random_poses_on_hemisphere_reachable_and_uniform():
    def east(T):                                  # a fake arm that reaches only the x > centre half
        return T[0, 3] > CENTRE[0]

    planner, rng = RandomPlanner(None, PlannerOptions()), np.random.default_rng(3)
    eyes, tried = [], []
    for _ in range(2000):
        r = planner.plan(_ctx(rng, east))
        T = r.T_world_cam
        assert east(T)
        np.testing.assert_allclose(T[:3, 2], (CENTRE - T[:3, 3]) / 0.4, atol=1e-12)  # looks at the centre
        eyes.append(T[:3, 3])
        tried.append(r.info["n_tried"])
    d = np.array(eyes) - CENTRE
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 0.4)
    assert np.all(d[:, 2] >= 0)
    cos_phi = d[:, 2] / 0.4                       # uniform by area ⇔ cos φ ~ U[0, 1]
    assert abs(cos_phi.mean() - 0.5) < 0.02 and abs(np.mean(cos_phi < 0.3) - 0.3) < 0.03
    azimuth = np.arctan2(d[:, 1], d[:, 0])
    assert abs(np.mean(np.abs(azimuth) < np.pi / 4) - 0.5) < 0.04   # uniform over the reachable half
    assert 1.8 < np.mean(tried) < 2.2             # half of the draws are reachable: ≈ 2 tries per plan


def test_random_deterministic_and_bounded_tries():
    a = RandomPlanner(None, PlannerOptions()).plan(_ctx(np.random.default_rng(1)))
    b = RandomPlanner(None, PlannerOptions()).plan(_ctx(np.random.default_rng(1)))
    np.testing.assert_array_equal(a.T_world_cam, b.T_world_cam)
    r = RandomPlanner(None, PlannerOptions(), max_tries=17).plan(_ctx(np.random.default_rng(1), lambda T: False))
    assert r.T_world_cam is None and r.info["n_tried"] == 17


def test_random_grid_mode_picks_uncaptured_grid_pose():
    grid = paper_grid_poses(CENTRE, 0.4)
    captured = np.concatenate([top_down_pose(CENTRE)[None], grid[:79]])
    r = RandomPlanner("grid", PlannerOptions()).plan(_ctx(np.random.default_rng(0), captured=captured))
    np.testing.assert_allclose(r.T_world_cam, grid[79])     # the only grid pose not captured yet
    with pytest.raises(ValueError):
        RandomPlanner("bogus", PlannerOptions())

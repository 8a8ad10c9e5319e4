import math

import numpy as np
import pytest

from sempnbv_cli.config.nbv import ArmConfig
from sempnbv_cli.robot.arm import ArmModel
from sempnbv_cli.robot.timing import (
    SystemTimeModel,
    even_space_sequence,
    sequence_move_times_s,
    trapezoid_time_s,
)


@pytest.mark.parametrize("d, t", [(0.5, 0.45), (1.0, 0.68), (2.0, 1.15), (math.pi, 1.68), (2 * math.pi, 3.15)])
def test_trapezoid_matches_reference_table(d, t):
    """docs/robot.md, joint-move time: v = 2.14 rad/s, a = 10 rad/s²."""
    assert trapezoid_time_s(d, 2.14, 10.0) == pytest.approx(t, abs=0.005)


def test_trapezoid_triangular_branch_and_continuity():
    v, a = 2.14, 10.0
    assert trapezoid_time_s(0.2, v, a) == pytest.approx(2 * math.sqrt(0.02))      # never reaches 2.14 rad/s
    assert trapezoid_time_s(0.0, v, a) == 0.0
    d_switch = v * v / a                                                          # 0.458 rad, 0.214 s ramps
    assert trapezoid_time_s(d_switch * (1 - 1e-9), v, a) == pytest.approx(trapezoid_time_s(d_switch, v, a))
    assert trapezoid_time_s(d_switch, v, a) == pytest.approx(2 * v / a)
    # MoveIt's 1 rad/s² fallback: 2√D below 4.58 rad, D/v + 2.14 s above
    assert trapezoid_time_s(1.0, v, 1.0) == pytest.approx(2.0)
    assert trapezoid_time_s(5.0, v, 1.0) == pytest.approx(5.0 / v + 2.14)
    assert trapezoid_time_s(-1.0, v, a) == trapezoid_time_s(1.0, v, a)
    with pytest.raises(ValueError):
        trapezoid_time_s(1.0, 0.0, a)


def test_even_space_sequences_follow_paper_grid():
    """docs/planners.md, even-space: step 11 → top view, (27°,45°), (45°,90°), (63°,135°), (81°,180°) lifted,
    (9°,247.5°), (27°,292.5°), (45°,337.5°); step 4 → 20 views."""
    centre = np.array([0.1, 0.2, 0.3])
    arm = ArmModel(ArmConfig(), centre)
    poses = even_space_sequence(arm, 11)
    assert len(poses) == 8 and len(even_space_sequence(arm, 4)) == 20
    eyes = np.array([T[:3, 3] for T in poses]) - centre
    np.testing.assert_allclose(np.linalg.norm(eyes, axis=1), 0.4, atol=1e-12)
    phi = np.degrees(np.arccos(eyes[:, 2] / 0.4))
    theta = np.degrees(np.arctan2(eyes[1:, 1], eyes[1:, 0])) % 360
    np.testing.assert_allclose(phi[[0, 1, 2, 3, 5, 6, 7]], [0, 27, 45, 63, 9, 27, 45], atol=1e-5)
    assert 75 <= phi[4] < 81
    np.testing.assert_allclose(theta, [45, 90, 135, 180, 247.5, 292.5, 337.5], atol=1e-9)
    assert all(arm.is_reachable(T) for T in poses)


@pytest.fixture(scope="module")
def nearest_fit():
    return SystemTimeModel.fit_to_paper(ArmConfig())


def test_fit_reproduces_paper_even_space_times(nearest_fit):
    model = nearest_fit
    assert model.label == "modelled"
    arm = ArmModel(ArmConfig(), np.zeros(3))
    for n_views, step, paper_s in ((8, 11, 100.2), (20, 4, 234.2)):
        moves = sequence_move_times_s(arm, even_space_sequence(arm, step))
        assert len(moves) == n_views - 1
        assert model.episode_s([0.0] * len(moves), moves) == pytest.approx(paper_s, abs=1e-9)
    # docs/robot.md, system time: joint motion explains only ≈ 1 s per view; the fitted overheads carry the rest
    assert 9.0 < model.per_view_s < 12.0 and 5.0 < model.per_plant_s < 15.0
    assert model.calibration["move_total_8_s"] < model.calibration["move_total_20_s"]


def test_fit_random_branch_reproduces_paper_with_its_move_totals():
    model = SystemTimeModel.fit_to_paper(ArmConfig(ik_branch="random"))
    m8, m20 = model.calibration["move_total_8_s"], model.calibration["move_total_20_s"]
    assert model.per_plant_s + 8 * model.per_view_s + m8 == pytest.approx(100.2, abs=1e-9)
    assert model.per_plant_s + 20 * model.per_view_s + m20 == pytest.approx(234.2, abs=1e-9)
    # random IK branches move far more (≈ 22 s and ≈ 58 s) than the nearest branch
    assert 15.0 < m8 < 30.0 and 45.0 < m20 < 75.0
    assert model.per_view_s < SystemTimeModel.fit_to_paper(ArmConfig()).per_view_s


def test_episode_s_sums_overheads_planning_and_motion(nearest_fit):
    m = SystemTimeModel(per_plant_s=10.0, per_view_s=2.0)
    assert m.label == "modelled"
    assert m.episode_s([1.0, 0.5], [0.25, 0.25]) == pytest.approx(10.0 + 3 * 2.0 + 1.5 + 0.5)
    assert m.episode_s([], []) == pytest.approx(12.0)              # one view: the top-down view only
    with pytest.raises(ValueError):
        m.episode_s([1.0], [])
    # slower motion limits mean longer modelled moves, hence a different fit
    slow = SystemTimeModel.fit_to_paper(ArmConfig(joint_accel_rad_s2=1.0))
    assert slow.calibration["move_total_8_s"] > nearest_fit.calibration["move_total_8_s"]

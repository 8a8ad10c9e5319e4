import math

import numpy as np
import pytest

from sempnbv_cli.config.nbv import ArmConfig
from sempnbv_cli.errors import ConfigError
from sempnbv_cli.robot.arm import ArmModel, lift_on_meridian
from sempnbv_cli.robot.kinematics import Q_LOWER_RAD, Q_UPPER_RAD, within_limits
from sempnbv_cli.sensors import hemisphere_grid, hemisphere_grid_poses, look_at, look_at_batch, top_down_pose

CENTRE = np.array([0.6, -0.6, 0.25])


@pytest.fixture(scope="module")
def arm():
    return ArmModel(ArmConfig(), CENTRE)


def _errors(T_a, T_b):
    pos = np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])
    rot = np.arccos(np.clip((np.trace(T_a[:3, :3].T @ T_b[:3, :3]) - 1) / 2, -1, 1))
    return pos, rot


def _roll(T, angle):
    c, s = math.cos(angle), math.sin(angle)
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return out


def _authors_rpy_pose(eye, target):
    """`XARM6MoveIt::move_and_look_at` (the authors' code): yaw = atan2(d_y, d_x) − π/2, pitch 0,
    roll = atan2(d_z, ‖d_xy‖) − π/2, R = Rz(yaw)·Ry(0)·Rx(roll)."""
    d = (target - eye) / np.linalg.norm(target - eye)
    yaw = math.atan2(d[1], d[0]) - math.pi / 2
    roll = math.atan2(d[2], math.hypot(d[0], d[1])) - math.pi / 2
    cy, sy, cr, sr = math.cos(yaw), math.sin(yaw), math.cos(roll), math.sin(roll)
    T = np.eye(4)
    T[:3, :3] = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    T[:3, 3] = eye
    return T


def _hemisphere_poses(rng, n, max_polar_deg=70.0):
    phi = np.radians(rng.uniform(0.0, max_polar_deg, n))
    theta = rng.uniform(0.0, 2 * math.pi, n)
    eyes = CENTRE + 0.4 * np.stack([np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)], 1)
    targets = CENTRE + rng.uniform(-0.05, 0.05, (n, 3)) * [1, 1, 0] + rng.uniform(0.0, 0.1, (n, 1)) * [0, 0, 1]
    T = look_at_batch(eyes, targets)
    return np.array([_roll(Ti, a) for Ti, a in zip(T, rng.uniform(-math.pi, math.pi, n), strict=True)])


def test_mount_is_flipped_base_above_plant(arm, urdf_fk):
    np.testing.assert_allclose(arm.T_world_base[:3, 3], CENTRE + [0, 0, 0.9])
    # 180° about y: base +z points down, +y unchanged
    np.testing.assert_allclose(arm.T_world_base[:3, :3], np.diag([-1.0, 1.0, -1.0]))
    q = np.random.default_rng(0).uniform(Q_LOWER_RAD, Q_UPPER_RAD, 6)
    np.testing.assert_allclose(arm.fk_world(q), arm.T_world_base @ urdf_fk(q), atol=1e-12)
    # zero pose: flange at base (0.207, 0, 0.112) → world (−0.207, 0, 0.9 − 0.112) from the centre, looking up
    T0 = arm.fk_world(np.zeros(6))
    np.testing.assert_allclose(T0[:3, 3], CENTRE + [-0.207, 0.0, 0.788], atol=1e-9)
    np.testing.assert_allclose(T0[:3, 2], [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("branch", ["nearest", "random"])
def test_ik_round_trip_on_hemisphere(branch):
    arm = ArmModel(ArmConfig(ik_branch=branch), CENTRE)
    rng = np.random.default_rng(1)
    for T in _hemisphere_poses(rng, 25):
        assert arm.is_reachable(T)
        sol = arm.ik(T, q_start=rng.uniform(-1, 1, 6) * 0.5, rng=rng)
        assert sol.ok and sol.q_rad.shape == (6,) and sol.q_rad.dtype == np.float64
        assert within_limits(sol.q_rad)
        pos, rot = _errors(arm.fk_world(sol.q_rad), T)
        assert pos < 1e-4 and rot < 1e-3
        assert abs(pos - sol.pos_err_m) < 1e-9 and sol.rot_err_rad < 1e-3


@pytest.mark.parametrize("case", ["below_plant", "two_metres", "row_81deg"])
def test_unreachable_poses(arm, case):
    if case == "below_plant":
        poses = [look_at(CENTRE - [0.0, 0.0, 0.4], CENTRE)]
    elif case == "two_metres":
        poses = [look_at(CENTRE + [2.0, 0.0, 0.3], CENTRE)]
    else:  # the bottom row of the paper's grid, φ = 9π/20 (0/16 reachable, docs/planners.md, even-space)
        poses = hemisphere_grid_poses(CENTRE, n_rows=1, phi_min_rad=9 * math.pi / 20)
        assert len(poses) == 16
    for T in poses:
        assert not arm.is_reachable(T)
        sol = arm.ik(T)
        assert not sol.ok and (sol.pos_err_m > 1e-4 or sol.rot_err_rad > 1e-3)
        assert within_limits(sol.q_rad)


def test_paper_grid_reachability_count(arm):
    """docs/robot.md, reachability: 64 of the 80 poses of the paper's 5 × 16 grid; rows 9°…63° all, the 81° row none."""
    _, phi, _ = hemisphere_grid(CENTRE)
    ok = arm.reachable_mask(hemisphere_grid_poses(CENTRE))
    assert ok.sum() == 64
    rows = np.round(np.degrees(phi)).astype(int)
    assert {r: int(ok[rows == r].sum()) for r in np.unique(rows)} == {9: 16, 27: 16, 45: 16, 63: 16, 81: 0}


def test_reachability_limit_between_75_and_81_degrees(arm):
    """docs/robot.md, reachability: every azimuth is reachable up to 75° polar angle and none at ≥ 81°."""
    for phi_deg, expected in ((75.0, True), (81.0, False), (85.0, False)):
        T = hemisphere_grid_poses(CENTRE, n_rows=1, phi_min_rad=math.radians(phi_deg))
        assert arm.reachable_mask(T).tolist() == [expected] * 16


def test_top_down_view_is_marginal_on_j5(arm):
    """docs/robot.md, reachability: the top view needs J5 ≈ −1.68 rad against the −1.693 limit."""
    q = arm.q_top_down()
    np.testing.assert_allclose(q[4], -1.68, atol=0.01)
    pos, rot = _errors(arm.fk_world(q), top_down_pose(CENTRE))
    assert pos < 1e-4 and rot < 1e-3
    with pytest.raises(ConfigError, match="top-down"):    # camera 1.1 m below the base: out of reach
        ArmModel(ArmConfig(mount_height_m=1.5), CENTRE).q_top_down()


def test_look_at_matches_authors_rpy_up_to_roll(arm):
    """Our look_at equals the authors' RPY goal away from vertical; at the top view it differs by a 90° roll
    about the optical axis, which J6 absorbs: reachability is the same, only q6 changes."""
    eyes, _, _ = hemisphere_grid(CENTRE)
    for eye in eyes:
        np.testing.assert_allclose(look_at(eye, CENTRE), _authors_rpy_pose(eye, CENTRE), atol=1e-12)
    ours, theirs = top_down_pose(CENTRE), _authors_rpy_pose(CENTRE + [0, 0, 0.4], CENTRE)
    np.testing.assert_allclose(ours[:3, 2], theirs[:3, 2], atol=1e-12)
    assert abs(abs(ours[:3, 0] @ theirs[:3, 0])) < 1e-12          # x axes 90° apart
    assert arm.is_reachable(ours) and arm.is_reachable(theirs)


def test_roll_about_optical_axis_is_j6_only(arm):
    rng = np.random.default_rng(2)
    grid = hemisphere_grid_poses(CENTRE)
    reach = arm.reachable_mask(grid)
    for i in rng.choice(80, 12, replace=False):
        angle = rng.uniform(-math.pi, math.pi)
        rolled = _roll(grid[i], angle)
        assert arm.is_reachable(rolled) == reach[i]
        if reach[i]:
            q = arm.ik(grid[i]).q_rad.copy()
            q[5] += angle
            q[5] -= 2 * math.pi * np.sign(q[5]) * (abs(q[5]) > 2 * math.pi)
            pos, rot = _errors(arm.fk_world(q), rolled)
            assert pos < 1e-4 and rot < 1e-3


def test_nearest_branch_stays_near_start(arm):
    rng = np.random.default_rng(3)
    for T in _hemisphere_poses(rng, 8):
        q0 = arm.ik(T, q_start=np.zeros(6)).q_rad
        q_start = np.clip(q0 + rng.uniform(-0.05, 0.05, 6), Q_LOWER_RAD, Q_UPPER_RAD)
        q = arm.ik(T, q_start=q_start).q_rad
        assert np.abs(q - q_start).max() <= 0.05 + 1e-6


def test_random_branch_deterministic_by_rng_and_varies():
    arm = ArmModel(ArmConfig(ik_branch="random"), CENTRE)
    poses = _hemisphere_poses(np.random.default_rng(4), 10)
    a = [arm.ik(T, rng=np.random.default_rng(9)).q_rad for T in poses]
    b = [arm.ik(T, rng=np.random.default_rng(9)).q_rad for T in poses]
    np.testing.assert_array_equal(a, b)
    c = [arm.ik(T, rng=np.random.default_rng(10)).q_rad for T in poses]
    assert max(np.abs(x - y).max() for x, y in zip(a, c, strict=True)) > 0.5      # other branches / wraps


def test_reachability_cached_and_deterministic():
    arm = ArmModel(ArmConfig(), CENTRE)
    grid = hemisphere_grid_poses(CENTRE)
    first = arm.reachable_mask(grid)
    again = ArmModel(ArmConfig(), CENTRE).reachable_mask(grid[::-1])[::-1]
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(arm.reachable_mask(grid), first)


def test_move_time_uses_slowest_joint(arm):
    q0 = np.zeros(6)
    q1 = np.array([0.2, -1.0, 0.1, 0.0, 0.3, 0.5])
    assert arm.move_time_s(q0, q1) == pytest.approx(1.0 / 2.14 + 2.14 / 10.0)
    assert arm.move_time_s(q1, q1) == 0.0


def test_lift_on_meridian_moves_81_degree_pose_minimally(arm):
    theta = math.pi
    T, moved = lift_on_meridian(arm.is_reachable, CENTRE, 0.4, 9 * math.pi / 20, theta)
    assert T is not None and arm.is_reachable(T)
    moved_deg = round(math.degrees(moved))
    assert 1 <= moved_deg <= 6                     # reachable at ≤ 75°, not at 81°
    eye = T[:3, 3] - CENTRE
    assert math.degrees(math.acos(eye[2] / 0.4)) == pytest.approx(81 - moved_deg)
    one_lower, _ = lift_on_meridian(lambda _: True, CENTRE, 0.4, math.radians(81 - moved_deg + 1), theta)
    assert not arm.is_reachable(one_lower)
    # a reachable pose is not moved
    _, moved0 = lift_on_meridian(arm.is_reachable, CENTRE, 0.4, math.radians(45), theta)
    assert moved0 == 0.0

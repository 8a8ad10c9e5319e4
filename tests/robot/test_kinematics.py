import math

import numpy as np

from sempnbv_cli.robot import kinematics as K
from sempnbv_cli.robot.kinematics import (
    DH_A_M,
    DH_THETA_OFFSET_RAD,
    Q_LOWER_RAD,
    Q_UPPER_RAD,
    SeedLibrary,
    beyond_reach,
    fk_base,
    fk_frames,
    nearest_wrap,
    solve_ik_batch,
    within_limits,
)


def test_dh_constants_match_vendor_table():
    assert abs(DH_THETA_OFFSET_RAD[1] - (-1.3849179)) < 1e-7
    assert abs(DH_THETA_OFFSET_RAD[2] - 1.3849179) < 1e-7
    # √(0.2845² + 0.0535²) = 0.2894866 m; the vendor prints 0.28948866 (2 µm apart).
    assert abs(DH_A_M[1] - 0.28948866) < 5e-6


def test_fk_matches_independent_urdf_chain(urdf_fk):
    rng = np.random.default_rng(0)
    q = rng.uniform(Q_LOWER_RAD, Q_UPPER_RAD, (200, 6))
    T = fk_base(q)
    for qi, Ti in zip(q, T, strict=True):
        np.testing.assert_allclose(Ti, urdf_fk(qi), atol=1e-12)


def test_zero_pose_flange_from_vendor_table():
    T = fk_base(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [0.207, 0.0, 0.112], atol=1e-9)
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)   # tool z along −z_base
    np.testing.assert_allclose(np.linalg.det(T[:3, :3]), 1.0, atol=1e-12)


def test_fk_frames_shapes_and_link_lengths():
    q = np.random.default_rng(1).uniform(Q_LOWER_RAD, Q_UPPER_RAD, (5, 6))
    F = fk_frames(q)
    assert F.shape == (5, 7, 4, 4)
    np.testing.assert_allclose(F[:, 0], np.broadcast_to(np.eye(4), (5, 4, 4)))
    # upper arm 289.5 mm (shoulder → elbow), forearm 351.2 mm (elbow → wrist centre), whatever the pose
    np.testing.assert_allclose(np.linalg.norm(F[:, 2, :3, 3] - F[:, 1, :3, 3], axis=1), 0.2894866, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(F[:, 4, :3, 3] - F[:, 2, :3, 3], axis=1),
                               math.hypot(0.0775, 0.3425), atol=1e-9)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    q = rng.uniform(Q_LOWER_RAD, Q_UPPER_RAD, (4, 6))
    goal = fk_base(rng.uniform(-1.0, 1.0, 6))
    e, J, _, _ = K._residual_and_jacobian(q, goal[:3, :3], goal[:3, 3])
    h = 1e-7
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        e2 = K._residual_and_jacobian(q + dq, goal[:3, :3], goal[:3, 3])[0]
        np.testing.assert_allclose(J[:, :, i], -(e2 - e) / h, atol=1e-6)


def test_batch_ik_recovers_configurations_from_library_seeds():
    rng = np.random.default_rng(4)
    lib = SeedLibrary()
    q_true = rng.uniform(Q_LOWER_RAD, Q_UPPER_RAD, (20, 6))
    for q in q_true:
        T = fk_base(q)
        res = solve_ik_batch(T, lib.seeds(T, 8))
        assert res.ok.any()
        assert np.all(within_limits(res.q_rad))
        for qs in res.q_rad[res.ok]:
            Ts = fk_base(qs)
            assert np.linalg.norm(Ts[:3, 3] - T[:3, 3]) < 1e-4
            assert np.arccos(np.clip((np.trace(Ts[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1)) < 1e-3


def test_batch_ik_rejects_pose_out_of_reach():
    T = np.eye(4)
    T[:3, 3] = (1.5, 0.0, 0.3)        # beyond the 0.7 m reach
    res = solve_ik_batch(T, SeedLibrary().seeds(T, 8))
    assert not res.ok.any() and np.all(res.pos_err_m > 0.5)


def test_nearest_wrap_same_pose_closer():
    q = np.array([5.5, 0.1, -1.0, -5.9, 0.5, 6.0])
    ref = np.array([-0.5, 0.0, -1.0, 0.2, 0.5, -0.1])
    w = nearest_wrap(q, ref)
    np.testing.assert_allclose(fk_base(w), fk_base(q), atol=1e-12)
    np.testing.assert_allclose(w[[0, 3, 5]], q[[0, 3, 5]] + 2 * math.pi * np.array([-1, 1, -1]))
    np.testing.assert_allclose(w[[1, 2, 4]], q[[1, 2, 4]])
    assert within_limits(w)


def test_beyond_reach_never_rejects_a_reachable_pose():
    rng = np.random.default_rng(5)
    T = fk_base(rng.uniform(Q_LOWER_RAD, Q_UPPER_RAD, (2000, 6)))
    assert not any(beyond_reach(Ti) for Ti in T)
    # a flange whose o5 point is 0.75 m from the shoulder (> 0.2895 + 0.3512 + 0.076 m) is rejected
    far = np.eye(4)
    far[:3, 3] = (0.75, 0.0, 0.267)
    assert beyond_reach(far)

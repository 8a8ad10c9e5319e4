import numpy as np
import pytest

from sempnbv_cli.geometry import project_points
from sempnbv_cli.sensors import (
    StereoRig,
    disparity_from_depth,
    extrinsic_from_pose,
    invert_rigid,
    look_at,
    look_at_batch,
    right_camera_pose,
    rpi_cam3_wide,
)


def _check_pose(T, eye, target):
    R = T[:3, :3]
    assert T.shape == (4, 4) and T.dtype == np.float64
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(T[:3, 3], eye)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])
    z = (np.asarray(target) - eye) / np.linalg.norm(np.asarray(target) - eye)
    np.testing.assert_allclose(R[:, 2], z, atol=1e-12)      # optical axis points at the target


def test_look_at_random_views():
    rng = np.random.default_rng(0)
    for _ in range(50):
        eye, target = rng.normal(size=3), rng.normal(size=3)
        _check_pose(look_at(eye, target), eye, target)


@pytest.mark.parametrize("direction", [-1.0, 1.0])
def test_look_at_straight_down_and_up(direction):
    eye = np.array([0.1, 0.2, 0.5])
    target = eye + [0.0, 0.0, direction * 0.4]
    T = look_at(eye, target)
    assert np.all(np.isfinite(T))
    _check_pose(T, eye, target)
    # within the switching band, and just outside it, poses stay orthonormal
    for tilt in (1e-6, 0.01, 0.05, 0.2):
        t2 = target + [tilt, 0.0, 0.0]
        _check_pose(look_at(eye, t2), eye, t2)


def test_target_projects_to_principal_point_and_up_is_up():
    intr = rpi_cam3_wide()
    eye, target = np.array([0.4, -0.1, 0.3]), np.array([0.0, 0.05, 0.2])
    T = look_at(eye, target)
    uv, z = project_points(np.array([target, target + [0, 0, 0.05]]), intr.K, T)
    np.testing.assert_allclose(uv[0], [intr.cx, intr.cy], atol=1e-9)
    assert z[0] == pytest.approx(np.linalg.norm(target - eye))
    assert uv[1, 1] < intr.cy          # world up appears towards the top of the image (v decreases)


def test_batch_matches_single_and_inverse():
    rng = np.random.default_rng(1)
    eyes = rng.normal(size=(10, 3))
    Ts = look_at_batch(eyes, np.zeros(3))
    for e, T in zip(eyes, Ts, strict=True):
        np.testing.assert_allclose(T, look_at(e, np.zeros(3)))
        np.testing.assert_allclose(extrinsic_from_pose(T) @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(invert_rigid(Ts) @ Ts, np.broadcast_to(np.eye(4), Ts.shape), atol=1e-12)
    with pytest.raises(ValueError):
        look_at(np.ones(3), np.ones(3))


def test_stereo_right_camera_and_disparity():
    T = look_at([0.3, 0.2, 0.4], [0, 0, 0.1])
    Tr = right_camera_pose(T)
    np.testing.assert_allclose(Tr[:3, :3], T[:3, :3])
    np.testing.assert_allclose(Tr[:3, 3] - T[:3, 3], 0.0381 * T[:3, 0])
    rig = StereoRig()
    np.testing.assert_allclose(rig.right_pose(T), Tr)
    depth = np.array([[0.4, 0.0], [0.2, 1.0]], dtype=np.float32)
    disp = disparity_from_depth(depth, 272.87)
    np.testing.assert_allclose(disp, [[272.87 * 0.0381 / 0.4, 0], [272.87 * 0.0381 / 0.2, 272.87 * 0.0381]],
                               rtol=1e-6)
    assert rig.T_left_right[0, 3] == 0.0381

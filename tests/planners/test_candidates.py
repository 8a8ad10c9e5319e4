import numpy as np

from sempnbv_cli.planners.candidates import N_CANDIDATES, candidate_set, pca_axes
from sempnbv_cli.sensors.poses import camera_centre, optical_axis


def _box_cloud(rng, n=4000):
    """Points in an axis-aligned box 30 × 10 × 4 cm, rotated, around (0.1, −0.2, 0.4)."""
    pts = rng.uniform(-0.5, 0.5, (n, 3)) * [0.30, 0.10, 0.04]
    a = 0.7
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    return pts @ R.T + [0.1, -0.2, 0.4], R


def test_fourteen_candidates_on_the_sphere_looking_at_the_mean():
    rng = np.random.default_rng(0)
    pts, R = _box_cloud(rng)
    c = candidate_set(pts, 0.4)
    centre = pts.mean(axis=0)
    assert len(c) == N_CANDIDATES == 14 and c.T_world_cam.shape == (14, 4, 4)
    np.testing.assert_allclose(c.centre_xyz, centre, atol=1e-12)
    eyes = camera_centre(c.T_world_cam)
    np.testing.assert_allclose(np.linalg.norm(eyes - centre, axis=1), 0.4, atol=1e-12)
    np.testing.assert_allclose(eyes, c.eyes_xyz, atol=1e-12)
    # each camera's optical axis points at the centre; rotations are proper
    look = (centre - eyes) / 0.4
    np.testing.assert_allclose(optical_axis(c.T_world_cam), look, atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(c.T_world_cam[:, :3, :3]), 1.0, atol=1e-9)
    # views come in opposite pairs along each axis
    np.testing.assert_allclose(eyes[0::2] - centre, -(eyes[1::2] - centre), atol=1e-12)


def test_axes_are_the_principal_axes_plus_the_diagonals():
    rng = np.random.default_rng(1)
    pts, R = _box_cloud(rng)
    c = candidate_set(pts, 0.4)
    E = c.principal_axes
    np.testing.assert_allclose(E @ E.T, np.eye(3), atol=1e-10)                      # orthonormal
    assert np.all(np.diff(c.principal_values) <= 0)
    # the principal axes recover the box's axes (up to sign), largest extent first
    np.testing.assert_allclose(np.abs(E @ R), np.eye(3), atol=0.05)
    # the diagonals are the normalised e0 ± e1 ± e2 with the mean eigenvalue; axes sorted by value
    diag = c.axes[~c.is_principal]
    assert c.is_principal.sum() == 3
    coeffs = diag @ E.T * np.sqrt(3)
    np.testing.assert_allclose(np.abs(coeffs), 1.0, atol=1e-10)
    np.testing.assert_allclose(c.axis_values[~c.is_principal], c.principal_values.mean())
    assert np.all(np.diff(c.axis_values) <= 1e-15)
    # all 8 box corners are among the diagonal candidates
    corner_dirs = (c.eyes_xyz - c.centre_xyz)[np.isin(c.axis_of, np.flatnonzero(~c.is_principal))] / 0.4
    signs = {tuple(np.sign(d @ E.T).astype(int)) for d in corner_dirs}
    assert len(signs) == 8


def test_pca_matches_numpy_cov():
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(500, 3)) * [3.0, 2.0, 1.0]
    mean, vals, vecs = pca_axes(pts)
    cov = np.cov(pts.T)
    for v, e in zip(vals, vecs):
        np.testing.assert_allclose(cov @ e, v * e, atol=1e-9)
    np.testing.assert_allclose(mean, pts.mean(axis=0))

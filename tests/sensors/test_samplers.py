import math

import numpy as np

from sempnbv_cli.sensors import (
    hemisphere_grid,
    hemisphere_grid_poses,
    sample_dataset_views,
    top_down_pose,
)


def _ray_hits_box(origin, direction, lo, hi):
    with np.errstate(divide="ignore"):
        t1, t2 = (lo - origin) / direction, (hi - origin) / direction
    tmin = np.max(np.minimum(t1, t2))
    tmax = np.min(np.maximum(t1, t2))
    return tmax >= max(tmin, 0.0)


def test_dataset_views_on_upper_hemisphere_aimed_into_cube():
    centre = np.array([0.6, -0.6, 0.25])
    T = sample_dataset_views(np.random.default_rng(0), 2000, centre)
    assert T.shape == (2000, 4, 4) and T.dtype == np.float64
    eyes = T[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(eyes - centre, axis=1), 0.40, atol=1e-12)
    assert np.all(eyes[:, 2] >= centre[2])
    R = T[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    lo, hi = centre - 0.05, centre + 0.05
    assert all(_ray_hits_box(e, R_[:, 2], lo, hi) for e, R_ in zip(eyes, R, strict=True))
    # uniform by area on the hemisphere: cos(polar) is uniform on [0, 1]
    cos_phi = (eyes[:, 2] - centre[2]) / 0.40
    assert abs(cos_phi.mean() - 0.5) < 0.02
    assert abs(np.mean(cos_phi < 0.25) - 0.25) < 0.03


def test_dataset_views_deterministic_by_rng():
    c = np.zeros(3)
    a = sample_dataset_views(np.random.default_rng(5), 10, c)
    b = sample_dataset_views(np.random.default_rng(5), 10, c)
    np.testing.assert_array_equal(a, b)


def test_paper_grid_5x16():
    centre = np.array([0.0, 0.0, 0.2])
    eyes, phi, theta = hemisphere_grid(centre)
    assert eyes.shape == (80, 3)
    np.testing.assert_allclose(np.linalg.norm(eyes - centre, axis=1), 0.40)
    np.testing.assert_allclose(np.unique(phi), np.linspace(math.pi / 20, 9 * math.pi / 20, 5))
    np.testing.assert_allclose(np.unique(theta), np.arange(16) * 2 * math.pi / 16)
    k = np.arange(80)                     # φ iterates first: row k mod 5, column k div 5
    np.testing.assert_allclose(phi, np.linspace(math.pi / 20, 9 * math.pi / 20, 5)[k % 5])
    np.testing.assert_allclose(theta, (k // 5) * 2 * math.pi / 16)
    np.testing.assert_allclose(np.arccos((eyes[:, 2] - centre[2]) / 0.4), phi)
    poses = hemisphere_grid_poses(centre)
    np.testing.assert_allclose(poses[:, :3, 2], (centre - eyes) / 0.4, atol=1e-12)


def test_top_down_pose():
    T = top_down_pose(np.array([0.1, 0.0, 0.2]))
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.0, 0.6])
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)

import numpy as np
from scipy.spatial import cKDTree

from sempnbv_cli.geometry import LabeledPoints, interpolate_upsample_xyz, resample_to_n, upsample_points


def _cloud(n, seed=0):
    rng = np.random.default_rng(seed)
    return LabeledPoints(rng.random((n, 3)) * 0.1, rng.integers(0, 4, n), rng.integers(0, 3, n))


def test_upsample_exact_count_keeps_originals_and_interpolates_neighbours():
    pts = _cloud(300)
    out, src = interpolate_upsample_xyz(pts.xyz, 2048, np.random.default_rng(1), k_neighbours=4)
    assert out.shape == (2048, 3) and out.dtype == np.float32
    np.testing.assert_array_equal(out[:300], pts.xyz)
    np.testing.assert_array_equal(src[:300], np.arange(300))
    assert len(np.unique(out, axis=0)) > 2000                       # new points, not duplicates


def test_new_points_lie_between_nearest_neighbours():
    x = np.zeros((50, 3), np.float32)
    x[:, 0] = np.arange(50) * 0.01                                    # a line of points 1 cm apart
    out, src = interpolate_upsample_xyz(x, 500, np.random.default_rng(3), k_neighbours=1)
    new = out[50:]
    np.testing.assert_array_equal(new[:, 1:], 0.0)                    # on the segments of the line
    assert np.all(np.abs(new[:, 0] - x[src[50:], 0]) <= 0.005 + 1e-7)  # labels from the nearer end
    assert new[:, 0].min() >= 0.0 and new[:, 0].max() <= 0.49 + 1e-6


def test_upsample_points_labels_and_resample_to_n():
    pts = _cloud(100)
    up = upsample_points(pts, 1000, np.random.default_rng(2))
    assert len(up) == 1000
    nearest = cKDTree(pts.xyz).query(up.xyz)[1]
    assert np.mean(up.semantic == pts.semantic[nearest]) > 0.8      # labels follow the nearer end
    big = _cloud(5000, seed=3)
    assert len(resample_to_n(big, 2048, np.random.default_rng(0))) == 2048
    assert len(resample_to_n(pts, 2048, np.random.default_rng(0))) == 2048
    assert resample_to_n(pts, 100, np.random.default_rng(0)) is pts
    single = LabeledPoints(np.ones((1, 3)), [2], [1])
    assert len(upsample_points(single, 10, np.random.default_rng(0))) == 10

import numpy as np
import open3d as o3d
import pytest

from sempnbv_cli.geometry import hidden_point_removal
from sempnbv_cli.geometry.hpr import HPRCache, hidden_point_removal_many


def _leaves(n_leaves: int, n_per: int, rng: np.random.Generator) -> np.ndarray:
    """Plant-like cloud: flat elliptic-ish patches (leaves) scattered in a 30 cm canopy."""
    pts = []
    for _ in range(n_leaves):
        c = rng.uniform(-0.15, 0.15, 3)
        c[2] = abs(c[2])
        u, v = np.linalg.qr(rng.normal(size=(3, 3)))[0][:, :2].T
        s = rng.uniform(-1, 1, (n_per, 2)) * [0.05, 0.02]
        pts.append(c + s[:, :1] * u + s[:, 1:] * v)
    return np.concatenate(pts)


def _open3d_hpr(points: np.ndarray, camera: np.ndarray, radius: float) -> np.ndarray:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.sort(np.asarray(pcd.hidden_point_removal(camera, radius)[1], dtype=np.int64))


@pytest.mark.parametrize("kind", ["random", "leaves", "sphere"])
def test_equals_open3d(kind):
    rng = np.random.default_rng({"random": 0, "leaves": 1, "sphere": 2}[kind])
    if kind == "random":
        pts = rng.uniform(-0.2, 0.2, (2500, 3))
    elif kind == "leaves":
        pts = _leaves(30, 80, rng)
    else:
        u = rng.normal(size=(2000, 3))
        pts = u / np.linalg.norm(u, axis=1, keepdims=True) * 0.15
    for _ in range(3):
        cam = rng.normal(size=3)
        cam *= 0.45 / np.linalg.norm(cam)
        for radius in (0.5, 10.0, 100.0, 1e3, 1e5):
            got = hidden_point_removal(pts, cam, radius)
            assert got.dtype == np.int64 and np.all(np.diff(got) > 0)
            np.testing.assert_array_equal(got, _open3d_hpr(pts, cam, radius))


def test_equals_open3d_on_16k_plant_cloud():
    rng = np.random.default_rng(3)
    pts = _leaves(60, 274, rng)[:16384]
    cam = np.array([0.05, -0.1, 0.55])
    for radius in (30.0, 3000.0):
        np.testing.assert_array_equal(hidden_point_removal(pts, cam, radius), _open3d_hpr(pts, cam, radius))


def test_visibility_grows_with_radius_and_is_scale_invariant():
    rng = np.random.default_rng(4)
    pts = _leaves(30, 100, rng)
    cam = np.array([0.0, 0.0, 0.6])
    counts = [len(hidden_point_removal(pts, cam, r)) for r in (1.0, 10.0, 100.0, 1e4)]
    assert counts == sorted(counts) and counts[-1] > 2 * counts[0]       # larger R, more visible
    np.testing.assert_array_equal(hidden_point_removal(pts, cam, 50.0),
                                  hidden_point_removal(3.0 * pts, 3.0 * cam, 150.0))


def test_occluded_point_hidden_and_front_point_visible():
    # a dense wall at x = 0.2 between the camera (origin) and a point behind it at x = 0.4
    g = np.linspace(-0.1, 0.1, 21)
    wall = np.array([[0.2, y, z] for y in g for z in g])
    pts = np.vstack([wall, [[0.4, 0.0, 0.0]], [[0.1, 0.3, 0.0]]])
    vis = hidden_point_removal(pts, np.zeros(3), 100.0)
    assert len(pts) - 2 not in vis            # behind the wall
    assert len(pts) - 1 in vis                # off to the side, unobstructed


def test_many_equals_single_and_cache_counts_hulls():
    rng = np.random.default_rng(5)
    pts = _leaves(20, 60, rng)
    cams = np.array([[0.5, 0.0, 0.1], [-0.5, 0.0, 0.1], [0.5, 0.0, 0.1]])
    radii = [20.0, 200.0, 2000.0]
    many = hidden_point_removal_many(pts, cams, radii)
    for c, r, v in zip(cams, radii, many):
        np.testing.assert_array_equal(v, hidden_point_removal(pts, c, r))
    cache = HPRCache(pts, cams)
    a = cache.visible(0, 20.0)
    np.testing.assert_array_equal(cache.visible(0, 20.0), a)
    cache.visible(1, 20.0)
    assert cache.n_hulls == 2


def test_degenerate_inputs():
    cam = np.zeros(3)
    with pytest.raises(ValueError):
        hidden_point_removal(np.ones((5, 3)), cam, 0.0)
    # too few points for a 3-D hull: every point is reported visible
    np.testing.assert_array_equal(hidden_point_removal(np.array([[1.0, 0, 0], [0, 1.0, 0]]), cam, 10.0), [0, 1])
    # coplanar points with the camera in their plane: the joggled retry still answers
    flat = np.column_stack([np.linspace(0.1, 0.3, 10), np.linspace(-0.1, 0.1, 10), np.zeros(10)])
    vis = hidden_point_removal(flat, cam, 10.0)
    assert len(vis) >= 2 and set(vis) <= set(range(10))
    # a point at the camera is reported visible and does not poison the others
    pts = np.vstack([cam, _leaves(5, 40, np.random.default_rng(6)) + [0, 0, 0.5]])
    vis = hidden_point_removal(pts, cam, 100.0)
    assert 0 in vis
    np.testing.assert_array_equal(vis[1:] - 1, hidden_point_removal(pts[1:], cam, 100.0))
    assert len(hidden_point_removal(np.zeros((0, 3)), cam, 10.0)) == 0


def test_regular_grid_falls_back_to_the_merged_hull():
    # a planar 5 mm grid is degenerate for the unmerged "Q0" hull; the merged hull must still equal Open3D's
    g = np.arange(0.0, 0.1, 0.005)
    grid = np.array(np.meshgrid(g, g, [0.3])).reshape(3, -1).T
    cams = np.array([[0.05, 0.05, 0.7], [0.3, 0.05, 0.5]])
    cache = HPRCache(grid, cams)
    for k, cam in enumerate(cams):
        for radius in (10.0, 1e3):
            np.testing.assert_array_equal(cache.visible(k, radius), _open3d_hpr(grid, cam, radius))
    assert not cache.try_fast

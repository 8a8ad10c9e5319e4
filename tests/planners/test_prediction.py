import numpy as np
import open3d as o3d
import pytest

from sempnbv_cli.planners.prediction import (
    INPUT_VOXEL_M,
    MAX_INPUT_POINTS,
    completion_input,
    new_point_mask,
    predicted_new_points,
    radius_outlier_mask,
)


@pytest.mark.parametrize("nb", [1, 2, 4])
def test_radius_outlier_matches_open3d(nb):
    pts = np.random.default_rng(nb).uniform(0, 0.1, (3000, 3))
    legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).remove_radius_outlier(nb, 0.006)[1]
    np.testing.assert_array_equal(np.flatnonzero(radius_outlier_mask(pts, nb, 0.006)), np.sort(legacy))
    # the tensor API counts the point itself: nb_points = nb + 1 keeps the same points
    _, mask = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts)).remove_radius_outliers(nb + 1, 0.006)
    np.testing.assert_array_equal(radius_outlier_mask(pts, nb, 0.006), mask.numpy())


@pytest.mark.parametrize("nb", [1, 4])
def test_radius_outlier_on_dense_clusters_matches_a_neighbour_count(nb):
    # dense clusters (their cells settle most points without a query), sparse strays and pairs in between
    rng = np.random.default_rng(nb)
    pts = np.vstack([rng.normal(c, 0.004, (400, 3)) for c in rng.uniform(0, 0.3, (5, 3))]
                    + [rng.uniform(0, 0.3, (300, 3))])
    counts = (np.linalg.norm(pts[:, None] - pts[None], axis=2) <= 0.025).sum(axis=1) - 1
    np.testing.assert_array_equal(radius_outlier_mask(pts, nb, 0.025), counts >= nb)


def test_completion_input_pipeline():
    rng = np.random.default_rng(0)
    # a dense 20 × 20 cm sheet at 1 mm (40k points) plus 5 isolated far points
    g = np.arange(0, 0.2, 0.001)
    sheet = np.array(np.meshgrid(g, g, [0.3])).reshape(3, -1).T
    strays = rng.uniform(1.0, 2.0, (5, 3))
    out = completion_input(np.vstack([sheet, strays]))
    assert out.shape == (MAX_INPUT_POINTS, 3)
    assert out[:, 0].max() < 0.21                                  # the strays are gone
    # after FPS the points are distinct 2.5 mm voxel centroids of the sheet
    keys = np.floor(out / INPUT_VOXEL_M).astype(np.int64)
    assert len(np.unique(keys, axis=0)) == len(out)
    # a small cloud keeps every voxel (no FPS)
    small = completion_input(sheet[:: 50])
    assert 50 < len(small) < MAX_INPUT_POINTS
    assert len(completion_input(np.zeros((0, 3)))) == 0


def test_new_points_rule_and_margin():
    # P_i: a 5 mm grid on the plane z = 0; P_p: the same grid + one row at height h above it
    g = np.arange(0, 0.1, 0.005)
    inp = np.array(np.meshgrid(g, g, [0.0])).reshape(3, -1).T
    row = np.column_stack([g, np.full_like(g, 0.05), np.zeros_like(g)])
    for h, expect_new in ((0.002, False), (0.006, False), (0.0075, True), (0.03, True)):
        # nearest other predicted point: the row neighbour at 5 mm; nearest input: h below.
        # new iff h > 5 mm + 2 mm margin
        pred = np.vstack([inp, row + [0, 0, h]])
        mask = new_point_mask(pred, inp, 0.002)
        assert not mask[: len(inp)].any()                          # predicted copies of P_i are never new
        assert mask[len(inp):].all() == expect_new and mask[len(inp):].any() == expect_new
    # the margin is respected: h = 6 mm is new with no margin
    pred = np.vstack([inp, row + [0, 0, 0.006]])
    assert new_point_mask(pred, inp, 0.0)[len(inp):].all()


def test_predicted_new_points_filters_and_voxelises():
    g = np.arange(0, 0.1, 0.005)
    inp = np.array(np.meshgrid(g, g, [0.0])).reshape(3, -1).T
    far_cluster = np.array(np.meshgrid(g[:6], g[:6], [0.2])).reshape(3, -1).T       # 36 new points
    lone = np.array([[0.5, 0.5, 0.5]])                                             # new but isolated
    near_dup = far_cluster[:1] + 1e-5                                              # same 1 mm voxel
    pred = np.vstack([inp, far_cluster, lone, near_dup])
    pn = predicted_new_points(pred, inp, 0.002, 0.001)
    assert len(pn) == 36
    assert np.abs(pn[:, 2] - 0.2).max() < 1e-5                                   # centroids of the cluster
    assert len(predicted_new_points(pred, inp, 0.002, 0.02)) < 36                 # coarser voxels merge

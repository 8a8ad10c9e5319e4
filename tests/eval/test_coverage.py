import numpy as np
import pytest

from sempnbv_cli.eval.coverage import CoverageTracker, evaluate_views, voxel_suffix
from sempnbv_cli.geometry.voxels import unpack_voxel_keys


def _grid_points(n_i, n_j, v, offset=(0, 0, 0)):
    """Centres of an n_i × n_j × 1 block of voxels of size v, starting at voxel index `offset`."""
    i, j = np.meshgrid(np.arange(n_i), np.arange(n_j), indexing="ij")
    ijk = np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], 1) + np.array(offset)
    return (ijk + 0.5) * v


def test_exact_counts_on_a_constructed_slab():
    gt = _grid_points(10, 10, 0.002)                      # 100 GT voxels at 2 mm; 4 × 4 × 1 = 16 at 5 mm
    tracker = CoverageTracker(gt)
    assert tracker.gt_voxel_count(0.002) == 100 and tracker.gt_voxel_count(0.005) == 16
    first = tracker.add_view(gt[gt[:, 0] < 0.010])       # i = 0 … 4: 50 voxels
    assert first["observed_2mm"] == 50 and first["coverage_2mm"] == 0.5 and first["new_2mm"] == 50
    # 5 mm voxels of x ∈ [0, 10 mm): columns 0, 1 of the 5 mm grid, 4 rows in y → 8 of 16
    assert first["observed_5mm"] == 8 and first["coverage_5mm"] == 0.5
    assert first["new_points"] == 50 and first["n_pixels"] == 50 and first["view"] == 1
    assert first["efficiency_2mm"] == 1.0 and "coverage_visible_2mm" not in first
    # overlapping second view: i = 3 … 6, duplicated twice (two pixels per point) → 20 new 2 mm voxels
    view = np.repeat(gt[(gt[:, 0] > 0.006) & (gt[:, 0] < 0.014)], 2, axis=0)
    second = tracker.add_view(view)
    assert second["observed_2mm"] == 70 and second["new_2mm"] == 20 and second["coverage_2mm"] == 0.7
    assert second["efficiency_2mm"] == pytest.approx(20 / 80)
    assert second["observed_5mm"] == 12 and second["efficiency_5mm"] == pytest.approx(4 / 80)
    # points off the GT surface count as observed voxels but not as coverage
    third = tracker.add_view(gt[:10] + [0, 0, 0.004])
    assert third["observed_2mm"] == 80 and third["coverage_2mm"] == 0.7
    assert [r["view"] for r in tracker.history] == [1, 2, 3]


def test_negative_coordinates_use_floor():
    tracker = CoverageTracker(np.array([[-0.0005, 0.0, 0.0], [0.0005, 0.0, 0.0]]), voxels_m=(0.002,))
    assert tracker.gt_voxel_count(0.002) == 2             # floor(−0.25) = −1, floor(0.25) = 0: two voxels
    assert tracker.add_view(np.array([[-0.0019, 0.001, 0.001]]))["coverage_2mm"] == 0.5


def test_far_points_do_not_change_counts_in_the_region():
    rng = np.random.default_rng(0)
    gt = rng.uniform(0.0, 0.1, (5000, 3))
    view = gt[rng.random(len(gt)) < 0.6]
    far = rng.uniform(-50.0, 50.0, (300, 3)) + 100.0
    a, b = CoverageTracker(gt), CoverageTracker(gt)
    ra = a.add_view(view)
    rb = b.add_view(np.concatenate([view, far]))
    for v, s in ((0.002, "2mm"), (0.005, "5mm")):
        assert rb[f"coverage_{s}"] == ra[f"coverage_{s}"]
        n_far = len({tuple(x) for x in np.floor(far / v).astype(int).tolist()})
        assert rb[f"observed_{s}"] == ra[f"observed_{s}"] + n_far
        ka, kb = unpack_voxel_keys(a.observed_keys(v)), unpack_voxel_keys(b.observed_keys(v))
        in_region = np.all(kb * v < 1.0, axis=1)            # the far points lie beyond 50 m
        np.testing.assert_array_equal(kb[in_region], ka)


def test_full_coverage_when_observed_equals_gt_and_visible_coverage():
    rng = np.random.default_rng(1)
    gt = rng.normal(size=(8000, 3)) * 0.05
    visible = gt[gt[:, 2] > 0]
    records = evaluate_views(gt, [visible, gt[gt[:, 2] <= 0]], visible_gt_xyz=visible)
    assert records[0]["coverage_visible_2mm"] == 1.0 and records[0]["coverage_visible_5mm"] == 1.0
    assert 0.3 < records[0]["coverage_2mm"] < 0.7
    assert records[1]["coverage_2mm"] == 1.0 and records[1]["coverage_5mm"] == 1.0
    assert records[1]["observed_2mm"] == len({tuple(x) for x in np.floor(gt / 0.002).astype(int).tolist()})


def test_efficiency_zero_pixels_and_explicit_pixel_count():
    gt = _grid_points(4, 4, 0.002)
    tracker = CoverageTracker(gt)
    assert tracker.add_view(np.zeros((0, 3)))["efficiency_2mm"] == 0.0
    assert tracker.add_view(gt, n_pixels=64)["efficiency_2mm"] == pytest.approx(16 / 64)


def test_voxel_suffix_and_validation():
    assert voxel_suffix(0.002) == "2mm" and voxel_suffix(0.005) == "5mm" and voxel_suffix(0.0025) == "2.5mm"
    with pytest.raises(ValueError):
        CoverageTracker(np.zeros((0, 3)))
    with pytest.raises(ValueError):
        CoverageTracker(np.zeros((1, 3)), voxels_m=(0.002, 0.002))


def _brute_precision(gt, views, tau):
    """Independent precision: one point per 1 mm voxel (the first seen over the views), brute-force distance."""
    seen, near = set(), 0
    for view in views:
        for p in view:
            key = tuple(np.floor(p / 0.001).astype(int))
            if key not in seen:
                seen.add(key)
                near += np.min(np.linalg.norm(gt - p, axis=1)) <= tau
    return near / len(seen)


def test_precision_and_fscore_against_brute_force():
    rng = np.random.default_rng(3)
    gt = rng.uniform(0.0, 0.05, (1500, 3)) * [1, 1, 0]          # a 5 × 5 cm sheet at z = 0
    on = gt[:600] + rng.normal(0, 0.0003, (600, 3))
    off = gt[600:900] + [0, 0, 0.0035]                         # 3.5 mm above: off at 2 mm, on at 5 mm
    views = [on, np.concatenate([off, on[:100]])]
    records = evaluate_views(gt, views)
    for rec, k in zip(records, (1, 2)):
        for tau, s in ((0.002, "2mm"), (0.005, "5mm")):
            p = _brute_precision(gt, views[:k], tau)
            assert rec[f"precision_{s}"] == pytest.approx(p)
            r = rec[f"coverage_{s}"]
            assert rec[f"fscore_{s}"] == pytest.approx(2 * p * r / (p + r))
    assert records[0]["precision_2mm"] == pytest.approx(1.0)
    assert records[1]["precision_2mm"] < records[1]["precision_5mm"] == pytest.approx(1.0)


def test_coverage_per_organ_against_independent_voxel_sets():
    rng = np.random.default_rng(4)
    gt = rng.uniform(0.0, 0.04, (3000, 3))
    sem = np.where(gt[:, 0] < 0.01, 1, 2).astype(np.uint8)     # stem: x < 1 cm; leaf elsewhere; no flower
    view = gt[rng.random(len(gt)) < 0.5]
    rec = CoverageTracker(gt, gt_semantic=sem).add_view(view)
    assert "coverage_flower_2mm" not in rec
    for label, name in ((1, "stem"), (2, "leaf")):
        for v, s in ((0.002, "2mm"), (0.005, "5mm")):
            organ = {tuple(x) for x in np.floor(gt[sem == label] / v).astype(int).tolist()}
            seen = {tuple(x) for x in np.floor(view / v).astype(int).tolist()}
            assert rec[f"coverage_{name}_{s}"] == pytest.approx(len(organ & seen) / len(organ))
    with pytest.raises(ValueError, match="labels"):
        CoverageTracker(gt, gt_semantic=sem[:10])

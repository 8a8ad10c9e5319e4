"""FusedCloud: world-anchored 1 mm fusion with majority organ labels, independent of how frames are grouped."""

import numpy as np

from sempnbv_cli.fusion.cloud import FusedCloud
from sempnbv_cli.geometry.pointsets import concatenate_points
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.geometry.voxels import voxel_downsample


def _frame(rng, n, offset):
    xyz = offset + rng.uniform(0, 0.01, (n, 3))
    return LabeledPoints(xyz, rng.integers(1, 4, n), np.full(n, 5))


def test_fusion_equals_one_downsample_of_all_points_and_ignores_grouping():
    rng = np.random.default_rng(0)
    frames = [_frame(rng, 3000, np.array([1.0, -2.0, 0.3]) + 0.004 * i) for i in range(4)]
    every = concatenate_points(frames)
    a = FusedCloud(0.001, 5)
    new = [a.add(f) for f in frames]
    b = FusedCloud(0.001, 5)
    b.add(concatenate_points(frames[:2]))
    b.add(concatenate_points(frames[2:]))
    ref = voxel_downsample(every, 0.001, "majority", "centroid")
    pa, pb = a.points(), b.points()
    assert len(pa) == len(ref) == sum(new)
    # the same voxels in the same (ascending key) order, centroids to float32 precision, majority labels
    np.testing.assert_allclose(pa.xyz, ref.xyz, atol=1e-6)
    np.testing.assert_array_equal(pa.semantic, ref.semantic)
    np.testing.assert_array_equal(pa.semantic, pb.semantic)
    np.testing.assert_allclose(pa.xyz, pb.xyz, atol=1e-6)
    assert (pa.instance == 5).all()


def test_label_majority_over_frames_with_ties_to_the_smaller_id():
    p = np.array([[0.0105, 0.0105, 0.0105]])
    f = FusedCloud(0.001, 1)
    f.add(LabeledPoints(np.repeat(p, 2, 0), [3, 3], [1, 1]))
    assert f.points().semantic.tolist() == [3]
    assert f.add(LabeledPoints(np.repeat(p, 2, 0), [2, 2], [1, 1])) == 0   # same voxel: nothing new
    assert f.points().semantic.tolist() == [2]                           # 2 : 2 tie → the smaller id
    f.add(LabeledPoints(p, [3], [1]))
    assert f.points().semantic.tolist() == [3]
    assert len(f) == 1 and f.add(LabeledPoints(np.zeros((0, 3)), [], [])) == 0

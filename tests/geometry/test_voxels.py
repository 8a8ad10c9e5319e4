import numpy as np

from sempnbv_cli.geometry import (
    LabeledPoints,
    VoxelSet,
    count_unique_voxels,
    voxel_downsample,
    voxel_indices,
    voxel_keys,
)
from sempnbv_cli.geometry.voxels import pack_voxel_indices, unpack_voxel_keys


def test_indices_are_floor_of_world_coordinates():
    xyz = np.array([[0.0, 0.0019, -0.0001], [0.002, -0.002, 0.0041]])
    np.testing.assert_array_equal(voxel_indices(xyz, 0.002), [[0, 0, -1], [1, -1, 2]])
    ijk = np.array([[-5, 7, 1000], [1 << 19, -(1 << 19), 0]])
    np.testing.assert_array_equal(unpack_voxel_keys(pack_voxel_indices(ijk)), ijk)


def test_world_anchored_counts_do_not_shift_when_far_points_are_added():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 0.1, (5000, 3))
    far = rng.uniform(0, 0.1, (3000, 3)) + [-3.7, 2.2, 0.9]      # would move a bounds-anchored grid
    for voxel in (0.002, 0.005):
        ka = np.unique(voxel_keys(a, voxel))
        kab = np.unique(voxel_keys(np.concatenate([a, far]), voxel))
        assert np.isin(ka, kab).all()
        assert count_unique_voxels(np.concatenate([a, far]), voxel) == (
            count_unique_voxels(a, voxel) + count_unique_voxels(far, voxel))
        # the far points share no voxel with `a`
        assert len(np.intersect1d(ka, np.unique(voxel_keys(far, voxel)))) == 0


def test_voxel_set_growth():
    vs = VoxelSet(0.005)
    a = np.array([[0.001, 0.001, 0.001], [0.002, 0.003, 0.004], [0.011, 0.0, 0.0]])
    assert vs.add(a) == 2
    assert vs.new_count(a) == 0
    assert vs.add(a + [0.0, 0.0, 0.005]) == 2
    assert len(vs) == 4
    np.testing.assert_array_equal(vs.contains(np.array([[0.004, 0.004, 0.004], [0.1, 0, 0]])), [True, False])
    other = VoxelSet(0.005, a)
    assert vs.intersection_count(other) == 2
    np.testing.assert_allclose(other.centres()[0], [0.0025, 0.0025, 0.0025])


def test_voxel_downsample_majority_first_and_centroid():
    xyz = np.array([[0.1, 0.1, 0.1], [0.3, 0.3, 0.3], [0.5, 0.5, 0.5], [1.5, 0.5, 0.5]]) * 0.01
    pts = LabeledPoints(xyz, semantic=[1, 2, 2, 3], instance=[4, 4, 5, 6])
    maj = voxel_downsample(pts, 0.01)
    assert len(maj) == 2
    np.testing.assert_array_equal(maj.semantic, [2, 3])
    np.testing.assert_array_equal(maj.instance, [4, 6])
    np.testing.assert_allclose(maj.xyz[0], np.mean(xyz[:3], axis=0), atol=1e-7)
    first, inv = voxel_downsample(pts, 0.01, label_mode="first", position="centre", return_inverse=True)
    np.testing.assert_array_equal(first.semantic, [1, 3])
    np.testing.assert_allclose(first.xyz[1], [0.015, 0.005, 0.005], atol=1e-7)
    np.testing.assert_array_equal(inv, [0, 0, 0, 1])


def test_majority_vote_counts_and_sorts_alike(monkeypatch):
    from sempnbv_cli.geometry import voxels

    rng = np.random.default_rng(0)
    inverse, values = rng.integers(0, 30, 500), rng.integers(0, 4, 500).astype(np.uint8)
    dense = voxels.majority_per_group(inverse, values, 31)            # group 30 is empty → 0
    monkeypatch.setattr(voxels, "_DENSE_VOTES", 0)
    np.testing.assert_array_equal(voxels.majority_per_group(inverse, values, 31), dense)
    counts = np.zeros((31, 4), int)
    np.add.at(counts, (inverse, values), 1)
    np.testing.assert_array_equal(dense, counts.argmax(axis=1))


def test_first_per_voxel_keeps_each_voxels_first_point():
    from sempnbv_cli.geometry.voxels import first_per_voxel, voxel_keys

    xyz = np.random.default_rng(3).uniform(-0.01, 0.01, (2000, 3))
    keys = voxel_keys(xyz, 0.004)
    first = {}
    for i, k in enumerate(keys.tolist()):
        first.setdefault(k, i)
    idx = first_per_voxel(xyz, 0.004)
    assert sorted(idx.tolist()) == sorted(first.values())
    assert np.all(np.diff(keys[idx]) > 0)                          # one per voxel, in key order

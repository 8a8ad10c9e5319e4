"""FusedCloud's multi-view consistency: a voxel is kept once enough distinct views agree on its cell, with its
labels from every point; noise seen by one view only is dropped."""

import numpy as np

from sempnbv_cli.fusion.cloud import FusedCloud
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.geometry.voxels import voxel_keys


def _surface(rng, n, label):
    """Points on a 4 cm square in the plane z = 0.1001 m, each view sampling it afresh (N,) labelled."""
    xyz = np.c_[rng.uniform(0.0, 0.04, (n, 2)), np.full(n, 0.1001)]
    return LabeledPoints(xyz, np.full(n, label), np.full(n, 7))


def test_surface_seen_twice_survives_and_noise_seen_once_does_not():
    rng = np.random.default_rng(0)
    noise = LabeledPoints(rng.uniform(0.2, 0.3, (300, 3)), np.full(300, 2), np.full(300, 7))
    view1 = _surface(rng, 4000, 1)
    f = FusedCloud(0.001, 7, min_views=2, consistency_voxel_m=0.004)
    first = f.add_view(LabeledPoints(np.r_[view1.xyz, noise.xyz], np.r_[view1.semantic, noise.semantic],
                                     np.full(4300, 7)))
    assert len(first) == 0 and len(f) == 0 and len(f.points(kept_only=False)) > 1000
    second = f.add_view(_surface(rng, 4000, 1))
    kept = f.points()
    assert len(second) == len(kept) == len(f) > 1000
    assert (kept.xyz[:, 2] < 0.11).all()                  # only the surface: the noise had one view
    assert set(kept.semantic.tolist()) == {1} and (kept.instance == 7).all()
    # the voxels of the first view in agreed cells are kept too, with their centroids
    assert len(kept) > len(np.unique(voxel_keys(_surface(rng, 4000, 1).xyz, 0.001))) * 0.9
    assert len(f.add_view(LabeledPoints(np.zeros((0, 3)), [], []))) == 0


def test_labels_travel_with_the_points_and_agreement_counts_distinct_views_not_points():
    p = np.array([[0.0105, 0.0105, 0.0105]])
    f = FusedCloud(0.001, 3, min_views=2, consistency_voxel_m=0.004)
    assert len(f.add_view(LabeledPoints(np.repeat(p, 5, 0), [3] * 5, [3] * 5))) == 0   # 5 points, one view
    q = p + 0.001                                         # another 1 mm voxel of the same 4 mm cell
    new = f.add_view(LabeledPoints(np.r_[q, q], [2, 2], [3, 3]))
    assert len(new) == 2                                  # both voxels kept once the second view agrees
    pts = f.points()
    np.testing.assert_allclose(pts.xyz, np.r_[p, q], atol=1e-9)
    assert pts.semantic.tolist() == [3, 2]
    assert len(f.add_view(LabeledPoints(p, [2], [3]))) == 0   # already kept: nothing new


def test_one_view_threshold_is_the_plain_fusion():
    rng = np.random.default_rng(1)
    frames = [_surface(rng, 500, 1 + i % 3) for i in range(3)]
    plain, one = FusedCloud(0.001, 7), FusedCloud(0.001, 7, min_views=1)
    for fr in frames:
        assert plain.add(fr) == len(one.add_view(fr))
    a, b = plain.points(), one.points()
    np.testing.assert_array_equal(a.xyz, b.xyz)
    np.testing.assert_array_equal(a.semantic, b.semantic)

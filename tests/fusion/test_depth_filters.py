"""Stereo depth filters on constructed maps: left-right consistency against a per-pixel loop, the mirrored
right view, flying pixels at a depth edge, and the composed filter."""

import numpy as np
import pytest

from sempnbv_cli.fusion.depth_filters import left_right_consistent, not_flying, right_view_disparity, trusted_disparity


def _brute_force_lr(dl, dr, max_diff):
    h, w = dl.shape
    out = np.zeros((h, w), bool)
    for y in range(h):
        for x in range(w):
            d = dl[y, x]
            if not (np.isfinite(d) and d > 0):
                continue
            xr = int(np.floor(x - d + 0.5))
            if 0 <= xr < w and np.isfinite(dr[y, xr]) and dr[y, xr] > 0 and abs(d - dr[y, xr]) <= max_diff:
                out[y, x] = True
    return out


def test_left_right_consistency_matches_a_per_pixel_loop():
    rng = np.random.default_rng(0)
    dl = rng.uniform(0.2, 6.0, (7, 13)).astype(np.float32)
    dr = (dl + rng.normal(0, 1.0, dl.shape)).astype(np.float32)
    dl[rng.random(dl.shape) < 0.15] = np.nan
    dr[rng.random(dr.shape) < 0.15] = 0.0
    dl[0, 0] = 3.0                    # matches column −3: outside the right image
    for thr in (0.5, 1.0, 2.0):
        got = left_right_consistent(dl, dr, thr)
        np.testing.assert_array_equal(got, _brute_force_lr(dl, dr, thr))
    assert not got[0, 0] and 0 < got.sum() < got.size


def test_a_shifted_pair_is_consistent_and_an_occluder_is_not():
    # a background at 2 px and a foreground bar at 5 px: the right view of an exact scene
    w = 20
    dl = np.full((3, w), 2.0, np.float32)
    dl[:, 8:12] = 5.0
    dr = np.full((3, w), 2.0, np.float32)
    dr[:, 3:7] = 5.0                  # the bar moves 5 px left in the right image
    ok = left_right_consistent(dl, dr, 0.5)
    assert ok[:, 8:12].all()                                      # the bar is seen by both
    assert not ok[:, 5:8].any()                                   # background the bar hides in the right view
    assert ok[:, 2:5].all() and ok[:, 12:].all() and not ok[:, :2].any()   # x − 2 < 0: outside the right image


def test_the_mirrored_pair_gives_the_right_view_disparity():
    rng = np.random.default_rng(1)
    tex = rng.integers(0, 255, (4, 40, 3), dtype=np.uint8)
    d = 3
    left, right = tex[:, :-d], tex[:, d:]          # right(x − d) = left(x): a constant 3 px disparity

    def exact(a, b):
        # a matcher that knows the scene: the disparity is the shift that makes b(x − s) equal a(x)
        out = np.full(a.shape[:2], np.nan, np.float32)
        for s in range(1, 8):
            same = (a[:, s:] == b[:, :-s]).all(axis=2)
            out[:, s:][same] = s
        return out

    dr = right_view_disparity(exact, left, right)
    assert dr.shape == left.shape[:2] and dr.dtype == np.float32
    assert np.nanmedian(dr) == d and (dr[:, : left.shape[1] - d] == d).mean() > 0.95


def test_a_flying_pixel_between_a_leaf_and_the_ground_is_removed_and_flat_depth_survives():
    z = np.full((9, 12), 0.80, np.float32)        # ground
    z[:, :6] = 0.40                                # leaf on the left half
    z[4, 6] = 0.60                                 # a mixed estimate on the edge
    z[0, 0] = 0.0                                  # a hole
    keep = not_flying(z, 0.02, 1)
    assert not keep[4, 6] and not keep[0, 0]
    assert keep[:, :5].sum() == 9 * 5 - 1          # the leaf inside its rim survives (the hole has no depth)
    assert keep[:, 8:].all()                       # the ground away from the edge survives
    slope = np.tile(np.linspace(0.40, 0.42, 12, dtype=np.float32), (9, 1))   # 0.5 % per pixel: a slanted leaf
    assert not_flying(slope, 0.02, 2).all()


@pytest.mark.parametrize("radius", [1, 2])
def test_the_flying_rim_grows_with_the_radius(radius):
    z = np.full((5, 20), 0.8, np.float32)
    z[:, :10] = 0.4
    keep = not_flying(z, 0.05, radius)
    assert (~keep).sum(axis=1).tolist() == [2 * radius] * 5


def test_trusted_disparity_applies_the_lr_check_then_the_flying_test():
    w = 30
    scene = np.full((6, w), 2.0, np.float32)        # left view: background 2 px, a bar of 6 px at 10 … 15
    scene[:, 10:16] = 6.0
    right_view = np.full((6, w), 2.0, np.float32)   # right view: the bar 6 px further left
    right_view[:, 4:10] = 6.0

    def known(left, right):
        # the mirrored call gets the mirrored right image first (its column 0 is marked 255)
        return right_view[:, ::-1].copy() if left[0, 0, 0] == 255 else scene.copy()

    left = np.zeros((6, w, 3), np.uint8)
    right = np.zeros((6, w, 3), np.uint8)
    right[:, -1] = 255
    out = trusted_disparity(known, left, right, lr_max_diff_px=0.5)
    lost = np.isnan(out[0])
    assert np.flatnonzero(lost).tolist() == [0, 1, 6, 7, 8, 9]   # outside the right image; hidden by the bar
    both = trusted_disparity(known, left, right, lr_max_diff_px=0.5, flying_max_rel_step=0.1)
    # the bar's right edge and the background beside it are flying; its left edge borders a hole (no step)
    assert np.flatnonzero(np.isnan(both[0])).tolist() == [0, 1, 6, 7, 8, 9, 15, 16]
    assert np.array_equal(trusted_disparity(known, left, right), scene)   # no filter: the matcher's output

import numpy as np

from sempnbv_cli.eval.gain_audit import new_gt_keys, summarise_step
from sempnbv_cli.geometry.voxels import unique_voxel_keys


def test_true_gain_counts_new_ground_truth_voxels_only():
    v = 0.002
    gt = (np.arange(10)[:, None] * [v, 0, 0]) + v / 2                 # ten GT voxels on a line
    gt_keys = unique_voxel_keys(gt, v)
    covered = gt_keys[:3]
    captures = {0: gt[[0, 1, 5]], 1: np.vstack([gt[[2, 6, 7, 8]], [[1.0, 1.0, 1.0]]]), 2: np.zeros((0, 3))}
    poses = np.stack([np.eye(4) * (i + 1) for i in range(3)])
    gains = [len(k) for k in new_gt_keys(poses, lambda T: captures[int(T[0, 0]) - 1], gt_keys, covered, v)]
    # pose 0 adds voxel 5; pose 1 adds 6, 7, 8 (2 is covered, the far point is no GT); pose 2 sees nothing
    assert gains == [1, 3, 0]


def test_step_summary_ranks_and_shares():
    rows = [{"radius_m": r, "true_gain": t, "est_a": a, "est_b": b}
            for r, t, a, b in [(0.4, 10, 1.0, 3.0), (0.3, 40, 2.0, 2.0), (0.25, 20, 3.0, 1.0)]]
    s = summarise_step(rows, ["a", "b"])
    assert s["best_true_gain"] == 40 and s["best_radius_m"] == 0.3
    assert s["rho_a"] == 0.5 and s["rho_b"] == -0.5               # ranks (1,2,3) vs (1,3,2) and (3,2,1)
    assert s["pick_share_a"] == 0.5 and s["pick_radius_a"] == 0.25
    assert s["pick_share_b"] == 0.25 and s["pick_radius_b"] == 0.4


def test_new_keys_and_the_stem_summary():
    """`new_gt_keys` lists what each pose adds; `summarise_step(organ='stem')` ranks on the stem columns."""
    v = 0.002
    gt = (np.arange(6)[:, None] * [v, 0, 0]) + v / 2
    gt_keys = unique_voxel_keys(gt, v)
    new = new_gt_keys(np.stack([np.eye(4)]), lambda T: gt[[1, 2, 4]], gt_keys, gt_keys[[2]], v)
    np.testing.assert_array_equal(new[0], gt_keys[[1, 4]])
    rows = [{"radius_m": r, "true_gain": t, "true_stem_gain": ts, "est_a": a, "est_stem_a": sa}
            for r, t, ts, a, sa in [(0.4, 10, 0, 3.0, 0.0), (0.3, 5, 4, 1.0, 2.0), (0.25, 8, 1, 2.0, 1.0)]]
    whole, stem = summarise_step(rows, ["a"]), summarise_step(rows, ["a"], organ="stem")
    assert whole["best_true_gain"] == 10 and whole["pick_share_a"] == 1.0
    assert stem["best_true_gain"] == 4 and stem["best_radius_m"] == 0.3
    assert stem["pick_share_a"] == 1.0 and stem["rho_a"] == 1.0


def test_an_estimate_that_is_flat_picks_nothing():
    """No stem target at all (every estimate 0): the pick share and radius are undefined, not the first row's."""
    rows = [{"radius_m": r, "true_stem_gain": t, "est_stem_a": 0.0} for r, t in [(0.4, 0), (0.3, 7)]]
    s = summarise_step(rows, ["a"], organ="stem")
    assert s["best_true_gain"] == 7
    assert np.isnan(s["pick_share_a"]) and np.isnan(s["pick_radius_a"]) and np.isnan(s["rho_a"])

import numpy as np

from sempnbv_cli.eval.gain_audit import summarise_step, true_gains
from sempnbv_cli.geometry.voxels import unique_voxel_keys


def test_true_gain_counts_new_ground_truth_voxels_only():
    v = 0.002
    gt = (np.arange(10)[:, None] * [v, 0, 0]) + v / 2                 # ten GT voxels on a line
    gt_keys = unique_voxel_keys(gt, v)
    covered = gt_keys[:3]
    captures = {0: gt[[0, 1, 5]], 1: np.vstack([gt[[2, 6, 7, 8]], [[1.0, 1.0, 1.0]]]), 2: np.zeros((0, 3))}
    poses = np.stack([np.eye(4) * (i + 1) for i in range(3)])
    gains = true_gains(poses, lambda T: captures[int(T[0, 0]) - 1], gt_keys, covered, v)
    # pose 0 adds voxel 5; pose 1 adds 6, 7, 8 (2 is covered, the far point is no GT); pose 2 sees nothing
    assert gains.tolist() == [1, 3, 0]


def test_step_summary_ranks_and_shares():
    rows = [{"radius_m": r, "true_gain": t, "est_a": a, "est_b": b}
            for r, t, a, b in [(0.4, 10, 1.0, 3.0), (0.3, 40, 2.0, 2.0), (0.25, 20, 3.0, 1.0)]]
    s = summarise_step(rows, ["a", "b"])
    assert s["best_true_gain"] == 40 and s["best_radius_m"] == 0.3
    assert s["rho_a"] == 0.5 and s["rho_b"] == -0.5               # ranks (1,2,3) vs (1,3,2) and (3,2,1)
    assert s["pick_share_a"] == 0.5 and s["pick_radius_a"] == 0.25
    assert s["pick_share_b"] == 0.25 and s["pick_radius_b"] == 0.4

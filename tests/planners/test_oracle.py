import numpy as np
import pytest

from sempnbv_cli.config.nbv import PlannerOptions
from sempnbv_cli.eval.bounds import greedy_bound
from sempnbv_cli.geometry.types import LabeledPoints
from sempnbv_cli.planners.base import PlanContext
from sempnbv_cli.planners.oracle import OraclePlanner
from sempnbv_cli.sensors.samplers import top_down_pose

CENTRE = np.array([0.2, 0.1, 0.12])
AXES_M = np.array([0.10, 0.05, 0.08])


def _ellipsoid(n, seed=0):
    """Surface points (n,3) and outward normals of an ellipsoid around CENTRE (convex: culling = visibility)."""
    u = np.random.default_rng(seed).normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    normals = u / AXES_M**2
    return CENTRE + u * AXES_M, normals / np.linalg.norm(normals, axis=1, keepdims=True)


GT_XYZ, GT_NORMALS = _ellipsoid(6000)
#: the bottom cap is "stem", the rest "leaf"
GT_SEMANTIC = np.where(GT_XYZ[:, 2] < CENTRE[2] - 0.05, 1, 2).astype(np.uint8)


class FakeCapture:
    """Ground-truth probe: the labelled ellipsoid points facing the camera; counts calls."""

    def __init__(self):
        self.calls = 0

    def __call__(self, T):
        self.calls += 1
        facing = np.einsum("ij,ij->i", GT_NORMALS, T[:3, 3] - GT_XYZ) > 0
        return LabeledPoints(GT_XYZ[facing], GT_SEMANTIC[facing], np.ones(int(facing.sum()), np.uint16))


def _labeled(xyz):
    return LabeledPoints(np.asarray(xyz, np.float32), np.full(len(xyz), 2, np.uint8), np.zeros(len(xyz), np.uint16))


def _ctx(observed_xyz, captured, capture, reachable=lambda T: True, rng=None):
    return PlanContext(step=len(captured), n_views=8, centre_world=CENTRE, radius_m=0.4,
                       observed=_labeled(observed_xyz), captured_T_world_cam=np.asarray(captured),
                       is_reachable=reachable, rng=rng or np.random.default_rng(0), simulate_capture=capture)


def _voxels(xyz, v=0.002):
    return set(map(tuple, np.floor(np.asarray(xyz, np.float64) / v).astype(int).tolist()))


def _brute_force_gains(planner, observed_xyz, capture, stem_weight=1.0):
    """Per reachable candidate: its new voxels, a new voxel holding a stem point counting stem_weight."""
    seen = _voxels(np.asarray(observed_xyz, np.float32))
    gains = {}
    for i, T in enumerate(planner.poses):
        if planner.reachable[i]:
            pts = capture(T)
            stem = _voxels(pts.xyz[pts.semantic == 1]) - seen
            gains[i] = len(_voxels(pts.xyz) - seen - stem) + stem_weight * len(stem)
    return gains


def test_oracle_step_is_optimal_over_its_candidates():
    capture, top = FakeCapture(), top_down_pose(CENTRE)
    observed = capture(top).xyz
    planner = OraclePlanner(None, PlannerOptions())
    r = planner.plan(_ctx(observed, top[None], capture))
    assert planner.needs_ground_truth and not planner.needs_completer
    assert r.info["n_candidates"] == 81 and r.info["n_reachable"] == 81
    brute = _brute_force_gains(planner, observed, capture)
    assert r.info["gains"] == [brute[i] for i in range(81)]
    assert r.info["best_gain"] == max(brute.values()) > 0
    assert brute[r.info["best_index"]] == max(brute.values())
    np.testing.assert_array_equal(r.T_world_cam, planner.poses[r.info["best_index"]])
    assert r.info["gains"][80] == 0                          # the top-down view adds nothing again


def test_oracle_skips_unreachable_candidates():
    capture, top = FakeCapture(), top_down_pose(CENTRE)
    observed = capture(top).xyz
    best = OraclePlanner(None, PlannerOptions()).plan(_ctx(observed, top[None], capture)).T_world_cam

    def not_best(T):
        return not np.allclose(T, best)

    planner = OraclePlanner(None, PlannerOptions())
    r = planner.plan(_ctx(observed, top[None], capture, reachable=not_best))
    brute = _brute_force_gains(planner, observed, capture)
    assert r.info["n_reachable"] == 80 and r.info["gains"].count(None) == 1
    assert not np.allclose(r.T_world_cam, best) and r.info["best_gain"] == max(brute.values())
    none = OraclePlanner(None, PlannerOptions()).plan(_ctx(observed, top[None], capture, lambda T: False))
    assert none.T_world_cam is None


def test_greedy_episode_optimal_each_step_cached_and_bounded():
    capture, top = FakeCapture(), top_down_pose(CENTRE)
    planner = OraclePlanner(None, PlannerOptions(oracle_extra_candidates=20))
    observed, captured = capture(top).xyz, [top]
    gt = _voxels(GT_XYZ)
    curve = [len(_voxels(observed) & gt) / len(gt)]
    for _ in range(3):
        r = planner.plan(_ctx(observed, captured, capture))
        brute = _brute_force_gains(planner, observed, capture)
        assert r.info["best_gain"] == max(brute.values())     # no candidate adds more GT voxels
        observed = np.concatenate([observed, capture(r.T_world_cam).xyz])
        captured.append(r.T_world_cam)
        curve.append(len(_voxels(observed) & gt) / len(gt))
    assert r.info["n_candidates"] == 101
    extra = planner.poses[81:, :3, 3] - CENTRE
    np.testing.assert_allclose(np.linalg.norm(extra, axis=1), 0.4)
    assert np.all(extra[:, 2] >= 0)
    assert np.all(np.diff(curve) >= 0) and curve[-1] > 0.8
    bound = greedy_bound(np.array(curve))
    assert np.all(bound >= np.array(curve)) and np.all(bound <= 1.0)
    # captures are probed once per candidate per episode (the brute-force calls above are extra, counted apart)
    before = capture.calls
    planner.plan(_ctx(observed, captured, capture))
    assert capture.calls == before


def test_stem_oracle_weighs_new_stem_voxels():
    capture, top = FakeCapture(), top_down_pose(CENTRE)
    observed = capture(top).xyz
    ctx = _ctx(observed, top[None], capture)
    ctx.true_clearance_m = lambda eyes: np.linalg.norm(eyes - CENTRE, axis=1) - AXES_M.max()
    plain, stem = OraclePlanner("rich", PlannerOptions()), OraclePlanner("stem", PlannerOptions(oracle_stem_weight=5))
    rp, rs = plain.plan(ctx), stem.plan(ctx)
    assert stem.name == "oracle:stem" and stem.stem_weight == 5 and plain.stem_weight == 1
    np.testing.assert_array_equal(stem.poses, plain.poses)     # the rich candidates and clearance of oracle:rich
    for planner, res, w in ((plain, rp, 1.0), (stem, rs, 5.0)):
        brute = _brute_force_gains(planner, observed, capture, w)
        assert [res.info["gains"][i] for i in sorted(brute)] == pytest.approx([brute[i] for i in sorted(brute)])
        assert res.info["best_gain"] == pytest.approx(max(brute.values()))
    stem_gain = _brute_force_gains(stem, observed, capture, 1e6)
    whole_gain = _brute_force_gains(stem, observed, capture)
    # the stem oracle gives up whole-plant voxels for stem ones: its pick sees more of the stem cap
    assert stem_gain[rs.info["best_index"]] > stem_gain[rp.info["best_index"]]
    assert whole_gain[rs.info["best_index"]] < whole_gain[rp.info["best_index"]]


def test_rich_oracle_stem_aims_look_at_the_true_stem_its_candidates_see():
    """With one stem aim, oracle:rich appends the rich candidates around the mean of the 2 mm voxels of the stem
    points that its plant-point candidates capture (recomputed here from the captures, voxelised with floor
    division), keeps their clearance, and renders each plant-point candidate once."""
    capture, top = FakeCapture(), top_down_pose(CENTRE)
    observed = capture(top).xyz
    ctx = _ctx(observed, top[None], capture)
    ctx.true_clearance_m = lambda eyes: np.linalg.norm(eyes - CENTRE, axis=1) - AXES_M.max()
    plain, aimed = OraclePlanner("rich", PlannerOptions()), OraclePlanner("rich", PlannerOptions(oracle_stem_aims=1))
    plain.plan(ctx)
    stem_voxels = set()
    for i in np.flatnonzero(plain.reachable):
        pts = capture(plain.poses[i])
        stem_voxels |= _voxels(pts.xyz[pts.semantic == 1])
    capture.calls = 0
    res = aimed.plan(ctx)
    n = len(plain.poses)
    assert len(aimed.poses) == 2 * n and aimed.labels[n].startswith("stem:")
    np.testing.assert_array_equal(aimed.poses[:n], plain.poses)
    expected_aim = (np.array(sorted(stem_voxels)) + 0.5).mean(axis=0) * 0.002
    eyes = aimed.poses[n:, :3, 3]
    forward = aimed.poses[n:, :3, 2]
    # every appended camera looks at the stem aim: the aim lies on its optical axis
    to_aim = expected_aim - eyes
    along = np.einsum("kj,kj->k", to_aim, forward)
    np.testing.assert_allclose(np.linalg.norm(to_aim - along[:, None] * forward, axis=1), 0.0, atol=1e-6)
    assert expected_aim[2] < CENTRE[2] - 0.05
    assert not aimed.reachable[n:][ctx.true_clearance_m(eyes) < PlannerOptions().clearance_m].any()
    assert capture.calls == int(aimed.reachable.sum())               # every reachable candidate rendered once
    assert res.info["n_candidates"] == 2 * n
    close = OraclePlanner("rich", PlannerOptions(oracle_stem_aims=1, aim_radii_m=[0.25]))
    close.plan(ctx)
    stem_eyes = close.poses[n:, :3, 3]
    assert len(close.poses) == n + n // len(PlannerOptions().candidate_radii_m)
    np.testing.assert_allclose(np.linalg.norm(stem_eyes - expected_aim, axis=1), 0.25, atol=1e-9)


def test_oracle_arguments():
    assert OraclePlanner("5", PlannerOptions()).voxel_m == pytest.approx(0.005)
    assert OraclePlanner("5mm", PlannerOptions()).name == "oracle:5"
    with pytest.raises(ValueError):
        OraclePlanner("abc", PlannerOptions())
    with pytest.raises(ValueError, match="simulate_capture"):
        OraclePlanner(None, PlannerOptions()).plan(_ctx(GT_XYZ[:10], top_down_pose(CENTRE)[None], None))

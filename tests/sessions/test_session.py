"""Robot sessions: captures kept and rebuilt bit for bit, kills at any write recovered without loss or double fusion,
retries, the plan when nothing is reachable, and bad captures refused before anything is written."""

import hashlib
from pathlib import Path

import numpy as np
import pytest

from sempnbv_cli.config.robot import FuseConfig, PlanViewConfig
from sempnbv_cli.errors import InputError
from sempnbv_cli.fusion.cloud import FusedCloud
from sempnbv_cli.planners import PLANNERS
from sempnbv_cli.planners.base import PlanResult
from sempnbv_cli.sensors.poses import look_at
from sempnbv_cli.sensors.samplers import top_down_pose
from sempnbv_cli.sessions import session as session_mod
from sempnbv_cli.sessions.session import NoReachableView, Session

H, W = 30, 40
K = np.array([[40.0, 0.0, 20.0], [0.0, 40.0, 15.0], [0.0, 0.0, 1.0]])
CENTRE = np.array([0.0, 0.0, 0.1])


def capture(i: int) -> dict:
    """A synthetic capture: a tilted plane ≈ 0.4 m away, random organ labels, a disc target and a corner obstacle."""
    rng = np.random.default_rng(i)
    eye = CENTRE + 0.4 * np.array([np.sin(0.3 * i), 0.1 * i, np.cos(0.3 * i)])
    vv, uu = np.mgrid[0:H, 0:W]
    depth = (0.4 + 0.002 * uu + 0.001 * vv + rng.uniform(0, 1e-3, (H, W))).astype(np.float32)
    depth[0, :5] = 0.0
    mask = (uu - W / 2) ** 2 + (vv - H / 2) ** 2 < 100
    return {"T_world_cam": look_at(eye, CENTRE), "K": K, "depth_m": depth,
            "semantic": rng.integers(1, 4, (H, W)).astype(np.uint8), "target_mask": mask,
            "obstacle_mask": (uu < 5) & (vv < 5)}


def state_of(root: Path) -> dict:
    with np.load(root / "fused.npz") as z:
        return {k: z[k].copy() for k in z.files}


def same_state(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def digest(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A session of captures 0, 1, 2 fused without incident."""
    root = tmp_path_factory.mktemp("reference") / "s"
    s = Session.open(root)
    for i in range(3):
        s.fuse(**capture(i))
    return root


def test_the_folder_keeps_every_capture_and_rebuilds_the_same_bits(reference):
    s = Session.open(reference)
    assert s.n_captures == 3 and sorted(p.name for p in (reference / "captures").iterdir()) == ["0000", "0001", "0002"]
    assert {p.name for p in (reference / "captures" / "0001").iterdir()} >= {
        "depth.npy", "semantic.npy", "target_mask.npy", "obstacle_mask.npy", "capture.json"}
    before = state_of(reference)
    rebuilt = s.rebuild()
    assert same_state(before, state_of(reference))
    incremental = FusedCloud(0.001, 1)
    for i in range(3):
        c = capture(i)
        incremental.add(session_mod.target_points(c["depth_m"], K, c["T_world_cam"], c["target_mask"], c["semantic"]))
    assert np.array_equal(rebuilt.points().xyz, incremental.points().xyz)
    assert len(rebuilt) == len(incremental) > 100


class Kill(BaseException):
    """Stands for kill -9: no `except Exception` handler sees it."""


def _crash_at(monkeypatch, point: str) -> None:
    """Make the next write at `point` die."""
    targets = {"capture-array": (session_mod.np, "save"), "capture-rename": (session_mod.os, "rename"),
               "manifest": (session_mod, "write_json"), "ply": (session_mod, "write_points_ply"),
               "npz": (session_mod.np, "savez")}
    obj, name = targets[point]
    real = getattr(obj, name)

    def dying(*args, **kwargs):
        if point == "manifest" and "manifest" not in str(args[0]):
            return real(*args, **kwargs)
        raise Kill(point)
    monkeypatch.setattr(obj, name, dying)


@pytest.mark.parametrize("point", ["capture-array", "capture-rename", "manifest", "ply", "npz"])
def test_a_kill_at_any_write_loses_no_capture_and_fuses_none_twice(tmp_path, monkeypatch, reference, point):
    root = tmp_path / "s"
    Session.open(root).fuse(**capture(0))
    with monkeypatch.context() as m:
        _crash_at(m, point)
        with pytest.raises(Kill):
            Session.open(root).fuse(**capture(1))
    (root / "captures" / ".0001.left-by-a-kill.tmp").mkdir(exist_ok=True)     # what kill -9 leaves behind
    (root / ".fused.npz.left-by-a-kill.tmp").write_bytes(b"half")
    fused_before = len(state_of(root)["obstacle_counts"])
    adds = []
    real_add = FusedCloud.add
    monkeypatch.setattr(FusedCloud, "add", lambda self, pts: adds.append(len(pts)) or real_add(self, pts))
    s = Session.open(root)
    for i in (1, 2):       # the robot loop retries the capture it did not see succeed, then goes on
        s.fuse(**capture(i))
    assert len(adds) == 3 - fused_before       # each capture fused once over the whole history
    assert s.n_captures == 3 and len({c["id"] for c in s.manifest["captures"]}) == 3
    assert same_state(state_of(root), state_of(reference))
    assert not list(root.rglob("*.tmp"))


class StayPlanner:
    """Test-only planner that never finds a reachable pose."""

    needs_completer = needs_ground_truth = False

    def __init__(self, arg, options):
        self.name = "stay-test"

    def plan(self, ctx):
        return PlanResult(None, info={"n_tried": 80})


def test_a_retried_fuse_is_a_no_op_unless_the_plan_said_stay(tmp_path, monkeypatch):
    monkeypatch.setitem(PLANNERS, "stay-test", (__name__, "StayPlanner", None))
    s = Session.open(tmp_path / "s")
    assert not s.fuse(**capture(0)).duplicate
    assert s.fuse(**capture(0)).duplicate and s.n_captures == 1
    view = s.plan(PlanViewConfig(planner="stay-test", centre_m=list(CENTRE)))
    assert not view.moved and not view.planned and np.array_equal(view.T_world_cam, capture(0)["T_world_cam"])
    assert view.info["n_tried"] == 80 and view.q_rad is not None and view.move_time_s == 0.0
    res = s.fuse(**capture(0))        # the authors' behaviour: stay put and capture again
    assert not res.duplicate and res.index == 1
    with pytest.raises(NoReachableView, match="no reachable"):
        s.plan(PlanViewConfig(planner="stay-test", centre_m=list(CENTRE), on_unreachable="raise"))


def test_the_first_plan_is_the_top_down_view_and_no_arm_gives_no_joints(tmp_path):
    s = Session.open(tmp_path / "s")
    view = s.plan(PlanViewConfig(planner="even:11", centre_m=list(CENTRE)))
    assert view.step == 0 and view.moved and view.ik_ok and view.q_rad.shape == (6,)
    assert np.array_equal(view.T_world_cam, top_down_pose(CENTRE, 0.40))
    assert np.allclose(view.look_at_m, CENTRE)
    view = s.plan(PlanViewConfig(planner="even:11", centre_m=list(CENTRE), use_arm=False))
    assert view.q_rad is None and view.ik_ok is None
    with pytest.raises(InputError, match="centre_m"):
        s.plan(PlanViewConfig(planner="even:11"))
    with pytest.raises(InputError, match="ground truth"):
        s.plan(PlanViewConfig(planner="oracle", centre_m=list(CENTRE)))


def _bad(c: dict, **change) -> dict:
    return {**c, **change}


def test_bad_captures_raise_before_anything_is_written(tmp_path):
    root = tmp_path / "s"
    s = Session.open(root)
    c = capture(0)
    s.fuse(**c)
    before = digest(root)
    skew = c["T_world_cam"].copy()
    skew[0, 1] += 0.01
    row = c["T_world_cam"].copy()
    row[3, 0] = 0.5
    cases = [(_bad(c, T_world_cam=skew), "rigid"), (_bad(c, T_world_cam=row), "rigid"),
             (_bad(c, semantic=c["semantic"][:-1]), "semantic: image of shape"),
             (_bad(c, target_mask=np.zeros((H, W), bool)), "target mask is empty"),
             (_bad(c, depth_m=None), "exactly one"),
             (_bad(c, depth_m=None, left=np.zeros((H, W, 3), np.uint8)), "both"),
             (_bad(c, K=np.eye(3) * [0, 1, 1]), "fx, fy > 0")]
    for bad, words in cases:
        with pytest.raises(InputError, match=words):
            s.fuse(**bad)
    with pytest.raises(InputError, match="fuse_voxel_m"):
        Session.open(root, FuseConfig(fuse_voxel_m=0.002))
    assert digest(root) == before


def test_disparity_and_depth_give_the_same_capture(tmp_path):
    c = capture(0)
    depth = c.pop("depth_m")
    disparity = np.where(depth > 0, K[0, 0] * 0.0381 / np.where(depth > 0, depth, 1.0), 0.0).astype(np.float32)
    a = Session.open(tmp_path / "a").fuse(**c, depth_m=depth)
    b = Session.open(tmp_path / "b").fuse(**c, disparity_px=disparity)
    assert a.n_points == b.n_points and abs(a.fused_points - b.fused_points) <= a.fused_points // 50


def test_a_stereo_pair_is_matched_with_sgbm_to_the_depth_of_its_shift(tmp_path):
    import cv2

    rng = np.random.default_rng(0)
    left = cv2.GaussianBlur(np.repeat(rng.integers(0, 255, (60, 80, 1)).astype(np.uint8), 3, axis=2), (3, 3), 0)
    Kx = np.array([[80.0, 0.0, 40.0], [0.0, 80.0, 30.0], [0.0, 0.0, 1.0]])
    s = Session.open(tmp_path / "s")
    res = s.fuse(look_at(np.array([0.0, 0.0, 0.5]), np.zeros(3)), Kx, left=left, right=np.roll(left, -6, axis=1))
    depth = np.load(tmp_path / "s" / "captures" / "0000" / "depth.npy")
    assert res.n_points > 1000
    assert abs(np.median(depth[depth > 0]) - 80 * 0.0381 / 6) < 0.01


def test_multi_view_agreement_keeps_what_two_captures_share_and_is_fixed_per_session(tmp_path):
    from sempnbv_cli.config.nbv import StereoFilters

    cfg = FuseConfig(stereo_filters=StereoFilters(min_views=2))
    a, b = capture(0), capture(0)
    b["depth_m"] = b["depth_m"] + np.float32(2e-4)          # the same view again, a new capture
    c = capture(3)
    root = tmp_path / "s"
    s = Session.open(root, cfg)
    assert s.fuse(**a).fused_points == 0                     # one view alone agrees with nothing
    # the planner sees the first view unfiltered, as in run-nbv
    assert len(s.cloud().observed()) == len(s.cloud().points(kept_only=False)) > 100
    assert s.plan(PlanViewConfig(planner="volumetric", use_arm=False)).moved
    s.fuse(**b)
    s.fuse(**c)
    direct = FusedCloud(0.001, 1, min_views=2, consistency_voxel_m=cfg.stereo_filters.consistency_voxel_m)
    for cap in (a, b, c):
        direct.add(session_mod.target_points(cap["depth_m"], K, cap["T_world_cam"], cap["target_mask"],
                                             cap["semantic"]))
    assert 100 < len(direct) < len(direct.points(kept_only=False))
    assert np.array_equal(s.cloud().points().xyz, direct.points().xyz)
    reopened = Session.open(root)                            # the settings come from session.json
    assert np.array_equal(reopened.cloud().points().xyz, direct.points().xyz)
    assert np.array_equal(reopened.rebuild().points().xyz, direct.points().xyz)
    with pytest.raises(InputError, match="min_views = 2, not 1"):
        Session.open(root, FuseConfig())

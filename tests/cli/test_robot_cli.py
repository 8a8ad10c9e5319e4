"""`sempnbv export-episode`, `fuse`, `plan-view` and `import-bag`: replaying a simulated episode through the robot
commands gives run-nbv's poses and fused cloud; bad captures and bags are one-line errors that change nothing."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.io.images import read_array
from sempnbv_cli.io.ply import read_ply, write_labeled_ply
from tests.episodes.nbv_fixtures import synthetic_plant
from tests.sessions.bags import write_bag

runner = CliRunner()
CI = str(Path(__file__).resolve().parents[2] / "configs" / "ci.yaml")
PLANNERS = ("even:11", "whole", "semp", "sim")
PLANT = "user:plant"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """run-nbv at the CI scale (160 × 90, 3 views; even:11 has its own 8) on one synthetic plant. Multi-view
    agreement is asked for, which ground-truth-depth episodes do not apply: the replays must not apply it either."""
    tmp = tmp_path_factory.mktemp("robot-run")
    ply = write_labeled_ply(tmp / "plant.ply", synthetic_plant())
    r = runner.invoke(app, ["run-nbv", "--config", CI, "--workers", "1", "--cache", str(tmp / "cache"),
                            "--set", "nbv.stereo_filters.min_views=2",
                            "--plants", str(ply), "--planner", ",".join(PLANNERS), "--out", str(tmp / "run")])
    assert r.exit_code == 0, r.output
    return tmp / "run"


def _episode(run: Path, label: str) -> tuple[np.ndarray, dict]:
    stem = f"user-plant__{label.replace(':', '-')}__s0"
    rec = json.loads((run / "episodes" / f"{stem}.json").read_text())
    cloud, _ = read_ply(run / "clouds" / f"{stem}.ply")
    return np.asarray(rec["poses"]), cloud["vertex"]


@pytest.fixture(scope="module")
def exports(run_dir, tmp_path_factory):
    out = {}
    for label in PLANNERS:
        dest = tmp_path_factory.mktemp("export") / label.replace(":", "-")
        r = runner.invoke(app, ["export-episode", str(run_dir), PLANT, "--planner", label, "--out", str(dest)])
        assert r.exit_code == 0, r.output
        out[label] = dest
    return out


def _fuse_args(session: Path, config: Path, capture: Path, pose: Path) -> list[str]:
    return ["fuse", str(session), "--config", str(config), "--pose", str(pose), "--depth", str(capture / "depth.npy"),
            "--labels", str(capture / "semantic.png"), "--target-mask", str(capture / "target_mask.png"),
            "--obstacle-mask", str(capture / "obstacle_mask.png")]


def _plan(session: Path, config: Path) -> dict:
    r = runner.invoke(app, ["plan-view", str(session), "--config", str(config)])
    assert r.exit_code == 0, r.output
    return json.loads((session / "next_view.json").read_text())


@pytest.mark.parametrize("label", PLANNERS)
def test_export_then_fuse_and_plan_view_per_step_reproduce_run_nbv(run_dir, exports, tmp_path, label):
    poses, cloud = _episode(run_dir, label)
    export, session = exports[label], tmp_path / "session"
    config = export / "robot.yaml"
    for k, T_run in enumerate(poses):
        view = _plan(session, config)
        assert np.array_equal(np.asarray(view["T_world_cam"]), T_run), f"view {k}"
        assert view["moved"] and view["reachable"] and view["ik_ok"] and len(view["q_rad"]) == 6
        assert np.allclose(view["camera_xyz_m"], T_run[:3, 3])
        assert set(view["timings_s"]) == {"completion", "candidates", "hpr", "other"}
        if k > 0 and label in ("whole", "semp"):
            assert (session / "next_view_predicted.ply").is_file()
        r = runner.invoke(app, _fuse_args(session, config, export / "captures" / f"{k:04d}",
                                          session / "next_view.json"))
        assert r.exit_code == 0, r.output
    fused, _ = read_ply(session / "fused.ply")
    for key in ("x", "y", "z", "label", "instance"):
        assert np.array_equal(fused["vertex"][key], cloud[key]), key
    # the acquisition is complete: one more plan is refused
    r = runner.invoke(app, ["plan-view", str(session), "--config", str(config)])
    assert r.exit_code == 2 and "complete" in r.output


def _bag_captures(export: Path, poses: np.ndarray, n: int) -> list[dict]:
    caps = []
    for k in range(n):
        c = export / "captures" / f"{k:04d}"
        caps.append({"T_world_cam": poses[k], "/cam/depth": np.load(c / "depth.npy"),
                     "/cam/labels": read_array(c / "semantic.png"),
                     "/cam/target_mask": read_array(c / "target_mask.png"),
                     "/cam/obstacle_mask": read_array(c / "obstacle_mask.png")})
    return caps


BAG_ARGS = ["--depth", "/cam/depth", "--labels", "/cam/labels", "--target-mask", "/cam/target_mask",
            "--obstacle-mask", "/cam/obstacle_mask", "--camera-info", "/cam/camera_info", "--tf-frame", "cam_optical"]


@pytest.mark.parametrize(("label", "ros1"), [("semp", False), ("whole", True)])
def test_a_rosbag_of_the_episode_imports_and_plans_as_run_nbv(run_dir, exports, tmp_path, label, ros1):
    """A bag of the first views: import-bag gives their poses (to the quaternions' precision) and the next planned
    pose is run-nbv's; the last view fused by `fuse` then gives run-nbv's cloud."""
    poses, cloud = _episode(run_dir, label)
    n = min(len(poses), 3) - 1
    export, session = exports[label], tmp_path / "session"
    K = np.asarray(json.loads((export / "captures" / "0000" / "pose.json").read_text())["K"])
    bag = write_bag(tmp_path / ("episode.bag" if ros1 else "episode"), _bag_captures(export, poses, n), K, ros1)
    args = ["import-bag", str(bag), "--session", str(session), "--config", str(export / "robot.yaml"), *BAG_ARGS]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert f"{n} captures fused" in r.output
    manifest = json.loads((session / "manifest.json").read_text())
    assert np.allclose([c["T_world_cam"] for c in manifest["captures"]], poses[:n], atol=1e-12)
    r = runner.invoke(app, args)     # a second import finds every stamp in the session
    assert r.exit_code == 0 and "0 captures fused, 2 already" in r.output
    view = _plan(session, export / "robot.yaml")
    assert np.allclose(view["T_world_cam"], poses[n], atol=1e-9)
    if len(poses) == n + 1:
        pose = tmp_path / "pose.npy"
        np.save(pose, poses[n])
        r = runner.invoke(app, _fuse_args(session, export / "robot.yaml", export / "captures" / f"{n:04d}", pose))
        assert r.exit_code == 0, r.output
        fused, _ = read_ply(session / "fused.ply")
        assert len(fused["vertex"]["x"]) == len(cloud["x"])
        assert np.array_equal(fused["vertex"]["label"], cloud["label"])
        for key in ("x", "y", "z"):
            assert np.allclose(fused["vertex"][key], cloud[key], atol=1e-6), key


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _one_line_error(r, *words):
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.output
    for w in words:
        assert w in r.output, (w, r.output)


def test_bad_captures_are_one_line_errors_and_leave_the_session_unchanged(exports, tmp_path):
    export = exports["semp"]
    config, cap = export / "robot.yaml", export / "captures" / "0000"
    session = tmp_path / "session"
    pose = cap / "pose.json"
    assert runner.invoke(app, _fuse_args(session, config, cap, pose)).exit_code == 0
    before = _digest(session)
    small = tmp_path / "small.npy"
    np.save(small, np.ones((10, 12), np.uint8))
    args = _fuse_args(session, config, cap, pose)
    _one_line_error(runner.invoke(app, [*args[:-4], "--labels", str(small), *args[-2:]]), str(small), "shape")
    bad = tmp_path / "bad_pose.json"
    T = np.asarray(json.loads(pose.read_text())["T_world_cam"])
    T[:3, :3] *= 1.1
    bad.write_text(json.dumps({"T_world_cam": T.tolist()}))
    _one_line_error(runner.invoke(app, _fuse_args(session, config, cap, bad)), str(bad), "rigid")
    empty = tmp_path / "empty.npy"
    np.save(empty, np.zeros(np.load(cap / "depth.npy").shape, np.uint8))
    _one_line_error(runner.invoke(app, [*args[:-4], "--target-mask", str(empty), *args[-2:]]), str(empty), "empty")
    assert _digest(session) == before


def test_bad_bags_are_one_line_errors_and_leave_the_session_unchanged(run_dir, exports, tmp_path):
    poses, _ = _episode(run_dir, "semp")
    export = exports["semp"]
    K = np.asarray(json.loads((export / "captures" / "0000" / "pose.json").read_text())["K"])
    caps = _bag_captures(export, poses, 2)
    session = tmp_path / "session"
    config = ["--config", str(export / "robot.yaml")]
    ok = write_bag(tmp_path / "ok", caps[:1], K)
    assert runner.invoke(app, ["import-bag", str(ok), "--session", str(session), *config, *BAG_ARGS]).exit_code == 0
    before = _digest(session)
    good = write_bag(tmp_path / "good", caps, K)
    late_tf = write_bag(tmp_path / "late_tf", caps, K, tf_offset_ns=50_000_000)
    no_info = write_bag(tmp_path / "no_info", caps, K, camera_info=False)
    cases = [
        (good, ["--depth", "/cam/nope"], ("/cam/nope", "no such topic")),
        (good, ["--tf-frame", "gripper"], ("gripper", "no such frame")),
        (no_info, [], ("/cam/camera_info",)),
        (late_tf, [], ("tolerance", "rig → cam_optical")),
    ]
    for bag, extra, words in cases:
        r = runner.invoke(app, ["import-bag", str(bag), "--session", str(session), *config, *BAG_ARGS, *extra])
        _one_line_error(r, *words)
    assert _digest(session) == before

"""`sempnbv run-nbv` and `sempnbv compare` through the CLI: outputs, report files, one-line errors."""

import csv
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.geometry.types import FLOWER, LEAF, STEM, LabeledMesh
from sempnbv_cli.io.ply import write_labeled_ply
from sempnbv_cli.scenes.generate import imported_pool
from sempnbv_cli.scenes.spec import PotSpec, SceneSpec

runner = CliRunner()
CI = str(Path(__file__).resolve().parents[2] / "configs" / "ci.yaml")


def _quad(c, u, v, label):
    c, u, v = (np.asarray(a, float) for a in (c, u, v))
    return LabeledMesh([c - u - v, c + u - v, c + u + v, c - u + v], [[0, 1, 2], [0, 2, 3]], [label] * 2, [0, 0])


def _run(args, tmp_path):
    return runner.invoke(app, ["run-nbv", "--config", CI, "--workers", "1", "--cache", str(tmp_path / "cache"),
                               *args])


def test_run_nbv_then_compare_writes_the_tables_clouds_and_report(tmp_path):
    out = tmp_path / "run"
    r = _run(["--planner", "even:27,random", "--species", "T", "--out", str(out)], tmp_path)
    assert r.exit_code == 0, r.output
    for name in ("steps.csv", "episodes.csv", "bounds.csv", "resolved_config.yaml", "manifest.json"):
        assert (out / name).is_file(), name
    with open(out / "episodes.csv") as f:
        episodes = list(csv.DictReader(f))
    assert [(e["plant"], e["planner"], e["views"]) for e in episodes] == [("taro#0", "even:27", "3"),
                                                                          ("taro#0", "random", "3")]
    assert all((out / e["cloud_ply"]).is_file() for e in episodes)
    assert "2 episodes run" in r.output and "even:27" in r.output
    # a second call finds everything done
    r = _run(["--planner", "even:27,random", "--species", "T", "--out", str(out)], tmp_path)
    assert r.exit_code == 0 and "0 episodes run, 2 done before" in r.output
    rep = tmp_path / "report"
    r = runner.invoke(app, ["compare", str(out), "--out", str(rep)])
    assert r.exit_code == 0, r.output
    md = (rep / "report.md").read_text()
    for heading in ("## Planners", "## Fig. 6 analogue", "## Oracle and the greedy bound",
                    "## System time per plant (modelled)", "## Fused clouds"):
        assert heading in md, heading
    assert "Omitted (no data): Table III needs even:11" in md and "taro-0__random__s0.ply" in md
    for png in ("fig6_even_space.png", "oracle_bounds.png"):
        assert (rep / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (rep / "manifest.json").is_file()


def _umbrella_scene(tmp_path) -> Path:
    """Two imported plants in one pot: a small plant under a wide umbrella-shaped one."""
    small = LabeledMesh.concatenate([_quad([0, 0, 0.03], [0.003, 0, 0], [0, 0, 0.03], STEM),
                                     _quad([0.03, 0, 0.05], [0.03, 0, 0.01], [0, 0.02, 0], LEAF),
                                     _quad([0, 0, 0.06], [0.01, 0, 0], [0, 0.01, 0], FLOWER)])
    umbrella = LabeledMesh.concatenate([_quad([0, 0, 0.125], [0.004, 0, 0], [0, 0, 0.125], STEM),
                                        _quad([0, 0, 0.25], [0.6, 0, 0], [0, 0.6, 0], LEAF)])
    paths = [write_labeled_ply(tmp_path / "small.ply", small), write_labeled_ply(tmp_path / "umbrella.ply", umbrella)]
    refs = imported_pool(paths)
    spec = SceneSpec("umbrella", 0, "test", "organs", 1, 2, 0.6,
                     tuple(PotSpec(0, i, 0.0, 0.0, 0.0, ref) for i, ref in enumerate(refs)))
    return spec.save(tmp_path / "umbrella.json")


def test_user_errors_are_one_line_with_exit_code_2(tmp_path):
    cases = [
        (["--planner", "greedy"], "unknown planner 'greedy'; valid planners: even, random"),
        (["--planner", "even:11,whole", "--ckpt", str(tmp_path / "nope.pt")],
         "nope.pt not found (needed by planner whole)"),
        (["--planner", "even", "--depth", "net", "--stereo-ckpt", str(tmp_path / "nope.pt")],
         "no stereo checkpoint at"),
        (["--planner", "even", "--depth", "lidar"], "--depth 'lidar'"),
        (["--planner", "even:1000"], "planner 'even:1000': even-space step must be 1 … 79"),
        (["--planner", "even", "--species", "cactus"], "--species 'cactus'"),
        (["--planner", "even:27", "--scene", str(_umbrella_scene(tmp_path)), "--species", "user:small"],
         "plant user:small: the top-down view"),
    ]
    for args, message in cases:
        r = _run([*args, "--out", str(tmp_path / "out")], tmp_path)
        assert r.exit_code == 2, (args, r.output)
        assert "error:" in r.output and "Traceback" not in r.output, r.output
        assert message in " ".join(r.output.split()), (message, r.output)
    r = runner.invoke(app, ["compare", str(tmp_path / "nothing"), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 2 and "nothing: not found" in r.output
    (tmp_path / "empty").mkdir()
    r = runner.invoke(app, ["compare", str(tmp_path / "empty"), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 2 and "not an NBV run folder" in r.output


def test_a_refused_run_nbv_keeps_the_folder_and_a_busy_folder_is_refused(tmp_path):
    from sempnbv_cli.io.manifest import RunRecord

    out = tmp_path / "run"
    args = ["--planner", "even:27", "--species", "T", "--out", str(out)]
    assert _run(args, tmp_path).exit_code == 0
    config, manifest = (out / "resolved_config.yaml").read_text(), (out / "manifest.json").read_text()
    r = _run([*args, "--set", "nbv.width_px=192"], tmp_path)
    assert r.exit_code == 2 and "different nbv config" in r.output, r.output
    with RunRecord(out, "nbv", lock=True):
        r = _run(args, tmp_path)
    assert r.exit_code == 2 and "another sempnbv run is writing into this folder" in " ".join(r.output.split())
    assert "Traceback" not in r.output and str(out.name) in r.output
    assert (out / "resolved_config.yaml").read_text() == config and (out / "manifest.json").read_text() == manifest

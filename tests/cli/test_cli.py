import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.io.ply import read_labeled_ply
from sempnbv_cli.plants.library import generate_plant

runner = CliRunner()
CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_help_lists_commands():
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0
    for cmd in ("plants", "scenes", "gen-scenes"):
        assert cmd in r.output


def test_export_and_import_round_trip(tmp_path):
    out = tmp_path / "taro.ply"
    r = runner.invoke(app, ["plants", "export", "taro", "--split", "test", "--out", str(out)])
    assert r.exit_code == 0, r.output
    m = read_labeled_ply(out)
    ref = generate_plant("taro", 0)
    np.testing.assert_array_equal(m.vertices, ref.vertices)
    np.testing.assert_array_equal(m.face_labels, ref.face_labels)
    assert (tmp_path / "taro.ply.manifest.json").is_file()
    lib = tmp_path / "lib"
    r = runner.invoke(app, ["plants", "import", str(out), "--name", "taro-copy", "--library", str(lib)])
    assert r.exit_code == 0, r.output
    assert (lib / "taro-copy.ply").is_file()
    r = runner.invoke(app, ["plants", "list", "--species", "T", "--split", "test", "--library", str(lib),
                            "--no-cache", "--csv", str(tmp_path / "t.csv")])
    assert r.exit_code == 0, r.output
    rows = (tmp_path / "t.csv").read_text().splitlines()
    assert rows[0].startswith("species,variant,split,triangles")
    assert [r.split(",")[0] for r in rows[1:]] == ["taro", "user:taro-copy"]
    assert rows[1].split(",")[3] == rows[2].split(",")[3]  # same triangle count


def test_user_errors_are_one_line_exit_2(tmp_path):
    cases = [
        ["plants", "export", "cactus", "--variant", "1", "--out", str(tmp_path / "x.ply")],
        ["plants", "export", "taro", "--out", str(tmp_path / "x.ply")],
        ["plants", "import", str(tmp_path / "missing.ply"), "--name", "m"],
        ["gen-scenes", "--out", str(tmp_path / "s"), "--set", "scenes.rows=zero"],
        ["gen-scenes", "--config", str(tmp_path / "nope.yaml")],
        ["scenes", "show", str(tmp_path / "nope.json")],
    ]
    for args in cases:
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        assert "error:" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "x.ply").exists()


def test_debug_shows_the_traceback(tmp_path):
    r = runner.invoke(app, ["--debug", "plants", "export", "cactus", "--variant", "1", "--out", "x.ply"])
    assert r.exit_code != 0 and r.exception is not None


def test_gen_scenes_and_show(tmp_path):
    out = tmp_path / "scenes"
    r = runner.invoke(app, ["gen-scenes", "--config", str(CONFIGS / "ci.yaml"), "--n", "2", "--seed", "4",
                            "--out", str(out), "--set", "scenes.cols=2", "--set", "scenes.rows=1"])
    assert r.exit_code == 0, r.output
    spec = json.loads((out / "train-0001.json").read_text())
    assert spec["seed"] == 4 and len(spec["pots"]) == 2
    cfg = (out / "resolved_config.yaml").read_text()
    assert "cols: 2" in cfg and "n: 2" in cfg
    png = tmp_path / "scene.png"
    r = runner.invoke(app, ["scenes", "show", str(out / "train-0000.json"), "--out", str(png),
                            "--cache", str(tmp_path / "cache")])
    assert r.exit_code == 0, r.output
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_sheet(tmp_path):
    png = tmp_path / "sheet.png"
    r = runner.invoke(app, ["plants", "sheet", "--species", "G", "--species", "T", "--out", str(png),
                            "--cache", str(tmp_path / "cache"), "--set", "plants.sheet_px=96"])
    assert r.exit_code == 0, r.output
    import cv2

    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 100
    manifest = json.loads((tmp_path / "sheet.png.manifest.json").read_text())
    assert manifest["models"] == ["gazania#0", "taro#0"]


def test_gen_dataset_info_and_show(tmp_path):
    out = tmp_path / "ds"
    r = runner.invoke(app, ["gen-dataset", "--config", str(CONFIGS / "ci.yaml"), "--n", "1", "--out", str(out),
                            "--set", "scenes.rows=1", "--set", "scenes.cols=2", "--workers", "1",
                            "--cache", str(tmp_path / "cache")])
    assert r.exit_code == 0, r.output
    assert (out / "completion.h5").is_file() and (out / "stereo.h5").is_file()
    assert "dataset:" in (out / "resolved_config.yaml").read_text()
    r = runner.invoke(app, ["dataset", "info", str(out / "completion.h5"), "--json"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.output)
    assert info["schema"] == "sempnbv.completion"
    assert sum(s["count"] for s in info["splits"].values()) >= 2
    for kind in ("completion", "stereo"):
        png = tmp_path / f"{kind}.png"
        r = runner.invoke(app, ["dataset", "show", str(out / f"{kind}.h5"), "--index", "0", "--out", str(png)])
        assert r.exit_code == 0, r.output
        assert png.read_bytes()[:4] == b"\x89PNG"
    r = runner.invoke(app, ["dataset", "show", str(out / "stereo.h5"), "--index", "99", "--out", str(png)])
    assert r.exit_code == 2 and "--index 99" in r.output
    r = runner.invoke(app, ["gen-dataset", "--only", "depth", "--out", str(out)])
    assert r.exit_code == 2 and "--only 'depth'" in r.output


def test_os_errors_are_one_line_with_exit_code_2(tmp_path):
    """An --out that is a file, or lies under one: `error: <what> (<path>)`, exit 2, no traceback."""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    cases = [
        (["gen-scenes", "--n", "1", "--out", str(blocker)], "File exists"),
        (["plants", "export", "taro", "--split", "test", "--out", str(blocker / "taro.ply")], "File exists"),
        (["run-nbv", "--planner", "even:27", "--species", "taro", "--seeds", "1", "--out", str(blocker / "run")],
         "Not a directory"),
        (["gen-dataset", "--n", "1", "--set", "scenes.rows=1", "--set", "scenes.cols=1", "--out", str(blocker)],
         "File exists"),
    ]
    for args, what in cases:
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        assert "Traceback" not in r.output and not isinstance(r.exception, OSError), r.output
        line = " ".join(r.output.split())
        assert f"error: {what} ({blocker}" in line, (args, r.output)
    assert blocker.read_text() == "not a folder"
    r = runner.invoke(app, ["--debug", "gen-scenes", "--n", "1", "--out", str(blocker)])
    assert isinstance(r.exception, FileExistsError)


def test_a_full_disk_is_one_line_with_exit_code_2(tmp_path, monkeypatch):
    from sempnbv_cli.cli import scenes

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "s" / "train-0000.json"))

    monkeypatch.setattr(scenes, "write_scenes", full)
    r = runner.invoke(app, ["gen-scenes", "--n", "1", "--out", str(tmp_path / "s")])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert f"error: No space left on device ({tmp_path / 's' / 'train-0000.json'})" in " ".join(r.output.split())


def test_a_folder_without_write_permission_is_one_line(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root may write into any folder; the --out-under-a-file cases cover root")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        r = runner.invoke(app, ["plants", "export", "taro", "--split", "test", "--out", str(locked / "t.ply")])
    finally:
        locked.chmod(0o700)
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "error: Permission denied (" in " ".join(r.output.split())


def test_piped_tables_are_not_cut(tmp_path):
    """CliRunner's stdout is no terminal: the table keeps every species name whole, one row per line."""
    r = runner.invoke(app, ["plants", "list", "--split", "test", "--species", "bigleaf-hydrangea,bog-marshcress",
                            "--no-cache"])
    assert r.exit_code == 0, r.output
    rows = [line for line in r.output.splitlines() if "test" in line]
    assert len(rows) == 2, r.output
    assert "bigleaf-hydrangea" in rows[0] and "bog-marshcress" in rows[1]
    assert "…" not in r.output


def test_gen_dataset_saves_how_it_ran(tmp_path):
    """The run-level fields are dataset config fields: resolved_config.yaml says how the dataset was built."""
    out = tmp_path / "ds"
    r = runner.invoke(app, ["gen-dataset", "--config", str(CONFIGS / "ci.yaml"), "--n", "1", "--out", str(out),
                            "--set", "scenes.rows=1", "--set", "scenes.cols=1", "--workers", "1", "--retries", "0",
                            "--only", "stereo", "--set", "dataset.stereo.pairs_per_scene=1",
                            "--cache", str(tmp_path / "cache")])
    assert r.exit_code == 0, r.output
    cfg = yaml.safe_load((out / "resolved_config.yaml").read_text())
    assert {k: cfg["dataset"][k] for k in ("workers", "executor", "address", "retries", "kinds")} == {
        "workers": 1, "executor": "local", "address": None, "retries": 0, "kinds": ["stereo"]}
    r = runner.invoke(app, ["gen-dataset", "--out", str(out), "--executor", "ray"])
    assert r.exit_code == 2 and "--executor 'ray': dataset.executor = 'ray'" in " ".join(r.output.split())

import json
from pathlib import Path

import numpy as np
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
    r = runner.invoke(app, ["plants", "import", str(out), "--name", "taro-copy", "--library", str(lib)])
    assert r.exit_code == 2 and "already in the library; pass --force" in " ".join(r.output.split())
    r = runner.invoke(app, ["plants", "import", str(out), "--name", "taro-copy", "--library", str(lib), "--force"])
    assert r.exit_code == 0, r.output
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
    config = (out / "resolved_config.yaml").read_text()
    r = runner.invoke(app, ["gen-dataset", "--config", str(CONFIGS / "ci.yaml"), "--n", "1", "--out", str(out),
                            "--set", "dataset.width_px=200", "--workers", "1"])
    assert r.exit_code == 2 and "different config" in r.output, r.output
    assert (out / "resolved_config.yaml").read_text() == config        # the refused run changed nothing


def test_gen_dataset_stereo_real_writes_the_real_pair_and_takes_no_other_flag(tmp_path):
    r = runner.invoke(app, ["gen-dataset", "--kind", "stereo-real", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "stereo_real.h5").is_file() and (tmp_path / "stereo_real.manifest.json").is_file()
    r = runner.invoke(app, ["gen-dataset", "--kind", "stereo-real", "--seed", "3", "--out", str(tmp_path / "b")])
    assert r.exit_code == 2 and "stereo-real" in r.output

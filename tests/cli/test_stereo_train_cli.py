"""`sempnbv train-stereo` and `sempnbv eval-stereo` through the CLI on a tiny synthetic stereo.h5."""

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.config.completion_train import CompletionTrainConfig
from sempnbv_cli.config.stereo import StereoTrainConfig
from sempnbv_cli.io.hdf5 import STEREO, H5Writer

runner = CliRunner()

#: Disparity of the synthetic plane, px.
PLANE_PX = 5


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A fronto-parallel textured plane at PLANE_PX (right(x) = left(x + d)); its middle third is "plant"."""
    import cv2

    rng = np.random.default_rng(0)
    h, w, n = 64, 96, {"train": 4, "test": 2}
    path = tmp_path_factory.mktemp("cli") / "stereo.h5"
    K = np.array([[40.0, 0, w / 2], [0, 40.0, h / 2], [0, 0, 1]])
    with H5Writer(path, STEREO, "synthetic", {"baseline_m": 0.0381, "K": K, "width_px": w, "height_px": h}) as wr:
        for split, m in n.items():
            tex = [cv2.GaussianBlur(rng.uniform(0, 255, (h, w + PLANE_PX, 3)).astype(np.float32), (0, 0), 1.0)
                   for _ in range(m)]
            tex = [np.clip(t * 1.6 - 76, 0, 255).astype(np.uint8) for t in tex]
            semantic = np.zeros((m, h, w), np.uint8)
            semantic[:, :, w // 3: 2 * w // 3] = 2
            wr.append(split, {
                "left": np.stack([t[:, :w] for t in tex]), "right": np.stack([t[:, PLANE_PX:] for t in tex]),
                "disparity": np.full((m, h, w), PLANE_PX, np.float32), "valid": np.ones((m, h, w), bool),
                "semantic": semantic, "scene": np.array([f"{split}{i // 2}" for i in range(m)], dtype="S40"),
                "T_world_cam": np.repeat(np.eye(4)[None], m, axis=0)})
    return path


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "stereo.yaml"
    path.write_text(yaml.safe_dump({"stereo_train": {
        "model": "tiny", "steps": 2, "batch_size": 1, "crop_hw": [32, 64], "val_every": 2, "val_pairs": 2,
        "valid_iters": 2, "train_iters": 2, "threads": 1},
        "sgbm": {"num_disparities": 16}}))
    return path


def test_help_lists_the_stereo_training_commands():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0 and "train-stereo" in res.output and "eval-stereo" in res.output


@pytest.mark.parametrize(("command", "model", "field"), [
    ("train-completion", CompletionTrainConfig, "batch_size"), ("train-stereo", StereoTrainConfig, "batch_size"),
    ("train-stereo", StereoTrainConfig, "init_from")])
def test_training_help_shows_the_config_field(command, model, field):
    """The help of a config flag is the pydantic Field's description with its config key and default."""
    res = runner.invoke(app, [command, "--help"], env={"COLUMNS": "400", "NO_COLOR": "1"})
    assert res.exit_code == 0, res.output
    info = model.model_fields[field]
    section = "completion_train" if model is CompletionTrainConfig else "stereo_train"
    default = "none" if info.default is None else str(info.default)
    assert info.description[1:] in res.output
    assert f"config: {section}.{field}, default {default}" in res.output


@pytest.mark.parametrize("command", ["train-completion", "train-stereo"])
def test_training_flag_value_is_checked_by_the_config(command, tmp_path):
    res = runner.invoke(app, [command, "--data", str(tmp_path / "missing.h5"), "--model", "huge",
                              "--out", str(tmp_path / "run")])
    assert res.exit_code == 2 and "--model" in res.output and "tiny" in res.output
    assert not (tmp_path / "run").exists()


def test_train_then_eval_writes_table2(data, config, tmp_path):
    run = tmp_path / "run"
    res = runner.invoke(app, ["train-stereo", "--data", str(data), "--config", str(config), "--out", str(run),
                              "--set", "stereo_train.seed=3"])
    assert res.exit_code == 0, res.output
    assert "best:" in res.output and (run / "best.pt").is_file() and (run / "history.json").is_file()
    resolved = yaml.safe_load((run / "resolved_config.yaml").read_text())["stereo_train"]
    assert resolved["seed"] == 3 and resolved["steps"] == 2
    # continue the finished run: nothing to do, same outputs
    res = runner.invoke(app, ["train-stereo", "--data", str(data), "--config", str(config), "--out", str(run),
                              "--set", "stereo_train.seed=3", "--resume"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "eval"
    res = runner.invoke(app, ["eval-stereo", "--data", str(data), "--config", str(config), "--out", str(out),
                              "--ckpt", f"tiny · plants={run / 'best.pt'}", "--max-pairs", "2"])
    assert res.exit_code == 0, res.output
    table = json.loads((out / "table2.json").read_text())
    assert list(table["rows"]) == ["SGBM (OpenCV)", "tiny · plants"] and table["pairs"] == 2
    assert table["rows"]["tiny · plants"]["iters"] == 2
    assert table["rows"]["SGBM (OpenCV)"]["all"]["bad_2.0"] < 20        # a textured plane is easy for SGBM
    md = (out / "table2.md").read_text()
    assert "tiny · plants" in md and "Paper: Selective-IGEV trained on Synthetic (ours)" in md
    man = json.loads((out / "manifest.json").read_text())
    assert str(run / "best.pt") in man["inputs"] and str(out / "table2.md") in man["outputs"]
    assert yaml.safe_load((out / "resolved_config.yaml").read_text())["sgbm"]["num_disparities"] == 16
    res = runner.invoke(app, ["eval-stereo", "--data", str(data), "--out", str(tmp_path / "e2"), "--no-sgbm",
                              "--ckpt", str(run / "last.pt"), "--max-pairs", "1", "--config", str(config)])
    assert res.exit_code == 0, res.output
    assert list(json.loads((tmp_path / "e2" / "table2.json").read_text())["rows"]) == ["last"]
    shipped = tmp_path / "stereo_tiny.pt"
    res = runner.invoke(app, ["export-stereo", str(run / "best.pt"), str(shipped)])
    assert res.exit_code == 0 and "exported:" in res.output, res.output
    assert shipped.stat().st_size < 0.6 * (run / "best.pt").stat().st_size      # no optimiser state
    import torch

    from sempnbv_cli.models.stereo.inference import load_stereo_predictor

    full, slim = torch.load(run / "best.pt", weights_only=True), torch.load(shipped, weights_only=True)
    assert "optimizer" in full and "optimizer" not in slim
    assert all(torch.equal(full["model_state"][k], v) for k, v in slim["model_state"].items())
    left = np.zeros((40, 50, 3), np.uint8)
    assert load_stereo_predictor(shipped).predict(left, left).shape == (40, 50)


def test_user_errors_exit_2(data, config, tmp_path):
    cases = [
        ["train-stereo", "--data", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "a")],
        ["train-stereo", "--data", str(data), "--model", "huge", "--out", str(tmp_path / "b")],
        ["train-stereo", "--data", str(data), "--out", str(tmp_path / "c"), "--set", "crop_hw=[30, 64]"],
        ["eval-stereo", "--data", str(data), "--no-sgbm", "--out", str(tmp_path / "d")],
        ["eval-stereo", "--data", str(data), "--ckpt", f"x={tmp_path / 'nope.pt'}", "--out", str(tmp_path / "e"),
         "--config", str(config)],
        ["eval-stereo", "--data", str(data), "--split", "everything", "--out", str(tmp_path / "f")],
    ]
    for args in cases:
        res = runner.invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        assert "error:" in res.output

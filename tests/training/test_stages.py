"""The training stages as Python calls and through the CLI: each writes its run record, a refused run leaves
its folder as it was, and NaN / inf in a schema-valid dataset is a one-line error naming file, field and row."""

import json

import h5py
import numpy as np
import pytest
import torch
import yaml
from synth_completion import write_synthetic
from synth_stereo import write_stereo
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.config import CompletionTrainConfig
from sempnbv_cli.config.sgbm import SGBMConfig
from sempnbv_cli.config.stereo import StereoTrainConfig
from sempnbv_cli.models.completion import COMPLETION_CONFIGS
from sempnbv_cli.models.completion import checkpoint as completion_ckpt
from sempnbv_cli.models.weights import plain
from sempnbv_cli.training.completion import build_model
from sempnbv_cli.training.evaluate import run_eval_completion
from sempnbv_cli.training.export import export_checkpoint
from sempnbv_cli.training.stereo_eval import run_eval_stereo

torch.set_num_threads(1)
runner = CliRunner()


@pytest.fixture(scope="module")
def completion_data(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("stages") / "completion.h5")


@pytest.fixture(scope="module")
def untrained(tmp_path_factory):
    """A checkpoint of an untrained tiny completion model, in the training format."""
    mcfg = COMPLETION_CONFIGS["tiny"]
    path = tmp_path_factory.mktemp("ckpt") / "combined.pt"
    return completion_ckpt.save_checkpoint(path, {
        "model_name": "tiny", "model_config": plain(mcfg), "model_state": build_model(mcfg, 0).state_dict(),
        "epoch": 0, "step": 0, "train_config": {"classes": ["whole", "leaf", "stem", "flower"]}})


def test_stages_called_from_python_write_their_run_record(completion_data, untrained, tmp_path):
    cfg = CompletionTrainConfig(threads=1, seed=2)
    res = run_eval_completion(cfg, completion_data, tmp_path / "eval", untrained, max_pairs=1, baseline=False,
                              figure=False)
    man = json.loads(res.manifest.read_text())
    assert man["stage"] == "completion_eval" and str(untrained) in man["inputs"] and str(res.json) in man["outputs"]
    resolved = yaml.safe_load((tmp_path / "eval" / "resolved_config.yaml").read_text())["completion_train"]
    assert resolved["seed"] == 2 and resolved["device"] == "cpu"       # the run-level fields say how it ran
    stereo = write_stereo(tmp_path / "stereo.h5")
    res = run_eval_stereo(StereoTrainConfig(threads=1), SGBMConfig(), stereo, tmp_path / "seval", max_pairs=1)
    assert json.loads(res.manifest.read_text())["stage"] == "stereo_eval"
    shipped = export_checkpoint("completion", untrained, tmp_path / "ship" / "tiny.pt")
    man = json.loads((tmp_path / "ship" / "tiny.pt.manifest.json").read_text())
    assert man["stage"] == "completion_export" and man["outputs"] == [str(shipped)] and str(untrained) in man["inputs"]


def test_a_refused_evaluation_changes_nothing_in_its_folder(completion_data, untrained, tmp_path):
    out = tmp_path / "eval"
    r = runner.invoke(app, ["eval-completion", "--data", str(completion_data), "--ckpt", str(untrained),
                            "--max-pairs", "1", "--no-baseline", "--no-figure", "--out", str(out)])
    assert r.exit_code == 0, r.output
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    r = runner.invoke(app, ["eval-completion", "--data", str(completion_data), "--ckpt", str(junk),
                            "--set", "completion_train.seed=9", "--out", str(out)])
    assert r.exit_code == 2 and "junk.pt: not a PyTorch checkpoint" in r.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def _poison(path, field, row=0, value=np.nan):
    """Set one value of `field` in row `row` of every non-empty split to NaN / inf, in place."""
    with h5py.File(path, "r+") as f:
        for split in ("train", "val", "test"):
            if field in f[split]:
                d = f[split][field]
                item = d[row]
                item.reshape(-1)[7] = value
                d[row] = item
    return path


def _one_line_error(r, *parts):
    assert r.exit_code == 2, r.output
    errors = [ln for ln in r.output.splitlines() if ln.startswith("error:")]    # beside a progress bar
    assert len(errors) == 1 and "Traceback" not in r.output, r.output
    for p in parts:
        assert p in errors[0], (p, r.output)


def test_non_finite_completion_values_are_one_line_errors(untrained, tmp_path):
    data = _poison(write_synthetic(tmp_path / "completion.h5"), "complete")
    r = runner.invoke(app, ["dataset", "info", str(data), "--json"])
    _one_line_error(r, "completion.h5", "complete row 0", "non-finite")
    r = runner.invoke(app, ["dataset", "show", str(data), "--index", "0", "--out", str(tmp_path / "s.png")])
    _one_line_error(r, "completion.h5", "train/complete row 0")
    r = runner.invoke(app, ["train-completion", "--data", str(data), "--out", str(tmp_path / "run"),
                            "--set", "completion_train.epochs=1", "--set", "completion_train.chamfer_subsample=1024"])
    _one_line_error(r, "completion.h5", "train/complete row 0")
    r = runner.invoke(app, ["eval-completion", "--data", str(data), "--ckpt", str(untrained), "--no-figure",
                            "--out", str(tmp_path / "eval")])
    _one_line_error(r, "completion.h5", "test/complete row 0")
    assert not (tmp_path / "eval").exists()


def test_non_finite_stereo_values_are_one_line_errors(tmp_path):
    data = _poison(write_stereo(tmp_path / "stereo.h5"), "disparity", value=np.inf)
    r = runner.invoke(app, ["dataset", "info", str(data), "--json"])
    _one_line_error(r, "stereo.h5", "train/disparity row 0", "non-finite")
    r = runner.invoke(app, ["dataset", "show", str(data), "--index", "0", "--out", str(tmp_path / "s.png")])
    _one_line_error(r, "stereo.h5", "train/disparity row 0")
    r = runner.invoke(app, ["train-stereo", "--data", str(data), "--out", str(tmp_path / "run"),
                            "--set", "stereo_train.steps=1", "--set", "stereo_train.batch_size=4",
                            "--set", "stereo_train.crop_hw=[32,64]", "--set", "stereo_train.val_pairs=0"])
    _one_line_error(r, "stereo.h5", "train/disparity row 0")
    r = runner.invoke(app, ["eval-stereo", "--data", str(data), "--out", str(tmp_path / "eval")])
    _one_line_error(r, "stereo.h5", "test/disparity row 0")


def test_dataset_info_json_has_no_bare_nan(tmp_path):
    data = _poison(write_synthetic(tmp_path / "completion.h5"), "partial", row=1)   # a row info does not read
    r = runner.invoke(app, ["dataset", "info", str(data), "--json"])
    assert r.exit_code == 0, r.output

    def refuse(token):
        raise AssertionError(f"bare {token} in the JSON")

    assert json.loads(r.output, parse_constant=refuse)["schema"] == "sempnbv.completion"

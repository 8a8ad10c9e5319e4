"""Table-I evaluation (combined, individual, trivial baseline, paper) and the CLI commands."""

import json

import numpy as np
import pytest
import torch
from synth_completion import write_synthetic
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.datasets.torch_completion import CompletionH5Dataset
from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry import chamfer_l1
from sempnbv_cli.models.completion.checkpoint import load_checkpoint, save_checkpoint
from sempnbv_cli.models.weights import plain
from sempnbv_cli.training.completion import build_model
from sempnbv_cli.training.evaluate import (
    PAPER_TABLE_I,
    evaluate_completion,
    pair_metrics,
    table_markdown,
    write_table,
)

torch.set_num_threads(1)
runner = CliRunner()


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("eval") / "completion.h5")


def _untrained(path, classes=("whole", "stem", "leaf", "flower"), seed=0):
    """A checkpoint of an untrained tiny model, in the training format (enough for evaluation)."""
    from sempnbv_cli.models.completion import COMPLETION_CONFIGS

    mcfg = COMPLETION_CONFIGS["tiny"]
    net = build_model(mcfg, seed)
    return save_checkpoint(path, {"model_name": "tiny", "model_config": plain(mcfg), "model_state": net.state_dict(),
                                  "epoch": 0, "step": 0, "train_config": {"classes": list(classes)}})


def test_table_has_every_present_class_the_baseline_and_the_paper(data, tmp_path):
    comb = _untrained(tmp_path / "combined.pt")
    leaf = _untrained(tmp_path / "leaf.pt", ("leaf",), seed=1)
    res = evaluate_completion(data, comb, {"leaf": leaf}, split="test", max_pairs=1)
    assert res["classes"] == ["whole", "leaf", "stem", "flower"]
    rows = res["rows"]
    assert set(rows) == {"combined", "individual", "baseline", "input"}
    assert set(rows["combined"]) == {"whole", "leaf", "stem", "flower", "overall"}
    assert set(rows["individual"]) == {"leaf"}                   # only the classes with a model
    for r in (rows["combined"], rows["baseline"]):
        for c in ("whole", "leaf", "stem", "flower"):
            assert r[c]["n"] == 1 and 0.0 <= r[c]["f_score"] <= 1.0 and r[c]["cd_l1"] > 0 and r[c]["cd_l2"] > 0
        assert r["overall"]["cd_l1"] == pytest.approx(np.mean([r[c]["cd_l1"] for c in res["classes"]]))
    assert res["paper"]["combined"]["whole"] == {"f_score": 0.965, "cd_l1": 2.568, "cd_l2": 0.041}
    assert res["paper"]["individual"]["flower"]["cd_l1"] == PAPER_TABLE_I["individual"]["flower"][1]
    # the baseline covers the visible side: far better precision than an untrained model
    assert rows["baseline"]["whole"]["cd_l1"] < rows["combined"]["whole"]["cd_l1"]
    js, md = write_table(res, tmp_path / "eval")
    assert json.loads(js.read_text())["rows"]["baseline"]["stem"]["n"] == 1
    text = md.read_text()
    for needle in ("| Ours | Whole |", "| Ours | Flower |", "| Trivial baseline | Leaf |", "| Paper (Table I) | Whole "
                   "|  | 0.965 | 2.568 | 0.041 | 0.964 | 2.632 | 0.042 |", "Overall"):
        assert needle in text, needle
    line = next(x for x in text.splitlines() if x.startswith("| Ours | Whole"))
    assert line.count("—") == 3                                  # no individual whole model
    whole = rows["baseline"]["whole"]
    assert whole["cd_l1"] == pytest.approx((whole["accuracy_mm"] + whole["completeness_mm"]) / 2)
    assert (f"| Trivial baseline | Whole | {whole['accuracy_mm']:.3f} | {whole['completeness_mm']:.3f} | "
            f"{whole['cd_l1']:.3f} |") in text
    # input alone: partial 0 as stored; the baseline keeps those points and adds more, so it is no less complete
    ds = CompletionH5Dataset(data, "test", train=False, max_pairs=None)
    first = res["per_pair"]["input"][0]
    k = ds.rows.index(first["row"])
    assert first["cd_l1"] == pytest.approx(pair_metrics(ds.raw_partial(k), ds.read(k)[0])["cd_l1"], rel=1e-9)
    for b, i in zip(res["per_pair"]["baseline"], res["per_pair"]["input"]):
        assert b["row"] == i["row"] and b["completeness_mm"] <= i["completeness_mm"] + 1e-9
    assert "| Input alone | Whole |" in text
    layout = res["checkpoints"]["combined"]
    assert layout["rebuilt_points"] + layout["input_points"] == 16384            # what the dense output holds
    assert f"{layout['rebuilt_points']:,} rebuilt points" in text


def test_pair_metrics_scale_and_errors(data, tmp_path):
    gt = np.random.default_rng(0).uniform(-0.05, 0.05, (4096, 3))
    m = pair_metrics(gt + [0.002, 0, 0], gt)
    assert m["f_score"] == 1.0 and m["cd_l1"] == pytest.approx(2.0, rel=0.05)
    # half the GT only: every predicted point lies on GT (accuracy 0), the other half is missing
    half = pair_metrics(gt[gt[:, 0] < 0], gt)
    assert half["accuracy_mm"] == 0.0 and half["completeness_mm"] > 5.0
    assert half["cd_l1"] == pytest.approx((half["accuracy_mm"] + half["completeness_mm"]) / 2)
    assert half["cd_l1"] == pytest.approx(chamfer_l1(gt[gt[:, 0] < 0], gt, ignore_zeros=True), rel=1e-12)
    with pytest.raises(InputError, match="--ckpt"):
        evaluate_completion(data)
    with pytest.raises(InputError, match="class must be"):
        evaluate_completion(data, individual={"root": tmp_path / "x.pt"})
    with pytest.raises(InputError, match="not found"):
        evaluate_completion(data, tmp_path / "missing.pt")
    only = write_synthetic(tmp_path / "no_test.h5", {"train": ("whole",), "val": (), "test": ()})
    with pytest.raises(InputError, match="no pairs"):
        evaluate_completion(only, _untrained(tmp_path / "c.pt"))


def test_table_markdown_without_a_combined_model():
    res = {"split": "test", "data": "d.h5", "classes": ["stem"], "units": "u",
           "rows": {"individual": {"stem": {"f_score": 0.5, "cd_l1": 3.0, "cd_l2": 0.1, "n": 2}}},
           "paper": {k: {c: dict(zip(("f_score", "cd_l1", "cd_l2"), v)) for c, v in t.items()}
                     for k, t in PAPER_TABLE_I.items()}}
    text = table_markdown(res)
    assert "| Ours | Stem | 2 | — | — | — | 0.500 | 3.000 | 0.100 |" in text
    assert "| Trivial baseline |" not in text and "| Overall |" not in text
    assert "halves of CD-l1" not in text                           # rows written without the directed terms


def test_cli_train_then_eval(data, tmp_path):
    out = tmp_path / "run"
    r = runner.invoke(app, ["train-completion", "--data", str(data), "--model", "tiny", "--out", str(out),
                            "--epochs", "1", "--batch-size", "4", "--threads", "1",
                            "--set", "completion_train.chamfer_subsample=1024", "--classes", "leaf",
                            "--classes", "whole"])
    assert r.exit_code == 0, r.output
    assert "best:" in r.output and (out / "best.pt").is_file() and (out / "manifest.json").is_file()
    ck = load_checkpoint(out / "best.pt")
    assert ck["train_config"]["classes"] == ["leaf", "whole"] and ck["step"] == 1    # 2 train pairs, batch 4
    r = runner.invoke(app, ["eval-completion", "--data", str(data), "--ckpt", str(out / "best.pt"),
                            "--max-pairs", "1", "--no-baseline"])
    assert r.exit_code == 0, r.output
    res = json.loads((out / "eval" / "table1.json").read_text())
    assert set(res["rows"]) == {"combined"} and (out / "eval" / "table1.md").is_file()
    assert (out / "eval" / "manifest.json").is_file() and (out / "eval" / "resolved_config.yaml").is_file()
    from sempnbv_cli.training.figures import pick_pairs

    assert pick_pairs(data, "test") and (out / "eval" / "predictions.png").is_file() and "figure:" in r.output
    # --individual PATH takes the class from a single-class run
    single = tmp_path / "single.pt"
    _untrained(single, ("stem",))
    r = runner.invoke(app, ["eval-completion", "--data", str(data), "--individual", str(single), "--max-pairs",
                            "1", "--no-baseline", "--out", str(tmp_path / "ind")])
    assert r.exit_code == 0, r.output
    assert set(json.loads((tmp_path / "ind" / "table1.json").read_text())["rows"]["individual"]) == {"stem"}
    # user errors: one line, exit code 2
    r = runner.invoke(app, ["train-completion", "--data", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "dataset file not found" in r.output
    r = runner.invoke(app, ["train-completion", "--data", str(data), "--classes", "root"])
    assert r.exit_code == 2 and "completion_train.classes" in r.output and "'root'" in r.output
    r = runner.invoke(app, ["eval-completion", "--data", str(data), "--individual", str(out / "best.pt")])
    assert r.exit_code == 2 and "CLASS=PATH" in r.output
    r = runner.invoke(app, ["eval-completion", "--data", str(data), "--ckpt", str(tmp_path / "nope.pt")])
    assert r.exit_code == 2 and "checkpoint not found" in r.output


def test_figure_pairs_are_the_first_whole_pair_of_each_species(data):
    import h5py

    from sempnbv_cli.training.figures import pick_pairs

    with h5py.File(data) as f:
        cls = [c.decode() for c in f["test"]["class"][:]]
        sp = [c.decode() for c in f["test"]["species"][:]]
    expected = {}
    for row in range(len(cls)):
        if cls[row] == "whole":
            expected.setdefault(sp[row], row)
    assert pick_pairs(data, "test") == list(expected.items())

"""Completion training: run folder, resume equivalence, checkpoint format and errors, schedules."""

import json
import math
import pickle

import numpy as np
import pytest
import torch
import yaml
from synth_completion import write_synthetic

from sempnbv_cli.config import CompletionTrainConfig, load_stage_config
from sempnbv_cli.errors import ConfigError, InputError
from sempnbv_cli.io.hdf5 import STEREO, H5Writer
from sempnbv_cli.models.completion.checkpoint import (
    FORMAT,
    extract_state_dict,
    load_checkpoint,
    load_weights,
    model_config_from_plain,
)
from sempnbv_cli.models.weights import torch_load
from sempnbv_cli.training.common import derive_seed
from sempnbv_cli.training.completion import build_model, train_completion
from sempnbv_cli.training.schedules import lr_factor, param_groups

torch.set_num_threads(1)

#: 4 train pairs at batch 2: 2 steps per epoch; Chamfer of the loss on 1,024 points for speed.
FAST = {"batch_size": 2, "chamfer_subsample": 1024, "threads": 1, "seed": 1}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("train") / "completion.h5")


@pytest.fixture(scope="module")
def one_epoch(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("run1")
    cfg = CompletionTrainConfig(epochs=1, **FAST)
    return out, train_completion(cfg, data, out)


def test_one_epoch_writes_checkpoints_history_and_manifest(one_epoch, data):
    out, res = one_epoch
    for name in ("best.pt", "last.pt", "history.json", "resolved_config.yaml", "manifest.json"):
        assert (out / name).is_file(), name
    assert res.epochs_done == 1 and res.steps == 2 and res.best_metric == "val_cd_l1"
    assert res.best_epoch == 1 and math.isfinite(res.best_value) and res.best_value > 0
    ck = load_checkpoint(out / "last.pt")           # weights_only=True inside
    assert ck["format"] == FORMAT and ck["model_name"] == "tiny" and ck["epoch"] == 1 and ck["step"] == 2
    for key in ("model_state", "optimizer", "scheduler", "train_config", "rng", "metrics", "best", "history",
                "package_version"):
        assert key in ck, key
    assert ck["metrics"]["val_cd_l1"] == pytest.approx(res.best_value)
    assert {"train_total", "train_dense", "train_coarse", "train_denoise", "lr"} <= set(ck["metrics"])
    mcfg = model_config_from_plain(ck["model_config"])
    from sempnbv_cli.models.completion import COMPLETION_CONFIGS

    assert mcfg == COMPLETION_CONFIGS["tiny"]
    # the resolved config can be passed back as --config
    resolved = yaml.safe_load((out / "resolved_config.yaml").read_text())
    assert resolved["completion_train"]["chamfer_subsample"] == 1024
    again = load_stage_config(CompletionTrainConfig, "completion_train", out / "resolved_config.yaml")
    assert again == CompletionTrainConfig(epochs=1, **FAST)
    man = json.loads((out / "manifest.json").read_text())
    assert str(data) in man["inputs"] and man["steps"] == 2 and man["train_pairs"] == 4 and man["val_pairs"] == 2
    assert json.loads((out / "history.json").read_text())[0]["epoch"] == 1


def test_resume_gives_the_same_parameters_as_an_uninterrupted_run(one_epoch, data, tmp_path):
    cfg = CompletionTrainConfig(epochs=2, val_every=2, **FAST)
    straight = train_completion(cfg, data, tmp_path / "straight")
    part = train_completion(cfg, data, tmp_path / "resumed", stop_after=1)
    assert part.epochs_done == 1 and part.steps == 2
    resumed = train_completion(cfg, data, tmp_path / "resumed", resume=True)
    assert resumed.epochs_done == 2 and resumed.steps == straight.steps == 4
    a, b = load_checkpoint(straight.last), load_checkpoint(resumed.last)
    for k, v in a["model_state"].items():
        assert torch.equal(v, b["model_state"][k]), k
    for s, t in zip(a["optimizer"]["state"].values(), b["optimizer"]["state"].values()):
        assert torch.equal(s["exp_avg_sq"], t["exp_avg_sq"])
    assert a["scheduler"]["last_epoch"] == b["scheduler"]["last_epoch"] == 4
    assert a["metrics"]["val_cd_l1"] == b["metrics"]["val_cd_l1"]
    assert torch.get_num_threads() == 1


def test_rerun_and_resume_errors(one_epoch, data, tmp_path):
    out, _ = one_epoch
    with pytest.raises(InputError, match="--resume"):
        train_completion(CompletionTrainConfig(epochs=1, **FAST), data, out)
    with pytest.raises(ConfigError, match="lr"):
        train_completion(CompletionTrainConfig(epochs=2, **(FAST | {"lr": 1e-3})), data, out, resume=True)
    from sempnbv_cli.models.completion import COMPLETION_CONFIGS

    other = COMPLETION_CONFIGS["tiny"].replace(input_points=4096)
    with pytest.raises(ConfigError, match="'tiny' model differs from this version's in input_points"):
        train_completion(CompletionTrainConfig(epochs=2, **FAST), data, out, resume=True, model_config=other)
    with pytest.raises(InputError, match="nothing to resume"):
        train_completion(CompletionTrainConfig(epochs=1, **FAST), data, tmp_path / "new", resume=True)
    done = train_completion(CompletionTrainConfig(epochs=1, **FAST), data, out, resume=True)
    assert done.epochs_done == 1 and done.steps == 2            # already finished: nothing more to do


def test_wrong_schema_empty_classes_and_device(data, tmp_path):
    st = tmp_path / "stereo.h5"
    with H5Writer(st, STEREO, "x") as w:
        w.append("train", {"left": np.zeros((1, 4, 4, 3), np.uint8)})
    with pytest.raises(InputError, match="expected sempnbv.completion"):
        train_completion(CompletionTrainConfig(epochs=1, **FAST), st, tmp_path / "a")
    only = write_synthetic(tmp_path / "whole.h5", {"train": ("whole",), "val": (), "test": ()})
    with pytest.raises(InputError, match="no pairs of class"):
        train_completion(CompletionTrainConfig(epochs=1, classes=("flower",), **FAST), only, tmp_path / "b")
    with pytest.raises(InputError, match="device"):
        train_completion(CompletionTrainConfig(epochs=1, device="tpu", **FAST), only, tmp_path / "c")


def test_checkpoint_errors_missing_corrupt_unsafe_and_wrong_content(one_epoch, tmp_path):
    out, _ = one_epoch
    with pytest.raises(InputError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"this is not a checkpoint" * 10)
    with pytest.raises(InputError, match="junk.pt: not a PyTorch checkpoint"):
        load_checkpoint(junk)
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes((out / "last.pt").read_bytes()[:5000])
    with pytest.raises(InputError, match="not a readable checkpoint"):
        load_checkpoint(trunc)
    unsafe = tmp_path / "unsafe.pt"
    torch.save({"format": FORMAT, "obj": _Opaque()}, unsafe)
    with pytest.raises(InputError, match="weights_only"):
        load_checkpoint(unsafe)
    wrong = tmp_path / "wrong.pt"
    torch.save({"weights": torch.zeros(3)}, wrong)
    with pytest.raises(InputError, match="not a sempnbv completion checkpoint"):
        load_checkpoint(wrong)
    torch.save([1, 2], wrong)
    with pytest.raises(InputError, match="expected a dict"):
        load_checkpoint(wrong)
    torch.save({"format": FORMAT, "format_version": 1, "model_name": "tiny"}, wrong)
    with pytest.raises(InputError, match="lacks model_config, model_state"):
        load_checkpoint(wrong)
    official = tmp_path / "official.pth"
    torch.save({"base_model": {"module.w": torch.zeros(2)}, "epoch": 3}, official)
    with pytest.raises(InputError, match="official AdaPoinTr"):
        load_checkpoint(official)
    with pytest.raises(InputError, match="unknown field"):
        model_config_from_plain({"num_query": 128, "bogus": 1})
    with pytest.raises(InputError, match="no model state dict"):
        extract_state_dict({"epoch": 3})


class _Opaque:
    """A Python object weights_only loading must refuse."""


def test_official_layout_loads_with_module_prefix_and_reports_mismatches(one_epoch, data, tmp_path):
    out, _ = one_epoch
    net = build_model(model_config_from_plain(load_checkpoint(out / "last.pt")["model_config"]), seed=9)
    official = tmp_path / "AdaPoinTr_official.pth"
    torch.save({"base_model": {f"module.{k}": v for k, v in net.state_dict().items()}, "epoch": 353,
                "metrics": {"CDL1": 6.5}, "best_metrics": {"CDL1": 6.5}}, official)
    sd = extract_state_dict(torch_load(official))
    assert set(sd) == set(net.state_dict())
    other = build_model(model_config_from_plain(load_checkpoint(out / "last.pt")["model_config"]), seed=10)
    load_weights(other, sd)
    for k, v in net.state_dict().items():
        assert torch.equal(v, other.state_dict()[k])
    # an upstream Conv1d kernel (O, I, 1) for one of our Linear weights (O, I) is squeezed
    name = next(k for k, v in sd.items() if v.ndim == 2)
    sd_conv = dict(sd)
    sd_conv[name] = sd[name][..., None]
    load_weights(other, sd_conv)
    bad = dict(sd)
    bad.pop(name)
    bad["extra.weight"] = torch.zeros(1)
    bad[next(k for k, v in sd.items() if v.ndim == 1)] = torch.zeros(7777)
    with pytest.raises(InputError, match="1 missing.*1 unexpected.*1 shape mismatch"):
        load_weights(other, bad, "official.pth")
    torch.save({"base_model": bad}, tmp_path / "bad.pth")
    with pytest.raises(InputError, match="do not fit"):
        train_completion(CompletionTrainConfig(epochs=1, init_from=str(tmp_path / "bad.pth"), **FAST), data,
                         tmp_path / "init_bad")
    # a refused init-from leaves nothing behind: no resolved_config.yaml of a run that never started
    assert not (tmp_path / "init_bad").exists() or not any((tmp_path / "init_bad").iterdir())


def test_schedules_and_weight_decay_groups():
    assert lr_factor("pointr", 0, 10, 600) == 1.0
    assert lr_factor("pointr", 9, 10, 600) == 1.0                       # per epoch, not per step
    assert lr_factor("pointr", 210, 10, 600) == pytest.approx(0.9)      # epoch 21
    assert lr_factor("pointr", 6000, 10, 600) == pytest.approx(0.9 ** (600 / 21))
    assert lr_factor("pointr", 10 ** 6, 10, 600) == 0.02
    assert lr_factor("cosine", 0, 10, 5, warmup_epochs=1) == pytest.approx(0.1)
    assert lr_factor("cosine", 9, 10, 5, warmup_epochs=1) == pytest.approx(1.0)
    assert lr_factor("cosine", 10, 10, 5, warmup_epochs=1) == pytest.approx(1.0)
    assert lr_factor("cosine", 30, 10, 5, warmup_epochs=1, min_lr_ratio=0.0) == pytest.approx(0.5)
    assert lr_factor("cosine", 50, 10, 5, warmup_epochs=1, min_lr_ratio=0.02) == pytest.approx(0.02)
    assert lr_factor("constant", 40, 10, 5, warmup_epochs=1) == 1.0
    net = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.LayerNorm(4), torch.nn.Linear(4, 2))
    decay, no_decay = param_groups(net, 5e-4)
    assert decay["weight_decay"] == 5e-4 and no_decay["weight_decay"] == 0.0
    assert {id(p) for p in decay["params"]} == {id(net[0].weight), id(net[2].weight)}
    assert len(no_decay["params"]) == 4                                  # 2 biases + LayerNorm weight and bias
    with pytest.raises(ConfigError):
        load_stage_config(CompletionTrainConfig, "completion_train", None, ["completion_train.bogus=1"])
    with pytest.raises(ConfigError, match="duplicates"):
        load_stage_config(CompletionTrainConfig, "completion_train", None, ["classes=[leaf, leaf]"])
    assert pickle.loads(pickle.dumps(CompletionTrainConfig())) == CompletionTrainConfig()


def test_checkpoint_batchnorm_statistics_match_the_saved_weights(one_epoch, data):
    """The head BatchNorm is re-estimated before saving: its running mean/var equal the batch statistics of
    the (training-mode) head features on the calibration pairs under the saved weights."""
    from torch.utils.data import DataLoader

    from sempnbv_cli.datasets.torch_completion import CompletionH5Dataset

    out, _ = one_epoch
    ck = load_checkpoint(out / "last.pt")
    model = build_model(model_config_from_plain(ck["model_config"]), 0)
    load_weights(model, ck["model_state"])
    bn = model.increase_dim[1]
    feats = []
    hook = model.increase_dim[0].register_forward_hook(lambda m, i, o: feats.append(o.detach()))
    model.train()
    cfg = CompletionTrainConfig(epochs=1, **FAST)
    ds = CompletionH5Dataset(data, "train", cfg.classes, train=False, seed=cfg.seed)
    gen = torch.Generator().manual_seed(derive_seed(cfg.seed, 4, 0))
    with torch.no_grad():
        for b in DataLoader(ds, batch_size=cfg.batch_size, shuffle=False):
            model(b["partial"], generator=gen)
    hook.remove()
    # per-channel statistics over (batch, position), then averaged over the calibration batches (momentum None)
    means = torch.stack([f.mean(dim=(0, 2)) for f in feats])
    assert torch.allclose(ck["model_state"]["increase_dim.1.running_mean"], means.mean(0), rtol=1e-3, atol=1e-9)
    assert bn.momentum is not None

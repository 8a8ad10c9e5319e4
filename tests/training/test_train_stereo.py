"""Stereo training: data pipeline, loss, run folder, resume equivalence, fine-tuning, checkpoint errors,
overfitting, and the Table II evaluation."""

import json
import math

import numpy as np
import pytest
import torch
import yaml
from synth_stereo import BACKGROUND_PX, FOREGROUND_PX, micro_config, write_stereo

from sempnbv_cli.config import load_stage_config
from sempnbv_cli.config.stereo import StereoTrainConfig
from sempnbv_cli.datasets.torch_stereo import (
    StereoAugment,
    StereoH5Dataset,
    apply_photometric,
    holdout_rows,
)
from sempnbv_cli.errors import ConfigError, InputError
from sempnbv_cli.models.stereo.checkpoint import (
    FORMAT,
    extract_state_dict,
    load_checkpoint,
    model_config_from_plain,
)
from sempnbv_cli.models.stereo.igev import StereoOutput
from sempnbv_cli.models.stereo.inference import load_stereo_predictor
from sempnbv_cli.training.stereo import StepBatches, loss_weights, sequence_loss, train_stereo
from sempnbv_cli.training.stereo_eval import PAPER_TABLE_II, SGBM_LABEL, evaluate_stereo, write_table

torch.set_num_threads(1)

#: 4 steps of batch 2 on 32 × 96 crops, validation at steps 2 and 4 on the 2 held-out pairs.
FAST = {"steps": 4, "batch_size": 2, "crop_hw": (32, 96), "val_every": 2, "val_pairs": 2, "save_every": 1,
        "threads": 1, "seed": 1}
#: No photometric jitter: the network sees the data as written.
PLAIN = {"brightness": 0.0, "contrast": 0.0, "saturation": (1.0, 1.0), "gamma": (1.0, 1.0), "asymmetric_prob": 0.0}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_stereo(tmp_path_factory.mktemp("stereo") / "stereo.h5")


@pytest.fixture(scope="module")
def one_run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("run1")
    return out, train_stereo(StereoTrainConfig(**FAST), data, out, model_config=micro_config())


def test_run_writes_checkpoints_history_and_manifest(one_run, data):
    out, res = one_run
    for name in ("best.pt", "last.pt", "history.json", "resolved_config.yaml", "manifest.json"):
        assert (out / name).is_file(), name
    assert res.steps == 4 and res.best_metric == "val_epe_px" and res.best_step in (2, 4)
    ck = load_checkpoint(out / "last.pt")                         # weights_only=True inside
    assert ck["format"] == FORMAT and ck["step"] == 4 and ck["model_name"] == "tiny"
    assert model_config_from_plain(ck["model_config"]) == micro_config()
    assert [h["step"] for h in ck["history"]] == [2, 4]
    assert {"val_epe_px", "val_bad_0.5", "val_bad_2.0", "train_loss", "train_epe_px", "lr"} <= set(ck["metrics"])
    assert ck["best"]["value"] == min(h["val_epe_px"] for h in ck["history"])
    assert load_checkpoint(out / "best.pt")["step"] == res.best_step
    again = load_stage_config(StereoTrainConfig, "stereo_train", out / "resolved_config.yaml")
    assert again == StereoTrainConfig(**FAST)
    man = json.loads((out / "manifest.json").read_text())
    # 2 scenes of 2 train pairs: one scene held out for validation
    assert str(data) in man["inputs"] and man["train_pairs"] == 2 and man["val_pairs"] == 2 and man["steps"] == 4
    assert json.loads((out / "history.json").read_text())[-1]["step"] == 4


def test_resume_gives_the_same_parameters_as_an_uninterrupted_run(data, tmp_path):
    cfg = StereoTrainConfig(**FAST)
    straight = train_stereo(cfg, data, tmp_path / "straight", model_config=micro_config())
    part = train_stereo(cfg, data, tmp_path / "resumed", stop_after=3, model_config=micro_config())
    assert part.steps == 3 and load_checkpoint(part.last)["step"] == 3
    resumed = train_stereo(cfg, data, tmp_path / "resumed", resume=True, model_config=micro_config())
    assert resumed.steps == straight.steps == 4
    a, b = load_checkpoint(straight.last), load_checkpoint(resumed.last)
    for k, v in a["model_state"].items():
        assert torch.equal(v, b["model_state"][k]), k
    for s, t in zip(a["optimizer"]["state"].values(), b["optimizer"]["state"].values()):
        assert torch.equal(s["exp_avg_sq"], t["exp_avg_sq"])
    assert a["scheduler"]["last_epoch"] == b["scheduler"]["last_epoch"] == 4
    for ha, hb in zip(a["history"], b["history"]):
        assert {k: v for k, v in ha.items() if k != "s_per_step"} == {k: v for k, v in hb.items() if k != "s_per_step"}
    assert torch.get_num_threads() == 1


def test_rerun_and_resume_errors(one_run, data, tmp_path):
    out, _ = one_run
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(InputError, match="--resume"):
        train_stereo(StereoTrainConfig(**FAST), data, out)
    with pytest.raises(ConfigError, match="lr"):
        train_stereo(StereoTrainConfig(**(FAST | {"lr": 1e-3})), data, out, resume=True)
    with pytest.raises(InputError, match="nothing to resume"):
        train_stereo(StereoTrainConfig(**FAST), data, tmp_path / "new", resume=True)
    # the run is of the micro model: resuming it as this version's `tiny` would quietly finish another model
    with pytest.raises(ConfigError, match="model differs from this version's in"):
        train_stereo(StereoTrainConfig(**FAST), data, out, resume=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before      # refused runs change nothing
    done = train_stereo(StereoTrainConfig(**FAST), data, out, resume=True, model_config=micro_config())
    assert done.steps == 4                                              # finished: nothing more to do
    with pytest.raises(InputError, match="does not fit"):
        train_stereo(StereoTrainConfig(**(FAST | {"crop_hw": (96, 96)})), data, tmp_path / "big",
                     model_config=micro_config())
    with pytest.raises(InputError, match="device"):
        train_stereo(StereoTrainConfig(**FAST, device="tpu"), data, tmp_path / "dev")
    with pytest.raises(ValueError, match="multiples of 32"):
        StereoTrainConfig(crop_hw=(100, 96))


def test_init_from_starts_from_the_given_weights_and_refuses_another_layout(one_run, data, tmp_path):
    out, _ = one_run
    res = train_stereo(StereoTrainConfig(**FAST, init_from=str(out / "best.pt")), data, tmp_path / "ft",
                       stop_after=0, model_config=micro_config())
    src, dst = load_checkpoint(out / "best.pt"), load_checkpoint(res.last)
    assert dst["step"] == 0 and dst["init_from"] == str(out / "best.pt")
    for k, v in src["model_state"].items():
        assert torch.equal(v, dst["model_state"][k]), k
    assert str(out / "best.pt") in json.loads((tmp_path / "ft" / "manifest.json").read_text())["inputs"]
    # the `module.` prefix of DataParallel checkpoints is stripped
    prefixed = {f"module.{k}": v for k, v in src["model_state"].items()}
    assert set(extract_state_dict(prefixed)) == set(src["model_state"])
    with pytest.raises(InputError, match="do not fit"):
        train_stereo(StereoTrainConfig(**FAST, init_from=str(out / "best.pt")), data, tmp_path / "bad", stop_after=0)
    # a refused init-from leaves nothing behind: no resolved_config.yaml of a run that never started
    assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").iterdir())


class _Opaque:
    """A Python object weights_only loading must refuse."""


def test_checkpoint_errors_missing_corrupt_unsafe_and_wrong_content(one_run, tmp_path):
    out, _ = one_run
    with pytest.raises(InputError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"this is not a checkpoint" * 10)
    with pytest.raises(InputError, match="junk.pt: not a PyTorch checkpoint"):
        load_checkpoint(junk)
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes((out / "last.pt").read_bytes()[:4000])
    with pytest.raises(InputError, match="not a readable checkpoint"):
        load_checkpoint(trunc)
    unsafe = tmp_path / "unsafe.pt"
    torch.save({"format": FORMAT, "obj": _Opaque()}, unsafe)
    with pytest.raises(InputError, match="weights_only"):
        load_checkpoint(unsafe)
    wrong = tmp_path / "wrong.pt"
    torch.save({"weights": torch.zeros(3)}, wrong)
    with pytest.raises(InputError, match="not a sempnbv stereo checkpoint"):
        load_checkpoint(wrong)
    torch.save({"format": "sempnbv.completion_checkpoint"}, wrong)
    with pytest.raises(InputError, match="completion checkpoint"):
        load_checkpoint(wrong)
    torch.save([1, 2], wrong)
    with pytest.raises(InputError, match="expected a dict"):
        load_checkpoint(wrong)
    torch.save({"format": FORMAT, "format_version": 1, "model_name": "tiny"}, wrong)
    with pytest.raises(InputError, match="lacks model_config, model_state"):
        load_checkpoint(wrong)
    torch.save({"format": FORMAT, "format_version": 99}, wrong)
    with pytest.raises(InputError, match="format_version 99"):
        load_stereo_predictor(wrong)
    with pytest.raises(InputError, match="unknown field"):
        model_config_from_plain({"max_disp": 96, "bogus": 1})
    with pytest.raises(InputError, match="invalid model_config"):
        model_config_from_plain({"max_disp": 100})
    with pytest.raises(InputError, match="no model state dict"):
        extract_state_dict({"epoch": 3})


def test_training_crops_are_one_window_and_deterministic(data):
    aug = StereoAugment(**{k: v for k, v in PLAIN.items()})
    ds = StereoH5Dataset(data, "train", train=True, crop_hw=(32, 96), augment=aug, seed=3)
    raw = ds.read(1)
    a, b, c = ds[(0, 1)], ds[(0, 1)], ds[(1, 1)]
    for k in ("left", "right", "disparity", "valid"):
        assert torch.equal(a[k], b[k]), k                               # same (seed, epoch, row): same sample
    assert not torch.equal(a["left"], c["left"])                        # another epoch: another crop
    left = a["left"].numpy().transpose(1, 2, 0)
    # locate the crop in the raw left image; right, disparity and valid come from the same window
    hits = [(y, x) for y in range(64 - 32 + 1) for x in range(128 - 96 + 1)
            if np.array_equal(raw["left"][y:y + 32, x:x + 96].astype(np.float32), left)]
    assert len(hits) == 1
    y, x = hits[0]
    assert np.array_equal(a["right"].numpy().transpose(1, 2, 0), raw["right"][y:y + 32, x:x + 96].astype(np.float32))
    assert np.array_equal(a["disparity"][0].numpy(), raw["disparity"][y:y + 32, x:x + 96])
    assert np.array_equal(a["valid"][0].numpy(), raw["valid"][y:y + 32, x:x + 96])
    assert a["left"].shape == (3, 32, 96) and a["disparity"].shape == (1, 32, 96) and a["valid"].dtype == torch.bool
    # y-jitter moves only the right window, by at most the jitter
    jit = StereoH5Dataset(data, "train", train=True, crop_hw=(32, 96), seed=3,
                          augment=StereoAugment(**PLAIN, y_jitter_px=2))
    shifts = set()
    for e in range(12):
        s = jit[(e, 0)]
        l_img, r_img = s["left"].numpy().transpose(1, 2, 0), s["right"].numpy().transpose(1, 2, 0)
        r0 = ds.read(0)
        (y, x), = [(y, x) for y in range(33) for x in range(33)
                   if np.array_equal(r0["left"][y:y + 32, x:x + 96].astype(np.float32), l_img)]
        dy = [d for d in range(-2, 3) if 0 <= y + d <= 32 and
              np.array_equal(r0["right"][y + d:y + d + 32, x:x + 96].astype(np.float32), r_img)]
        assert len(dy) == 1
        shifts.add(dy[0])
    assert len(shifts) > 1 and max(map(abs, shifts)) <= 2
    # evaluation items are the full images, unchanged
    full = StereoH5Dataset(data, "test")[0]
    assert full["left"].shape == (3, 64, 128) and np.array_equal(
        full["left"].numpy().transpose(1, 2, 0), StereoH5Dataset(data, "test").read(0)["left"].astype(np.float32))


def test_photometric_jitter_is_symmetric_unless_asymmetric(data):
    def matched(prob: float, epoch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Jittered left pixels and their right-view matches (full-size crops: the windows are the raw images)."""
        ds = StereoH5Dataset(data, "train", train=True, crop_hw=(64, 128), seed=0,
                             augment=StereoAugment(asymmetric_prob=prob))
        raw, s = ds.read(0), ds[(epoch, 0)]
        lo, ro = s["left"].numpy().transpose(1, 2, 0), s["right"].numpy().transpose(1, 2, 0)
        ys, xs = np.nonzero(raw["valid"] & (raw["disparity"] > 0))
        xr = xs - raw["disparity"][ys, xs].astype(int)
        ok = xr >= 0
        return lo[ys[ok], xs[ok]], ro[ys[ok], xr[ok]], raw["left"][ys[ok], xs[ok]].astype(np.float32)

    for e in range(3):
        # the same jitter on both images: a left pixel and its match (equal raw colours) stay equal
        lv, rv, raw_v = matched(0.0, e)
        assert not np.allclose(lv, raw_v)
        np.testing.assert_allclose(lv, rv, atol=1e-3)
        lv, rv, _ = matched(1.0, e)
        assert not np.allclose(lv, rv, atol=1e-3)
    img = np.full((4, 4, 3), 100, np.float32)
    assert np.allclose(apply_photometric(img, (1.0, 1.0, 1.0, 1.0)), img)
    assert np.allclose(apply_photometric(img, (2.0, 1.0, 1.0, 1.0)), 200)
    assert np.allclose(apply_photometric(np.full((2, 2, 3), 255.0, np.float32) * 0.25, (1, 1, 1, 2.0)),
                       255 * 0.25 ** 2)
    colour = np.random.default_rng(0).uniform(0, 255, (5, 5, 3)).astype(np.float32)
    grey = apply_photometric(colour, (1.0, 1.0, 0.0, 1.0))
    assert np.allclose(grey[..., 0], grey[..., 1]) and np.allclose(grey[..., 1], grey[..., 2])


def test_holdout_by_scene_and_step_batches():
    scenes = ["a"] * 3 + ["b"] * 3 + ["c"] * 3 + ["d"] * 3
    train, val = holdout_rows(scenes, 4, seed=0)
    assert len(val) == 4 and not set(train) & set(val)
    held = {scenes[i] for i in val}
    assert len(held) == 2 and not held & {scenes[i] for i in train}   # whole scenes out of training
    assert holdout_rows(scenes, 4, seed=0) == (train, val)
    assert holdout_rows(scenes, 0, seed=0) == (list(range(12)), [])
    assert holdout_rows(["x"] * 5, 2, seed=0) == (list(range(5)), [])  # one scene: nothing to hold out
    batches = list(StepBatches(5, 2, seed=0, start=0, end=5))
    flat = [k for b in batches for k in b]
    assert all(len(b) == 2 for b in batches)
    assert sorted(i for e, i in flat if e == 0) == list(range(5))      # every epoch visits each pair once
    assert list(StepBatches(5, 2, seed=0, start=3, end=5)) == batches[3:]


def test_sequence_loss_is_the_upstream_weighting():
    assert loss_weights(1) == [1.0]
    w = loss_weights(4, 0.9)
    assert w[-1] == 1.0 and w[0] == pytest.approx(0.9 ** 15) and w[1] == pytest.approx(0.9 ** 10)
    gt = torch.tensor([[[[2.0, 10.0, 100.0, 0.0]]]])
    valid = torch.tensor([[[[True, True, True, False]]]])
    init = torch.tensor([[[[2.5, 7.0, 0.0, 5.0]]]])
    d1, d2 = torch.tensor([[[[3.0, 10.0, 0.0, 9.0]]]]), torch.tensor([[[[2.0, 11.0, 0.0, 9.0]]]])
    loss, info = sequence_loss(StereoOutput(init, [d1, d2]), gt, valid, max_disp=96)
    # pixel 3 is invalid, pixel 2 is beyond max_disp: two pixels count
    smooth = (0.5 * 0.5 ** 2 + (3.0 - 0.5)) / 2
    expected = smooth + 0.9 ** 15 * (1.0 + 0.0) / 2 + 1.0 * (0.0 + 1.0) / 2
    assert float(loss) == pytest.approx(expected) and info["epe_px"] == pytest.approx(0.5) and info["n_px"] == 2


def _epe(ckpt, data, split):
    pred, ds = load_stereo_predictor(ckpt), StereoH5Dataset(data, split)
    return float(np.mean([np.abs(pred.predict(r["left"], r["right"]) - r["disparity"])[r["valid"]].mean()
                          for r in (ds.read(i) for i in range(len(ds)))]))


def _overfit(tmp_path, steps: int, lr: float, model_config) -> tuple[float, float, float]:
    data = write_stereo(tmp_path / "two.h5", {"train": 2}, h=32, seed=5)
    cfg = StereoTrainConfig(steps=steps, lr=lr, batch_size=2, crop_hw=(32, 128), val_pairs=0, val_every=steps,
                            schedule_extra_steps=0, pct_start=0.05, threads=1, **PLAIN)
    start = train_stereo(cfg, data, tmp_path / "start", stop_after=0, model_config=model_config)
    end = train_stereo(cfg, data, tmp_path / "end", model_config=model_config)
    ds = StereoH5Dataset(data, "train")
    # the best constant prediction (the median of the valid ground truth) of each pair
    const = float(np.mean([np.abs(r["disparity"][r["valid"]] - np.median(r["disparity"][r["valid"]])).mean()
                           for r in (ds.read(i) for i in range(len(ds)))]))
    return _epe(start.last, data, "train"), _epe(end.last, data, "train"), const


def test_overfitting_two_pairs_drives_the_epe_down(tmp_path):
    before, after, const = _overfit(tmp_path, steps=60, lr=3e-3, model_config=micro_config())
    assert after <= before / 5 and after < 0.5 * const


@pytest.mark.slow
def test_overfitting_two_pairs_with_the_tiny_model(tmp_path):
    before, after, const = _overfit(tmp_path, steps=60, lr=1e-3, model_config=None)
    assert after <= before / 5 and after < 0.5 * const


def test_table2_rows_pixel_sets_and_files(one_run, data, tmp_path):
    out, _ = one_run
    result = evaluate_stereo(data, {"micro · synthetic": out / "best.pt"}, max_pairs=2)
    assert list(result["rows"]) == [SGBM_LABEL, "micro · synthetic"] and result["pairs"] == 2
    for row in result["rows"].values():
        for s in ("all", "plant"):
            m = row[s]
            assert m["n_images"] == 2 and 0 <= m["bad_5.0"] <= m["bad_2.0"] <= m["bad_0.5"] <= 100
            assert math.isfinite(m["epe_px"])
        assert row["plant"]["n_px"] < row["all"]["n_px"]
    # SGBM on exactly rectified, textured planes: most pixels within 2 px
    assert result["rows"][SGBM_LABEL]["all"]["bad_2.0"] < 30
    # plant pixels = the foreground band (semantic 2): its ground truth is FOREGROUND_PX
    ds = StereoH5Dataset(data, "test")
    r = ds.read(0)
    assert np.all(r["disparity"][r["semantic"] > 0] == FOREGROUND_PX) and BACKGROUND_PX in r["disparity"]
    js, md = write_table(result, tmp_path / "eval")
    text = md.read_text()
    assert "micro · synthetic" in text and SGBM_LABEL in text and "| plant |" in text
    assert all(label in text for label in PAPER_TABLE_II) and "17.47" in text
    back = json.loads(js.read_text())
    assert back["paper"]["Synthetic (ours)"]["epe_px"] == 1.10
    assert back["rows"]["micro · synthetic"]["step"] == load_checkpoint(out / "best.pt")["step"]
    with pytest.raises(InputError, match="nothing to evaluate"):
        evaluate_stereo(data, {}, sgbm=False)


@pytest.mark.parametrize("name", ["ci", "quick", "paper"])
def test_shipped_configs_have_a_valid_stereo_train_section(name):
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "configs" / f"{name}.yaml"
    cfg = load_stage_config(StereoTrainConfig, "stereo_train", path)
    tree = yaml.safe_load(path.read_text())
    assert "stereo_train" in tree
    ds = tree.get("dataset", {})
    if "height_px" in ds:                           # the crop fits the images that config renders
        assert cfg.crop_hw[0] <= ds["height_px"] and cfg.crop_hw[1] <= ds["width_px"]

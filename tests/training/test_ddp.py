"""train-completion and train-stereo under torchrun (2 CPU processes, gloo): the run folder is written once by
rank 0 and loads, resume works, and 2 processes with B/2 pairs each take the steps of 1 process with B pairs;
plus the sharding, environment and jitter rules of `training.distributed` on their own."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.distributed as dist
import yaml
from synth_completion import write_synthetic
from synth_stereo import write_stereo
from torch import nn

from sempnbv_cli.config import CompletionTrainConfig, load_stage_config
from sempnbv_cli.config.stereo import StereoTrainConfig
from sempnbv_cli.datasets.torch_stereo import StereoH5Dataset
from sempnbv_cli.errors import ConfigError, InputError
from sempnbv_cli.models.completion import COMPLETION_CONFIGS
from sempnbv_cli.models.completion.checkpoint import (
    load_checkpoint,
    load_weights,
    model_config_from_plain,
    save_checkpoint,
)
from sempnbv_cli.models.stereo.checkpoint import load_checkpoint as load_stereo_checkpoint
from sempnbv_cli.models.stereo.inference import load_stereo_predictor
from sempnbv_cli.training.completion import build_model, epoch_batches, jitter_generator, steps_per_epoch
from sempnbv_cli.training.completion import train_completion as run_completion
from sempnbv_cli.training.distributed import (
    DistContext,
    GlobalBatchNorm1d,
    GlobalBatchNorm2d,
    launch_env,
    local_batch_size,
    shard,
    use_global_batchnorm,
)
from sempnbv_cli.training.stereo import StepBatches
from sempnbv_cli.training.stereo import train_stereo as run_stereo

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[2]
#: One epoch of one step: 2 train pairs (whole, leaf) at global batch 2, validation on the 2 val pairs.
COMPLETION = {"epochs": 1, "batch_size": 2, "chamfer_subsample": 1024, "val_max_pairs": 2, "threads": 1, "seed": 1,
              "classes": ["whole", "leaf"]}
#: 3 steps of the tiny stereo model on 32 × 96 crops, validations at steps 2 and 3 on one held-out pair.
STEREO = {"steps": 3, "batch_size": 2, "crop_hw": [32, 96], "train_iters": 2, "valid_iters": 2, "val_every": 2,
          "val_pairs": 1, "save_every": 1, "threads": 1, "seed": 1}
RUN_FILES = ["best.pt", "history.json", "last.pt", "manifest.json", "resolved_config.yaml"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(args: list[str], cwd: Path, timeout: float = 240) -> str:
    """`python -m torch.distributed.run --nproc_per_node 2 … -m sempnbv_cli.cli.app ARGS`; its stdout."""
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
           "--master_port", str(_free_port()), "--monitor-interval", "0.1", "-m", "sempnbv_cli.cli.app", *args]
    env = {k: v for k, v in os.environ.items() if k not in ("WORLD_SIZE", "RANK", "LOCAL_RANK")}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", COLUMNS="200",
               PYTHONPATH=os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]))
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"torchrun failed:\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}"
    return res.stdout


def _write_config(path: Path, section: str, values: dict) -> Path:
    path.write_text(yaml.safe_dump({section: values}))
    return path


def _close(a: float, b: float, rel: float) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b))


def test_train_completion_on_two_processes_takes_the_step_of_one(tmp_path):
    data = write_synthetic(tmp_path / "completion.h5")
    config = _write_config(tmp_path / "run.yaml", "completion_train", COMPLETION)
    cfg = load_stage_config(CompletionTrainConfig, "completion_train", config)
    one = run_completion(cfg, data, tmp_path / "one")
    stdout = _torchrun(["train-completion", "--data", str(data), "--out", "two", "--config", str(config)], tmp_path)
    two = tmp_path / "two"
    # rank 0 alone reports and writes: one summary, the run files and nothing else (no stray temporaries)
    assert stdout.count("last: ") == 1 and sorted(p.name for p in two.iterdir()) == RUN_FILES
    assert yaml.safe_load((two / "resolved_config.yaml").read_text()) == yaml.safe_load(
        (tmp_path / "one" / "resolved_config.yaml").read_text())
    man = json.loads((two / "manifest.json").read_text())
    assert man["world_size"] == 2 and man["steps"] == 1 and man["train_pairs"] == 2
    history = json.loads((two / "history.json").read_text())
    assert len(history) == 1 and history[0]["world_size"] == 2 and history[0]["step"] == 1
    a, b = load_checkpoint(one.last), load_checkpoint(two / "last.pt")
    assert b["world_size"] == 2 and a["world_size"] == 1 and b["step"] == 1
    # the unwrapped model's state dict: no DDP `module.` prefix, loads strictly into a fresh model
    assert set(b["model_state"]) == set(a["model_state"])
    model = build_model(model_config_from_plain(b["model_config"]), 0)
    load_weights(model, load_checkpoint(two / "best.pt")["model_state"])
    # What DDP guarantees is the same gradient step: with global-batch BatchNorm statistics, per-rank jitter rows
    # and loss weighting, the gradient averaged over the 2 ranks is that of 1 process on the same global batch.
    # After one step Adam's first moment is exactly 0.1 × the (clipped) gradient, so compare those. They differ
    # only by float32 summation order (two half-batch passes plus an all-reduce against one full pass; BLAS
    # blocks other shapes differently): per reduction at most n·eps32 relative, with eps32 = 6e-8 and n ≤ 16,384
    # points, ≤ 1e-3, whatever the CPU. So the whole gradient must agree to 1e-3 relative in L2, and so must
    # the per-step losses. The weights after the step are not compared: Adam's first update is ≈ lr·sign(g),
    # which turns entries whose gradient is float noise (exactly 0 in theory, e.g. the bias before the head
    # BatchNorm) into lr-sized differences of either sign, and the validation after the step with them.
    ga = torch.cat([s["exp_avg"].flatten() for s in a["optimizer"]["state"].values()]).double()
    gb = torch.cat([s["exp_avg"].flatten() for s in b["optimizer"]["state"].values()]).double()
    assert float(ga.norm()) > 0 and ga.shape == gb.shape
    assert float((gb - ga).norm()) <= 1e-3 * float(ga.norm())
    for k in ("train_total", "train_dense", "train_coarse", "train_denoise"):
        assert _close(a["metrics"][k], b["metrics"][k], 1e-3), k


def test_train_stereo_on_two_processes_resumes_and_matches_one(tmp_path):
    data = write_stereo(tmp_path / "stereo.h5")
    config = _write_config(tmp_path / "run.yaml", "stereo_train", STEREO)
    cfg = load_stage_config(StereoTrainConfig, "stereo_train", config)
    one = run_stereo(cfg, data, tmp_path / "one")
    args = ["train-stereo", "--data", str(data), "--out", "two", "--config", str(config)]
    _torchrun([*args, "--stop-after", "2"], tmp_path)
    two = tmp_path / "two"
    part = load_stereo_checkpoint(two / "last.pt")
    assert part["step"] == 2 and part["world_size"] == 2
    stdout = _torchrun([*args, "--resume"], tmp_path)               # every rank loads last.pt
    assert stdout.count("last: ") == 1 and sorted(p.name for p in two.iterdir()) == RUN_FILES
    man = json.loads((two / "manifest.json").read_text())
    assert man["world_size"] == 2 and man["steps"] == 3 and man["resumed_from_step"] == 2
    a, b = load_stereo_checkpoint(one.last), load_stereo_checkpoint(two / "last.pt")
    assert b["step"] == 3 and set(b["model_state"]) == set(a["model_state"])
    history = json.loads((two / "history.json").read_text())
    assert [h["step"] for h in history] == [h["step"] for h in a["history"]] == [2, 3]
    assert all(h["world_size"] == 2 for h in history)
    # the loss of every step (pixel-weighted over the ranks) and the validations after the updates agree with
    # the single-process run; BatchNorm with per-rank statistics would be off by ~1e-4
    for ha, hb in zip(a["history"], history):
        for k in ("train_loss", "train_epe_px", "val_epe_px", "val_bad_2.0"):
            assert _close(ha[k], hb[k], 2e-5), (hb["step"], k)
    # the best checkpoint serves inference as written
    pair = StereoH5Dataset(data, "test").read(0)
    pred = load_stereo_predictor(two / "best.pt", iters=2).predict(pair["left"], pair["right"])
    assert pred.shape == pair["disparity"].shape and np.isfinite(pred).all()


def test_launch_environment_and_global_batch_checks(monkeypatch, tmp_path):
    assert launch_env({}) == DistContext() and not DistContext().active and DistContext().is_main
    ctx = launch_env({"WORLD_SIZE": "2", "RANK": "1", "LOCAL_RANK": "1"})
    assert (ctx.rank, ctx.world_size, ctx.local_rank, ctx.is_main, ctx.active) == (1, 2, 1, False, True)
    with pytest.raises(InputError, match="RANK, LOCAL_RANK"):
        launch_env({"WORLD_SIZE": "2"})
    with pytest.raises(InputError, match="integers"):
        launch_env({"WORLD_SIZE": "two", "RANK": "0", "LOCAL_RANK": "0"})
    with pytest.raises(InputError, match="RANK < WORLD_SIZE"):
        launch_env({"WORLD_SIZE": "2", "RANK": "2", "LOCAL_RANK": "0"})
    assert local_batch_size(6, DistContext(0, 3)) == 2 and local_batch_size(5, DistContext()) == 5
    # both stages refuse a global batch the processes cannot share, before any process group exists
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "0")
    monkeypatch.setenv("LOCAL_RANK", "0")
    with pytest.raises(ConfigError, match="batch_size 3.*divisible by the 2 processes"):
        run_completion(CompletionTrainConfig(batch_size=3), tmp_path / "none.h5", tmp_path / "c")
    with pytest.raises(ConfigError, match="batch_size 1.*divisible by the 2 processes"):
        run_stereo(StereoTrainConfig(batch_size=1), tmp_path / "none.h5", tmp_path / "s")
    assert not dist.is_initialized() and not (tmp_path / "c").exists()


def test_resume_refuses_a_process_count_that_changes_the_steps_per_epoch(tmp_path):
    data = write_synthetic(tmp_path / "completion.h5")
    cfg = CompletionTrainConfig(epochs=2, batch_size=2, chamfer_subsample=1024, val_max_pairs=1, threads=1,
                                classes=("whole", "leaf", "stem"))
    last = run_completion(cfg, data, tmp_path / "run", stop_after=1).last
    # 3 pairs at batch 2: 2 steps per epoch for one process, 1 for two (the lone trailing pair is left out)
    save_checkpoint(last, {**load_checkpoint(last), "world_size": 2})
    with pytest.raises(ConfigError, match="trained by 2 process.*resume it with 2"):
        run_completion(cfg, data, tmp_path / "run", resume=True)


def test_rank_slices_partition_every_global_batch_in_order():
    for n in range(9):
        for world in range(1, 5):
            parts = [shard(list(range(n)), DistContext(r, world)) for r in range(world)]
            assert [i for p in parts for i in p] == list(range(n))
            assert max(map(len, parts)) - min(map(len, parts)) <= 1
    order = [4, 0, 3, 1, 2]
    assert epoch_batches(order, 2) == [[4, 0], [3, 1], [2]]             # one process: every pair
    assert epoch_batches(order, 2, 2) == [[4, 0], [3, 1]]               # 1 pair left for 2 ranks: dropped
    assert epoch_batches(order + [5], 4, 2) == [[4, 0, 3, 1], [2, 5]]    # 2 left: one each
    assert [steps_per_epoch(5, 2, w) for w in (1, 2)] == [3, 2]
    single = list(StepBatches(5, 4, seed=3, start=0, end=4))
    ranks = [list(StepBatches(5, 4, seed=3, start=0, end=4, dist_ctx=DistContext(r, 2))) for r in range(2)]
    assert [a + b for a, b in zip(*ranks)] == single and all(len(b) == 2 for b in ranks[0] + ranks[1])


def test_jitter_rows_of_each_rank_are_those_of_the_single_process_draw():
    d = COMPLETION_CONFIGS["tiny"].num_denoise
    for batch, world in ((4, 2), (4, 4), (6, 3)):
        whole = torch.randn((batch, d, 3), generator=jitter_generator(7, 5))
        for r in range(world):
            lo, hi = r * batch // world, (r + 1) * batch // world
            rows = torch.randn((hi - lo, d, 3), generator=jitter_generator(7, 5, lo, d))
            assert torch.equal(rows, whole[lo:hi]), (batch, world, r)


def test_global_batchnorm_keeps_state_dict_and_single_process_behaviour():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv1d(3, 4, 1), nn.BatchNorm1d(4), nn.Conv1d(4, 2, 1))
    net2 = nn.Sequential(nn.Conv2d(3, 4, 1), nn.BatchNorm2d(4))
    x, x2 = torch.randn(5, 3, 7), torch.randn(2, 3, 4, 4)
    ref, ref2 = net(x), net2(x2)
    keys = list(net.state_dict())
    assert use_global_batchnorm(net) == 1 and use_global_batchnorm(net2) == 1
    assert type(net[1]) is GlobalBatchNorm1d and isinstance(net2[1], nn.BatchNorm2d)
    assert type(net2[1]) is GlobalBatchNorm2d and list(net.state_dict()) == keys
    # no process group: plain BatchNorm (the running statistics advance a second time here)
    assert torch.allclose(net(x), ref) and torch.allclose(net2(x2), ref2)
    assert int(net[1].num_batches_tracked) == 2

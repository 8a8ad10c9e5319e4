"""`sempnbv train-completion`: AdaPoinTr training on completion.h5 (docs/completion.md).

Loss: the model's PoinTr loss (CD-L1 of coarse and dense outputs + 0.5 × denoising CD-L1), optionally on a
random subset of `chamfer_subsample` points of GT and dense prediction. AdamW without decay on biases and
1-D parameters, gradient-norm clipping, a per-step LR schedule (`schedules.lr_factor`). Validation every
`val_every` epochs: mean per-pair CD-l1 (×1000, PoinTr scale) of the dense output against all GT points of
the val split (partial 0, as upstream `validate`). Every epoch writes `last.pt`; the best val CD-l1 also
`best.pt` (`models.checkpoint` has the format, `training.run` the run-folder scaffold); `history.json` lists
the per-epoch metrics.

Determinism: everything random is drawn from the seed: model init from (seed), the epoch's pair order from
(seed, epoch), each pair's partial / upsampling / mirroring from (seed, epoch, row) (`sample_rng`), and the
model's own randomness (denoising jitter) and the Chamfer subsets from (seed, step), re-seeded before every
step inside `torch.random.fork_rng` (the caller's global RNG state is left as it was). So a run resumed
from `last.pt` takes the same steps as an uninterrupted one, whatever the DataLoader worker count.

Under torchrun (`training.distributed`): `batch_size` stays the global batch; rank r trains on its contiguous
slice of every global batch of the same seeded order, with the jitter rows the single-process draw gives
those pairs (`jitter_generator`), and DDP averages the gradients of losses weighted by the slice's share; the
head BatchNorm normalises with global-batch statistics. So N processes take the steps of one process (up to
float summation order). A trailing global batch smaller than the process count is left out of that epoch.
Validation is sharded over the ranks and gathered; the BatchNorm re-estimation runs on every rank alike; only
rank 0 writes the run folder, the others wait at a barrier.
"""

from __future__ import annotations

import dataclasses
import math
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from sempnbv_cli.config.completion_train import CompletionTrainConfig
from sempnbv_cli.datasets.torch_completion import CompletionH5Dataset
from sempnbv_cli.errors import ConfigError, InputError
from sempnbv_cli.models.completion.checkpoint import KIND as CHECKPOINT
from sempnbv_cli.training.common import derive_seed
from sempnbv_cli.training.distributed import (
    DistContext,
    all_gather_objects,
    all_reduce_sum,
    local_batchnorm,
    shard,
    shard_bounds,
    wrap_model,
)
from sempnbv_cli.training.run import Progress, RunKind, TrainingRun, TrainResult, launch, update_best
from sempnbv_cli.training.schedules import bn_momentum, make_scheduler, param_groups, set_bn_momentum
from sempnbv_cli.workers import torch_threads

#: Config fields a resumed run may change besides the run-level ones; any other difference is refused.
RESUME_MAY_CHANGE = ("epochs", "val_every", "val_max_pairs")
RUN_KIND = RunKind("completion_train", CHECKPOINT, RESUME_MAY_CHANGE, "epoch")
#: Progress events: epoch_start(epoch, steps), step(loss, lr), val_start(pairs), val_step(), epoch_end(metrics).
__all__ = ["Progress", "TrainResult", "train_completion"]


def with_dense(out: Any, dense: torch.Tensor) -> Any:
    """A copy of a CompletionOutput with its `dense` field replaced (dataclass or NamedTuple)."""
    if dataclasses.is_dataclass(out):
        return dataclasses.replace(out, dense=dense)
    return out._replace(dense=dense)


def build_model(model_config: Any, seed: int) -> torch.nn.Module:
    """The completion model of `model_config`, initialised from `seed` without touching global RNG state."""
    from sempnbv_cli.models.completion import build_completion_model

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(derive_seed(seed, 0))
        return build_completion_model(model_config)


def jitter_generator(seed: int, step: int, skip_pairs: int = 0, num_denoise: int = 0,
                     dtype: torch.dtype = torch.float32) -> torch.Generator:
    """The generator of the denoising jitter of step `step`, advanced past the jitter of the `skip_pairs` pairs
    that precede this rank's slice in the global batch (0 for a single process).

    Why: the model draws one (b, num_denoise, 3) normal tensor per forward, and torch's CPU sampler fills
    normals in blocks of 16 from consecutive uniforms; with num_denoise a multiple of 16 (tiny and paper: 64)
    drawing and dropping skip_pairs rows first gives exactly the rows the single-process draw of the whole
    global batch gives this rank's pairs, so N processes with B/N pairs see the jitter of one with B."""
    g = torch.Generator().manual_seed(derive_seed(seed, 2, step))
    if skip_pairs:
        torch.randn((skip_pairs, num_denoise, 3), generator=g, dtype=dtype)
    return g


def epoch_batches(order: list[int], batch_size: int, world_size: int = 1) -> list[list[int]]:
    """The global batches of one epoch: consecutive chunks of `batch_size` of `order`, the last one shorter;
    with several processes a trailing chunk of fewer pairs than processes is dropped (a rank with no pair
    could not take part in the step)."""
    batches = [order[i:i + batch_size] for i in range(0, len(order), batch_size)]
    if batches and len(batches[-1]) < world_size:
        batches.pop()
    return batches


def steps_per_epoch(n_pairs: int, batch_size: int, world_size: int = 1) -> int:
    """Optimiser steps of an epoch of n_pairs (`epoch_batches`)."""
    return len(epoch_batches(list(range(n_pairs)), batch_size, world_size))


def subsample(x: torch.Tensor, k: int | None, generator: torch.Generator) -> torch.Tensor:
    """x (B,N,3) → (B,k,3): the same random k of N points for every batch item (unchanged if k ≥ N)."""
    n = x.shape[1]
    if k is None or k >= n:
        return x
    idx = torch.randperm(n, generator=generator)[:k].to(x.device)
    return x[:, idx]


#: Training pairs (fixed partial, no augmentation) over which the head BatchNorm statistics are re-estimated
#: after every epoch: its input features have a variance of ≈ 1e-8 (metres), so running averages lag far behind
#: the weights on short CPU runs and eval-mode outputs degrade (see AdaPoinTr.recalibrate_batchnorm).
BN_CALIBRATION_PAIRS = 64


def recalibrate(model: torch.nn.Module, ds: CompletionH5Dataset, device: torch.device, batch_size: int,
                seed: int) -> None:
    """Re-estimate the head BatchNorm statistics on `ds` (before validation and before checkpoints are saved,
    so best.pt / last.pt carry statistics that match their weights)."""
    if len(ds) == 0 or not hasattr(model, "recalibrate_batchnorm"):
        return
    batches = (b["partial"].to(device) for b in DataLoader(ds, batch_size=batch_size, shuffle=False))
    model.recalibrate_batchnorm(batches, generator=torch.Generator().manual_seed(seed))


def validate(model: torch.nn.Module, ds: CompletionH5Dataset, device: torch.device, batch_size: int,
             progress: Progress | None = None, dist_ctx: DistContext | None = None) -> float:
    """Mean over pairs of CD-l1 (×1000) between the dense output (B,16384,3) and all GT points; eval mode.
    With `dist_ctx` of several processes each rank evaluates its contiguous share of the pairs (call it on
    every rank) and the per-pair values are gathered in order, so every rank returns the same mean."""
    from sempnbv_cli.geometry.chamfer import chamfer_l1

    dctx = dist_ctx if dist_ctx is not None else DistContext()
    part = Subset(ds, range(*shard_bounds(len(ds), dctx))) if dctx.active else ds
    was_training = model.training
    model.eval()
    values = []
    try:
        with torch.no_grad():
            for batch in DataLoader(part, batch_size=batch_size, shuffle=False):
                dense = model(batch["partial"].to(device)).dense.float().cpu().numpy()
                gt = batch["complete"].numpy()
                for b in range(len(dense)):
                    values.append(float(chamfer_l1(dense[b], gt[b], ignore_zeros=True)))
                    if progress is not None:
                        progress("val_step")
    finally:
        model.train(was_training)
    values = [v for rank_values in all_gather_objects(values, dctx) for v in rank_values]
    return float(np.mean(values)) if values else math.nan


def train_completion(cfg: CompletionTrainConfig, data: str | Path, out: str | Path, resume: bool = False,
                     stop_after: int | None = None, model_config: Any = None,
                     progress: Progress | None = None) -> TrainResult:
    """The train-completion stage: train the model of `cfg.model` on the train split of `data` (completion.h5)
    into `out` (on `cfg.device`, from `cfg.init_from`'s weights if given).

    `resume`: continue from `out/last.pt` (the same config but for RESUME_MAY_CHANGE and the run-level fields).
    `stop_after`: end after this many epochs in this call (resume later). `model_config`: an AdaPoinTrConfig to
    use instead of COMPLETION_CONFIGS[cfg.model] (tests, experiments). Writes last.pt, best.pt, history.json,
    resolved_config.yaml and manifest.json.

    Under torchrun (WORLD_SIZE/RANK/LOCAL_RANK set) every process calls this with the same arguments; see the
    module docstring; `device` cuda then means cuda:LOCAL_RANK. Every rank returns the same result."""
    return launch(cfg, lambda dctx, dev, prog: _train_completion(cfg, Path(data), Path(out), dev, dctx, resume,
                                                                stop_after, model_config, prog), progress)


def _datasets(cfg: CompletionTrainConfig, data: Path) -> tuple[CompletionH5Dataset, ...]:
    """(train, val, BatchNorm calibration) datasets of a run; an InputError when train has no pairs."""
    train_ds = CompletionH5Dataset(data, "train", cfg.classes, train=True, seed=cfg.seed, mirror=cfg.mirror)
    if len(train_ds) == 0:
        raise InputError(f"{data}: the train split has no pairs of class(es) {', '.join(cfg.classes)}")
    val_ds = CompletionH5Dataset(data, "val", cfg.classes, train=False, seed=cfg.seed, max_pairs=cfg.val_max_pairs)
    calib_ds = CompletionH5Dataset(data, "train", cfg.classes, train=False, seed=cfg.seed,
                                   max_pairs=BN_CALIBRATION_PAIRS)
    return train_ds, val_ds, calib_ds


def _check_world_size(run: TrainingRun, n_pairs: int, batch_size: int) -> int:
    """Steps per epoch of this run; a resume is refused when another process count changes them."""
    spe = steps_per_epoch(n_pairs, batch_size, run.dctx.world_size)
    if run.ckpt is not None:
        old_world = int(run.ckpt.get("world_size", 1))
        if steps_per_epoch(n_pairs, batch_size, old_world) != spe:
            raise ConfigError(f"{run.last_path}: the run was trained by {old_world} process(es); with "
                              f"{run.dctx.world_size} an epoch of {n_pairs} pairs at batch_size {batch_size} has "
                              f"another number of steps; resume it with {old_world}")
    return spe


def _train_completion(cfg: CompletionTrainConfig, data: Path, out: Path, dev: torch.device, dctx: DistContext,
                      resume: bool, stop_after: int | None, model_config: Any,
                      progress: Progress | None) -> TrainResult:
    from sempnbv_cli.models.completion import COMPLETION_CONFIGS

    run = TrainingRun(RUN_KIND, cfg, data, out, dctx, resume, "val_cd_l1")
    train_ds, val_ds, calib_ds = _datasets(cfg, data)
    if not len(val_ds):
        run.best["metric"] = "train_total"
    mcfg = run.model_config(model_config if model_config is not None else COMPLETION_CONFIGS[cfg.model])
    spe = _check_world_size(run, len(train_ds), cfg.batch_size)
    with torch_threads(cfg.threads):
        model = build_model(mcfg, cfg.seed)
        run.init_model(model)
        model.to(dev)
        opt = torch.optim.AdamW(param_groups(model, cfg.weight_decay), lr=cfg.lr)
        sched = make_scheduler(opt, cfg.schedule, spe, cfg.epochs, cfg.warmup_epochs, cfg.min_lr_ratio)
        ckpt = run.restore(opt, sched)
        start_epoch, step = (int(ckpt["epoch"]), int(ckpt["step"])) if ckpt is not None else (0, 0)
        run.accept()
        net = wrap_model(model, dctx)
        end_epoch = cfg.epochs if stop_after is None else min(cfg.epochs, start_epoch + stop_after)
        with torch.random.fork_rng(devices=[dev.index or 0] if dev.type == "cuda" else []):
            if ckpt is not None and isinstance(ckpt.get("rng", {}).get("torch"), torch.Tensor):
                torch.set_rng_state(ckpt["rng"]["torch"])
            for epoch in range(start_epoch, end_epoch):
                metrics, step = _train_epoch(model, train_ds, opt, sched, cfg, epoch, step, spe, dev, progress,
                                             net, dctx)
                with local_batchnorm(model):            # every rank alike, on the same pairs: no collectives
                    recalibrate(model, calib_ds, dev, cfg.batch_size, derive_seed(cfg.seed, 4, epoch))
                improved = False
                if (epoch + 1) % cfg.val_every == 0 or epoch + 1 == cfg.epochs:
                    if len(val_ds):
                        run.val_start(progress, len(val_ds))
                        metrics["val_cd_l1"] = validate(model, val_ds, dev, cfg.batch_size, progress, dctx)
                    improved = update_best(run.best, metrics, epoch + 1, "epoch")
                run.history.append(metrics)
                run.save(partial(run.payload, model, opt, sched, step, metrics, epoch=epoch + 1,
                                 rng={"seed": cfg.seed, "torch": torch.get_rng_state()}), improved)
                if progress is not None:
                    progress("epoch_end", metrics=metrics)
        epochs_done = run.history[-1]["epoch"] if run.history else start_epoch
        return run.finish(model, dev, step, epochs_done, resumed_from_epoch=start_epoch if resume else None,
                          stop_after=stop_after, train_pairs=len(train_ds), val_pairs=len(val_ds))


def _train_epoch(model: torch.nn.Module, ds: CompletionH5Dataset, opt: torch.optim.Optimizer,
                 sched: torch.optim.lr_scheduler.LambdaLR, cfg: CompletionTrainConfig, epoch: int, step: int,
                 steps_per_epoch: int, dev: torch.device, progress: Progress | None,
                 net: torch.nn.Module | None = None, dist_ctx: DistContext | None = None) -> tuple[dict, int]:
    """One epoch of optimiser steps; returns (metrics with mean losses ×1000 over the global batches, the new
    step count). `net`: the module to run forward (DDP around `model` under torchrun; default `model`)."""
    dctx = dist_ctx if dist_ctx is not None else DistContext()
    net = net if net is not None else model
    model.train()
    if cfg.schedule == "pointr":
        set_bn_momentum(model, bn_momentum(epoch))
    ds.set_epoch(epoch)
    order = torch.randperm(len(ds), generator=torch.Generator().manual_seed(derive_seed(cfg.seed, 1, epoch)))
    batches = epoch_batches(order.tolist(), cfg.batch_size, dctx.world_size)
    loader = DataLoader(ds, batch_sampler=[shard(b, dctx) for b in batches], num_workers=cfg.workers)
    if progress is not None:
        progress("epoch_start", epoch=epoch + 1, epochs=cfg.epochs, steps=steps_per_epoch)
    sums: dict[str, float] = {}
    n_batches, t0 = 0, time.perf_counter()
    lr = opt.param_groups[0]["lr"]
    dtype = next(model.parameters()).dtype
    for global_batch, batch in zip(batches, loader):
        lo, hi = shard_bounds(len(global_batch), dctx)
        jitter_gen = jitter_generator(cfg.seed, step, lo, model.config.num_denoise, dtype)
        gen = torch.Generator().manual_seed(derive_seed(cfg.seed, 3, step))
        partial = batch["partial"].to(dev)
        gt = batch["complete"].to(dev)
        out = net(partial, generator=jitter_gen)
        if cfg.chamfer_subsample is not None:
            out = with_dense(out, subsample(out.dense, cfg.chamfer_subsample, gen))
            gt = subsample(gt, cfg.chamfer_subsample, gen)
        losses = model.loss(out, gt)
        total = losses["total"]
        values = {k: float(v.detach() if isinstance(v, torch.Tensor) else v) for k, v in losses.items()}
        if dctx.active:
            # the losses are means over the slice's pairs: weighted by the slice's share, the DDP gradient
            # average and these sums are those of the mean over the global batch
            share = (hi - lo) / len(global_batch)
            reduced = all_reduce_sum([share * v for v in values.values()], dctx).tolist()
            values = dict(zip(values, reduced))
            total = total * (share * dctx.world_size)
        total_value = values["total"]
        if not math.isfinite(total_value):
            raise ConfigError(f"training diverged at epoch {epoch + 1}, step {step + 1}: loss {total_value} "
                               "(lower lr, or check the data's scale: metres, plant near the origin)")
        opt.zero_grad(set_to_none=True)
        total.backward()
        if cfg.clip_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip_grad_norm)
        lr = opt.param_groups[0]["lr"]
        opt.step()
        sched.step()
        step += 1
        n_batches += 1
        for k, v in values.items():
            sums[k] = sums.get(k, 0.0) + 1000.0 * v
        if progress is not None:
            progress("step", loss=1000.0 * total_value, lr=lr)
    metrics = {"epoch": epoch + 1, "step": step, "lr": lr, "seconds": round(time.perf_counter() - t0, 3),
               "pairs_per_s": round(len(ds) / max(time.perf_counter() - t0, 1e-9), 3),
               "world_size": dctx.world_size}
    metrics.update({f"train_{k}": v / max(n_batches, 1) for k, v in sums.items()})
    return metrics, step

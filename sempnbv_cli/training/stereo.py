"""`sempnbv train-stereo`: IGEV-family training on stereo.h5 (docs/stereo.md).

Loss (upstream `sequence_loss`): SmoothL1 of the convex-upsampled initial disparity d0 plus
Σ_i γ_adj^(N−1−i) · L1(d_i) over the N iterates, γ_adj = γ^(15/(N−1)), each a mean over the valid pixels
(valid & gt < the model's max_disp). AdamW (eps 1e-8), OneCycle (max lr, steps + 100, pct_start 0.01, linear,
no momentum cycling), gradient-norm clipping at 1, BatchNorm2d frozen only with `freeze_bn` (upstream's choice for
fine-tuning; from scratch it lets the context activations explode). Random crops and photometric jitter
(`datasets.torch_stereo`). Validation every `val_every` steps on full images (`StereoPredictor`, valid_iters):
per-image EPE / Bad-x (`eval.stereo`), mean over images; the best val EPE writes `best.pt`, every validation and
every `save_every` steps write `last.pt`; `history.json` lists the validations.

Determinism: model init from (seed); sample k = step·B + j of the run is pair perm_e[k mod n] of epoch
e = k div n, with perm_e drawn from (seed, epoch), and its crop and jitter from (seed, epoch, row). The
network has no randomness of its own. So a run resumed from `last.pt` takes exactly the steps of an
uninterrupted one.

Under torchrun (`training.distributed`): `batch_size` stays the global batch; rank r takes its contiguous
slice of every step's samples (the same crops and jitter: they depend on (seed, epoch, row) only), the loss
of each slice is weighted by its share of the valid pixels so that the DDP gradient average is the gradient of
the global-batch loss, and the BatchNorms normalise with global-batch statistics: N processes take the steps of
one (up to float summation order). Validation is sharded over the ranks and gathered; only rank 0 writes the
run folder, the others wait at a barrier.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Sampler

from sempnbv_cli.config.stereo import StereoTrainConfig
from sempnbv_cli.datasets.torch_stereo import StereoAugment, StereoH5Dataset, holdout_rows
from sempnbv_cli.errors import ConfigError, InputError
from sempnbv_cli.geometry.pointsets import even_indices
from sempnbv_cli.io.hdf5 import STEREO, decode, open_dataset, split_length
from sempnbv_cli.models.stereo.checkpoint import KIND as CHECKPOINT
from sempnbv_cli.models.stereo.config import STEREO_CONFIGS, IGEVConfig
from sempnbv_cli.models.stereo.igev import IGEVStereo, StereoOutput, build_stereo_model, normalize
from sempnbv_cli.models.stereo.inference import StereoPredictor
from sempnbv_cli.training.common import derive_seed
from sempnbv_cli.training.distributed import (
    DistContext,
    all_gather_objects,
    all_reduce_sum,
    shard,
    shard_bounds,
    wrap_model,
)
from sempnbv_cli.training.run import Progress, RunKind, TrainingRun, TrainResult, launch, update_best
from sempnbv_cli.workers import torch_threads

SECTION = "stereo_train"
#: Config fields a resumed run may change besides the run-level ones; any other difference is refused.
RESUME_MAY_CHANGE = ("val_every", "save_every")
RUN_KIND = RunKind(SECTION, CHECKPOINT, RESUME_MAY_CHANGE, "step")
#: Progress events: start(steps, done), step(step, loss, epe_px, lr), val_start(pairs), val_step(), val_end(metrics).
__all__ = ["Progress", "StepBatches", "TrainResult", "loss_weights", "sequence_loss", "train_stereo"]


def loss_weights(n: int, gamma: float = 0.9) -> list[float]:
    """Weights of the N iterates: γ_adj^(N−1−i), γ_adj = γ^(15/(N−1)) (1 for N = 1)."""
    if n == 1:
        return [1.0]
    g = gamma ** (15.0 / (n - 1))
    return [g ** (n - 1 - i) for i in range(n)]


def _masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return (x * mask).sum() / mask.sum().clamp(min=1)


def sequence_loss(out: StereoOutput, gt: torch.Tensor, valid: torch.Tensor, max_disp: float,
                  gamma: float = 0.9) -> tuple[torch.Tensor, dict[str, float]]:
    """The upstream loss of `out` against gt (B,1,H,W) px on valid (B,1,H,W) & gt < max_disp; 0 without valid
    pixels. Returns (loss, {"epe_px": mean |d_N − gt|, "n_px"})."""
    mask = (valid & (gt < max_disp) & (gt > 0)).to(gt.dtype)
    loss = _masked_mean(F.smooth_l1_loss(out.init_disparity, gt, reduction="none"), mask)
    for w, d in zip(loss_weights(len(out.disparities), gamma), out.disparities):
        loss = loss + w * _masked_mean((d - gt).abs(), mask)
    epe = float(_masked_mean((out.disparities[-1].detach() - gt).abs(), mask))
    return loss, {"epe_px": epe, "n_px": int(mask.sum())}


def build_model(model_config: IGEVConfig, seed: int) -> IGEVStereo:
    """The network of `model_config`, initialised from `seed` without touching the caller's RNG state."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(derive_seed(seed, 0))
        return build_stereo_model(model_config)


class StepBatches(Sampler):
    """Batches of steps [start, end): step s holds samples k = s·B … s·B + B − 1, sample k being
    (epoch k div n, index perm_epoch[k mod n]) with perm_epoch a seeded permutation of the n pairs. With
    `dist_ctx` of several processes each batch is this rank's contiguous slice of the global one."""

    def __init__(self, n: int, batch_size: int, seed: int, start: int, end: int,
                 dist_ctx: DistContext | None = None):
        self.n, self.batch_size, self.seed, self.start, self.end = n, batch_size, seed, start, end
        self.dist_ctx = dist_ctx if dist_ctx is not None else DistContext()
        self._perms: dict[int, list[int]] = {}

    def _perm(self, epoch: int) -> list[int]:
        if epoch not in self._perms:
            g = torch.Generator().manual_seed(derive_seed(self.seed, 1, epoch))
            self._perms = {epoch: torch.randperm(self.n, generator=g).tolist()}
        return self._perms[epoch]

    def __len__(self) -> int:
        return max(self.end - self.start, 0)

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        for s in range(self.start, self.end):
            batch = []
            for k in range(s * self.batch_size, (s + 1) * self.batch_size):
                epoch = k // self.n
                batch.append((epoch, self._perm(epoch)[k % self.n]))
            yield shard(batch, self.dist_ctx)


def split_rows(data: Path, cfg: StereoTrainConfig) -> tuple[list[int], str, list[int]]:
    """(train rows, val split name, val rows): the file's val split (≤ val_pairs, evenly spread) when it has
    pairs, else scenes held out of train (`holdout_rows`)."""
    with open_dataset(data, STEREO) as f:
        n_train, n_val = split_length(f, "train"), split_length(f, "val")
        scenes = decode(f["train"]["scene"][:]) if n_train else []
    if n_train == 0:
        raise InputError(f"{data}: the train split has no stereo pairs")
    if n_val > 0 and cfg.val_pairs > 0:
        return list(range(n_train)), "val", even_indices(n_val, cfg.val_pairs).tolist()
    train, val = holdout_rows(scenes, cfg.val_pairs, cfg.seed)
    return train, "train", val


def validate(model: IGEVStereo, ds: StereoH5Dataset, device: torch.device, iters: int,
             progress: Progress | None = None, dist_ctx: DistContext | None = None) -> dict[str, float]:
    """Mean over the pairs of `ds` (full images) of the per-image EPE and Bad-x (all valid pixels), eval mode.
    With `dist_ctx` of several processes each rank predicts its contiguous share of the pairs (call it on every
    rank) and the per-image metrics are gathered in order, so every rank returns the same means."""
    from sempnbv_cli.eval.stereo import mean_metrics, stereo_metrics

    dctx = dist_ctx if dist_ctx is not None else DistContext()
    was_training = model.training
    predictor = StereoPredictor(model, device, iters=iters)
    per = []
    try:
        for i in range(*shard_bounds(len(ds), dctx)):
            raw = ds.read(i)
            pred = predictor.predict(raw["left"], raw["right"])
            per.append(stereo_metrics(pred, raw["disparity"], valid=raw["valid"]))
            if progress is not None:
                progress("val_step")
    finally:
        model.train(was_training)
    m = mean_metrics([x for rank_per in all_gather_objects(per, dctx) for x in rank_per])
    return {f"val_{k}": v for k, v in m.items()}


def augment_of(cfg: StereoTrainConfig) -> StereoAugment:
    """The augmentation of the config's photometric and rectification fields."""
    return StereoAugment(brightness=cfg.brightness, contrast=cfg.contrast, saturation=tuple(cfg.saturation),
                         gamma=tuple(cfg.gamma), asymmetric_prob=cfg.asymmetric_prob, y_jitter_px=cfg.y_jitter_px)


def _set_train_mode(model: IGEVStereo, freeze_bn: bool) -> None:
    model.train()
    if freeze_bn:
        model.freeze_bn()


def train_stereo(cfg: StereoTrainConfig, data: str | Path, out: str | Path, resume: bool = False,
                 stop_after: int | None = None, model_config: IGEVConfig | None = None,
                 progress: Progress | None = None) -> TrainResult:
    """The train-stereo stage: train the network of `cfg.model` on the train split of `data` (stereo.h5) into
    `out` (on `cfg.device`, from `cfg.init_from`'s weights if given: fine-tuning, e.g. generic → plants).

    `resume`: continue from `out/last.pt` (the same config but for RESUME_MAY_CHANGE and the run-level fields,
    and the same model config). `stop_after`: end after this many steps in this call (continue later with
    resume). `model_config`: an IGEVConfig instead of STEREO_CONFIGS[cfg.model] (tests). Writes last.pt,
    best.pt, history.json, resolved_config.yaml and manifest.json.

    Under torchrun (WORLD_SIZE/RANK/LOCAL_RANK set) every process calls this with the same arguments; see the
    module docstring; `device` cuda then means cuda:LOCAL_RANK. Every rank returns the same result."""
    return launch(cfg, lambda dctx, dev, prog: _train_stereo(cfg, Path(data), Path(out), dev, dctx, resume,
                                                            stop_after, model_config, prog), progress)


@dataclass
class _Loop:
    """What the step loop works on."""

    run: TrainingRun
    model: IGEVStereo
    net: torch.nn.Module
    opt: torch.optim.Optimizer
    sched: torch.optim.lr_scheduler.LRScheduler
    dev: torch.device
    train_iters: int
    valid_iters: int
    running: dict

    def payload(self, metrics: dict) -> dict:
        return self.run.payload(self.model, self.opt, self.sched, self.step, metrics, running=dict(self.running))

    step: int = 0


def _train_stereo(cfg: StereoTrainConfig, data: Path, out: Path, dev: torch.device, dctx: DistContext,
                  resume: bool, stop_after: int | None, model_config: IGEVConfig | None,
                  progress: Progress | None) -> TrainResult:
    run = TrainingRun(RUN_KIND, cfg, data, out, dctx, resume, "val_epe_px")
    train_rows, val_split, val_rows = split_rows(data, cfg)
    mcfg = run.model_config(model_config if model_config is not None else STEREO_CONFIGS[cfg.model])
    train_ds = StereoH5Dataset(data, "train", train_rows, train=True, crop_hw=tuple(cfg.crop_hw),
                               augment=augment_of(cfg), seed=cfg.seed)
    val_ds = StereoH5Dataset(data, val_split, val_rows) if val_rows else None
    if val_ds is None:
        run.best["metric"] = "train_epe_px"
    with torch_threads(cfg.threads):
        model = build_model(mcfg, cfg.seed)
        run.init_model(model)
        model.to(dev)
        opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, eps=1e-8)
        sched = torch.optim.lr_scheduler.OneCycleLR(
            opt, cfg.lr, total_steps=cfg.steps + cfg.schedule_extra_steps, pct_start=cfg.pct_start,
            cycle_momentum=False, anneal_strategy="linear")
        ckpt = run.restore(opt, sched)
        loop = _Loop(run, model, wrap_model(model, dctx), opt, sched, dev, cfg.train_iters or mcfg.train_iters,
                     cfg.valid_iters or mcfg.valid_iters, dict((ckpt or {}).get("running", _NO_RUNNING)),
                     int(ckpt["step"]) if ckpt is not None else 0)
        run.accept()
        start = loop.step
        end = cfg.steps if stop_after is None else min(cfg.steps, start + stop_after)
        loader = DataLoader(train_ds, num_workers=cfg.workers,
                            batch_sampler=StepBatches(len(train_ds), cfg.batch_size, cfg.seed, start, end, dctx))
        if progress is not None:
            progress("start", steps=cfg.steps, done=start)
        _set_train_mode(model, cfg.freeze_bn)
        for batch in loader:
            _train_step(loop, cfg, batch, float(mcfg.max_disp), progress)
            if loop.step % cfg.val_every == 0 or loop.step == cfg.steps:
                _validation(loop, cfg, val_ds, progress)
            elif loop.step % cfg.save_every == 0 or loop.step == end:
                run.save(lambda: loop.payload(run.history[-1] if run.history else {}), history=False)
        if start == end and dctx.is_main and not run.last_path.exists():
            run.save(lambda: loop.payload({}), history=False)
        return run.finish(model, dev, loop.step, resumed_from_step=start if resume else None, stop_after=stop_after,
                          train_pairs=len(train_ds), val_pairs=len(val_ds) if val_ds is not None else 0,
                          val_split=val_split, train_iters=loop.train_iters, valid_iters=loop.valid_iters)


#: The running means since the last validation, at their start.
_NO_RUNNING = {"loss": 0.0, "epe_px": 0.0, "n": 0, "seconds": 0.0}


def _train_step(loop: _Loop, cfg: StereoTrainConfig, batch: dict, max_disp: float,
                progress: Progress | None) -> None:
    """One optimiser step on `batch` (this rank's slice of the global batch); updates the running means."""
    dctx, dev = loop.run.dctx, loop.dev
    t0 = time.perf_counter()
    left, right = normalize(batch["left"].to(dev)), normalize(batch["right"].to(dev))
    gt, valid = batch["disparity"].to(dev), batch["valid"].to(dev)
    res = loop.net(left, right, iters=loop.train_iters)
    loss, info = sequence_loss(res, gt, valid, max_disp, cfg.loss_gamma)
    value = float(loss.detach())
    if dctx.active:
        # loss and EPE are means over the slice's valid pixels: weighted by the slice's share of the global
        # batch's valid pixels, the DDP gradient average and these sums are the global means
        n_local = info["n_px"]
        n_px, loss_sum, epe_sum = all_reduce_sum([n_local, value * n_local, info["epe_px"] * n_local], dctx).tolist()
        n_px = max(n_px, 1.0)
        value, info = loss_sum / n_px, {"epe_px": epe_sum / n_px, "n_px": int(n_px)}
        loss = loss * (n_local * dctx.world_size / n_px)
    if not math.isfinite(value):
        raise ConfigError(f"training diverged at step {loop.step + 1}: loss {value} (lower lr?)")
    loop.opt.zero_grad(set_to_none=True)
    loss.backward()
    if cfg.clip_grad_norm > 0:
        torch.nn.utils.clip_grad_norm_(loop.model.parameters(), cfg.clip_grad_norm)
    lr = loop.opt.param_groups[0]["lr"]
    loop.opt.step()
    loop.sched.step()
    loop.step += 1
    r = loop.running
    loop.running = {"loss": r["loss"] + value, "epe_px": r["epe_px"] + info["epe_px"], "n": r["n"] + 1,
                    "seconds": r["seconds"] + time.perf_counter() - t0, "lr": lr}
    if progress is not None:
        progress("step", step=loop.step, loss=value, epe_px=info["epe_px"], lr=lr)


def _validation(loop: _Loop, cfg: StereoTrainConfig, val_ds: StereoH5Dataset | None,
                progress: Progress | None) -> None:
    """Metrics since the last validation (+ val EPE / Bad-x), best tracking, last.pt / best.pt / history."""
    run, r = loop.run, loop.running
    n = max(r["n"], 1)
    metrics = {"step": loop.step, "lr": r.get("lr", loop.opt.param_groups[0]["lr"]), "train_loss": r["loss"] / n,
               "train_epe_px": r["epe_px"] / n, "s_per_step": r["seconds"] / n, "world_size": run.dctx.world_size}
    if val_ds is not None:
        run.val_start(progress, len(val_ds))
        metrics.update(validate(loop.model, val_ds, loop.dev, loop.valid_iters, progress, run.dctx))
        _set_train_mode(loop.model, cfg.freeze_bn)
    improved = update_best(run.best, metrics, loop.step, "step")
    run.history.append(metrics)
    loop.running = dict(_NO_RUNNING)
    run.save(lambda: loop.payload(metrics), improved)
    if progress is not None:
        progress("val_end", metrics=metrics)

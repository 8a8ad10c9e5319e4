"""The training-run scaffold both networks' train stages use (completion, stereo): the run folder's checks,
resume, the model config, init-from, thread setup, best/last tracking, history, progress and the run record.

A stage builds a `TrainingRun` (folder and resume checks, nothing written), sets the model up through it
(`model_config`, `init_model`, `restore`), calls `accept()` once everything it reads is known to fit (only then
is `resolved_config.yaml` written, atomically, with the manifest's start), then `save()` after each
validation and `finish()` at the end. Under torchrun only rank 0 writes; the others wait at barriers.
See docs/architecture.md for the run-folder contract.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from pydantic import BaseModel

from sempnbv_cli.errors import ConfigError, InputError
from sempnbv_cli.io.atomic import write_json
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.models.checkpoint import CheckpointKind
from sempnbv_cli.models.weights import plain, torch_load
from sempnbv_cli.training.distributed import (
    DistContext,
    barrier,
    launch_env,
    local_batch_size,
    process_group,
    shard_bounds,
)

#: Progress callback: progress(event, **info); the events are each stage's (see its module docstring).
Progress = Callable[..., None]
#: Config fields of every training stage a resumed run may change (they do not change what is computed).
RUN_LEVEL = ("threads", "workers", "device")


@dataclass(frozen=True)
class RunKind:
    """What differs between the two training stages' run folders."""

    stage: str                           # config section and manifest stage, e.g. "completion_train"
    checkpoint: CheckpointKind
    resume_may_change: tuple[str, ...]   # besides RUN_LEVEL
    unit: str                            # what `best` counts: "epoch" or "step"


@dataclass
class TrainResult:
    """Where a training run left its outputs, and its summary (`best_at`: the epoch or step of `best`)."""

    out_dir: Path
    last: Path
    best: Path | None
    steps: int
    best_metric: str
    best_value: float | None
    best_at: int | None
    unit: str
    history: list[dict] = field(default_factory=list)
    epochs_done: int | None = None

    @property
    def best_epoch(self) -> int | None:
        return self.best_at if self.unit == "epoch" else None

    @property
    def best_step(self) -> int | None:
        return self.best_at if self.unit == "step" else None


def launch(cfg: BaseModel, inner: Callable[..., TrainResult], progress: Progress | None) -> TrainResult:
    """Run `inner(dctx, device, progress)` in a process group (one process, or every rank under torchrun, where
    only rank 0 reports progress). The global batch is checked first: a config error on every rank, before any
    collective."""
    local_batch_size(cfg.batch_size, launch_env())
    with process_group(cfg.device) as (dctx, dev):
        return inner(dctx, dev, progress if dctx.is_main else None)


def check_resume(kind: RunKind, ckpt: dict, cfg: BaseModel, path: Path) -> None:
    """Refuse a resume whose config differs from the run's beyond the fields that may change. A field the
    checkpoint's config lacks (written before the field existed) counts as its default."""
    defaults = type(cfg)().model_dump(mode="json")
    old = defaults | {"init_from": ckpt.get("init_from")} | (ckpt.get("train_config") or {})
    may_change = RUN_LEVEL + kind.resume_may_change
    diff = [f"{k} ({old.get(k)!r} → {v!r})" for k, v in cfg.model_dump(mode="json").items()
            if k not in may_change and old.get(k) != v]
    if diff:
        raise ConfigError(f"{path}: --resume with a config that differs from the run's in {', '.join(diff)}; "
                          f"only {', '.join(may_change)} may change (or use another --out)")


def update_best(best: dict, metrics: dict, at: int, unit: str) -> bool:
    """Take `metrics[best['metric']]` as the new best (at epoch/step `at`) when it is finite and lower."""
    value = metrics.get(best["metric"])
    improved = value is not None and math.isfinite(value) and (best["value"] is None or value < best["value"])
    if improved:
        best.update(value=value, **{unit: at})
    return improved


class TrainingRun:
    """One training run in `out`: checks on construction, writes only after `accept()`."""

    def __init__(self, kind: RunKind, cfg: BaseModel, data: Path, out: Path, dctx: DistContext, resume: bool,
                 best_metric: str):
        self.kind, self.cfg, self.data, self.out, self.dctx, self.resume = kind, cfg, data, out, dctx, resume
        self.last_path, self.best_path = out / "last.pt", out / "best.pt"
        if not resume and self.last_path.exists():
            raise InputError(f"{out}: already holds a training run (last.pt); pass --resume to continue it or "
                             "choose another --out")
        if resume and not self.last_path.exists():
            raise InputError(f"{self.last_path}: checkpoint not found, nothing to resume (drop --resume to start)")
        self.ckpt = kind.checkpoint.load_checkpoint(self.last_path) if resume else None
        if self.ckpt is not None:
            check_resume(kind, self.ckpt, cfg, self.last_path)
        self.history: list[dict] = []
        self.best: dict = {"metric": best_metric, "value": None, kind.unit: None}
        self.record: RunRecord | None = None
        self.mcfg: Any = None
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S%z")

    def model_config(self, expected: Any) -> Any:
        """The model config of the run: `expected` (this version's config of cfg.model); a resumed run's
        checkpoint must hold the same, else the resume is refused (it would quietly finish another model)."""
        if self.ckpt is not None:
            stored = self.kind.checkpoint.model_config_from_plain(self.ckpt["model_config"], str(self.last_path))
            changed = [f.name for f in dataclasses.fields(stored)
                       if getattr(stored, f.name) != getattr(expected, f.name)]
            if changed:
                raise ConfigError(f"{self.last_path}: --resume: the run's {self.cfg.model!r} model differs from this "
                                  f"version's in {', '.join(changed)}; finish it with the version that started it, "
                                  "or choose another --out")
        self.mcfg = expected
        return expected

    def init_model(self, model: torch.nn.Module) -> None:
        """Load the resumed run's weights, or `cfg.init_from`'s for a new run (a foreign layout accepted)."""
        ck = self.kind.checkpoint
        if self.ckpt is not None:
            ck.load_weights(model, self.ckpt["model_state"], str(self.last_path))
        elif self.cfg.init_from is not None:
            src = str(self.cfg.init_from)
            ck.load_weights(model, ck.extract_state_dict(torch_load(src), src), src)

    def restore(self, opt: torch.optim.Optimizer, sched: Any) -> dict | None:
        """Optimiser, scheduler, history and best of the resumed run (its checkpoint, or None for a new run)."""
        if self.ckpt is not None:
            opt.load_state_dict(self.ckpt["optimizer"])
            sched.load_state_dict(self.ckpt["scheduler"])
            self.history = list(self.ckpt.get("history", []))
            self.best = dict(self.ckpt.get("best", self.best))
        return self.ckpt

    def accept(self) -> None:
        """The run is accepted: rank 0 starts its record (resolved_config.yaml) and notes what it reads."""
        if not self.dctx.is_main:
            return
        self.record = RunRecord(self.out, self.kind.stage, self.cfg, self.cfg.seed)
        self.record.started = self.started
        self.record.add_input(self.data)
        if self.cfg.init_from is not None and self.ckpt is None:
            self.record.add_input(self.cfg.init_from)

    def payload(self, model: torch.nn.Module, opt: torch.optim.Optimizer, sched: Any, step: int, metrics: dict,
                **extra: Any) -> dict:
        """The checkpoint dict of the current state (`extra`: the stage's own entries)."""
        init_from = self.cfg.init_from if self.ckpt is None else self.ckpt.get("init_from")
        return {"model_name": self.cfg.model, "model_config": plain(self.mcfg), "model_state": model.state_dict(),
                "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "step": step,
                "train_config": self.cfg.model_dump(mode="json"), "metrics": metrics, "best": dict(self.best),
                "history": list(self.history), "world_size": self.dctx.world_size,
                "init_from": str(init_from) if init_from is not None else None, **extra}

    def save(self, payload: Callable[[], dict], improved: bool = False, history: bool = True) -> None:
        """Rank 0 writes last.pt (and best.pt when `improved`, history.json with `history`); all ranks wait."""
        if self.dctx.is_main:
            data = payload()
            self.kind.checkpoint.save_checkpoint(self.last_path, data)
            if improved:
                self.kind.checkpoint.save_checkpoint(self.best_path, data)
            if history:
                write_json(self.out / "history.json", self.history)
        barrier(self.dctx)

    def val_start(self, progress: Progress | None, n_pairs: int) -> None:
        if progress is not None:
            lo, hi = shard_bounds(n_pairs, self.dctx)
            progress("val_start", pairs=hi - lo)

    def finish(self, model: torch.nn.Module, device: torch.device, step: int, epochs_done: int | None = None,
               **extra: Any) -> TrainResult:
        """Rank 0 writes the manifest (outputs, model, best, device, world size, `extra`); every rank returns the
        result."""
        if self.record is not None:
            for p in (self.last_path, self.best_path, self.out / "history.json"):
                if p.exists():
                    self.record.add_output(p)
            n_params = sum(p.numel() for p in model.parameters())
            if epochs_done is not None:
                extra = {"epochs_done": epochs_done} | extra
            self.record.finish(model=self.cfg.model, model_config=plain(self.mcfg), parameters=n_params,
                               device=str(device), **extra, steps=step, best=self.best,
                               world_size=self.dctx.world_size)
        barrier(self.dctx)
        best = self.best_path if self.best_path.exists() else None
        return TrainResult(self.out, self.last_path, best, step, self.best["metric"], self.best["value"],
                           self.best.get(self.kind.unit), self.kind.unit, self.history, epochs_done)

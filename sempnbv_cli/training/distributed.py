"""Multi-process (DDP) training plumbing for `train-completion` and `train-stereo` under `torchrun`.

`torchrun --nproc_per_node N …` starts N copies of the command with WORLD_SIZE, RANK and LOCAL_RANK (and
MASTER_ADDR / MASTER_PORT) in the environment; without them (or with WORLD_SIZE 1) everything here is a
no-op and training runs exactly as a single process. Process group: gloo on CPU, nccl when the device is
CUDA (then each process uses cuda:LOCAL_RANK).

Semantics kept by the training loops: `batch_size` is the global batch, each rank takes a contiguous slice of
every global batch (`shard`), gradients are averaged by DistributedDataParallel, and the BatchNorm layers
normalise with the statistics of the whole global batch (`GlobalBatchNorm*`, what torch's SyncBatchNorm does
on GPUs only), so N processes with B/N pairs each take the steps of one process with B pairs (up to float
summation order).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import timedelta
from typing import Any, TypeVar

import torch
import torch.distributed as dist
from torch import nn

from sempnbv_cli.errors import ConfigError, InputError
from sempnbv_cli.training.common import resolve_device

T = TypeVar("T")
#: The environment variables torchrun sets for every process it starts.
LAUNCH_VARS = ("WORLD_SIZE", "RANK", "LOCAL_RANK")
#: Collective timeout: long enough for rank 0 to write a large checkpoint while the others wait.
TIMEOUT = timedelta(minutes=60)


@dataclass(frozen=True)
class DistContext:
    """This process's place in the run: rank in [0, world_size), the local rank (its GPU on a node) and the
    device its collectives use (CPU tensors for gloo, cuda:LOCAL_RANK for nccl)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    @property
    def is_main(self) -> bool:
        """Rank 0: the process that writes the run folder and reports progress."""
        return self.rank == 0

    @property
    def active(self) -> bool:
        """More than one process: collectives are needed."""
        return self.world_size > 1


def launch_env(environ: Mapping[str, str] | None = None) -> DistContext:
    """The DistContext described by torchrun's variables in `environ` (default os.environ); a single process
    when WORLD_SIZE is absent. An InputError for incomplete or malformed values."""
    env = os.environ if environ is None else environ
    if "WORLD_SIZE" not in env:
        return DistContext()
    missing = [k for k in LAUNCH_VARS if k not in env]
    if missing:
        raise InputError(f"environment: WORLD_SIZE is set but {', '.join(missing)} is not; launch the command with "
                         "torchrun (or set WORLD_SIZE, RANK and LOCAL_RANK together)")
    try:
        world, rank, local = (int(env[k]) for k in LAUNCH_VARS)
    except ValueError:
        raise InputError("environment: WORLD_SIZE, RANK and LOCAL_RANK must be integers, got "
                         + ", ".join(f"{k}={env[k]!r}" for k in LAUNCH_VARS)) from None
    if world < 1 or not 0 <= rank < world or local < 0:
        raise InputError(f"environment: RANK {rank}, LOCAL_RANK {local} and WORLD_SIZE {world}: expected "
                         "0 ≤ RANK < WORLD_SIZE and LOCAL_RANK ≥ 0")
    return DistContext(rank, world, local)


def rank_device(device: str, ctx: DistContext) -> torch.device:
    """The torch device of this process: `device` itself for a single process; cpu, or cuda:LOCAL_RANK for
    `cuda`, under torchrun (an explicit `cuda:k` would put every process on one GPU: refused)."""
    if not ctx.active:
        return resolve_device(device)
    dev = resolve_device(device)
    if dev.type != "cuda":
        return dev
    if dev.index is not None:
        raise InputError(f"--device {device}: under torchrun pass --device cuda; process k uses cuda:LOCAL_RANK")
    if ctx.local_rank >= torch.cuda.device_count():
        raise InputError(f"--device cuda: LOCAL_RANK {ctx.local_rank} but this machine has "
                         f"{torch.cuda.device_count()} CUDA device(s)")
    return torch.device("cuda", ctx.local_rank)


@contextmanager
def process_group(device: str) -> Iterator[tuple[DistContext, torch.device]]:
    """(context, torch device) of this process; under torchrun the default process group is initialised
    (gloo on CPU, nccl on CUDA) for the duration and destroyed afterwards, unless it already existed."""
    ctx = launch_env()
    dev = rank_device(device, ctx)
    if not ctx.active:
        yield ctx, dev
        return
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    ctx = DistContext(ctx.rank, ctx.world_size, ctx.local_rank, dev if dev.type == "cuda" else torch.device("cpu"))
    created = not dist.is_initialized()
    if created:
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo", timeout=TIMEOUT)
    if dist.get_world_size() != ctx.world_size or dist.get_rank() != ctx.rank:
        raise InputError(f"process group of rank {dist.get_rank()}/{dist.get_world_size()} does not match the "
                         f"environment's RANK {ctx.rank}, WORLD_SIZE {ctx.world_size}")
    try:
        yield ctx, dev
    finally:
        if created:
            dist.destroy_process_group()


def local_batch_size(batch_size: int, ctx: DistContext) -> int:
    """Pairs per process of a global batch of `batch_size`; a ConfigError unless the world size divides it."""
    if batch_size % ctx.world_size:
        raise ConfigError(f"batch_size {batch_size}: the global batch must be divisible by the {ctx.world_size} "
                         f"processes of this torchrun (set batch_size to a multiple of {ctx.world_size})")
    return batch_size // ctx.world_size


def shard_bounds(n: int, ctx: DistContext) -> tuple[int, int]:
    """[lo, hi) of this rank's contiguous share of n items; shares differ by at most one item, rank order."""
    return ctx.rank * n // ctx.world_size, (ctx.rank + 1) * n // ctx.world_size


def shard(items: Sequence[T], ctx: DistContext) -> list[T]:
    """This rank's contiguous slice of `items` (`shard_bounds`); all of them for a single process."""
    lo, hi = shard_bounds(len(items), ctx)
    return list(items[lo:hi])


def all_reduce_sum(values: Sequence[float] | torch.Tensor, ctx: DistContext) -> torch.Tensor:
    """Element-wise sum over the ranks of `values`, float64 on the CPU (the values themselves for one process)."""
    t = torch.as_tensor(values, dtype=torch.float64).detach().clone()
    if not ctx.active:
        return t.cpu()
    t = t.to(ctx.device)
    dist.all_reduce(t)
    return t.cpu()


def all_gather_objects(obj: T, ctx: DistContext) -> list[T]:
    """[obj of rank 0, obj of rank 1, …] (picklable objects), on every rank."""
    if not ctx.active:
        return [obj]
    out: list[Any] = [None] * ctx.world_size
    dist.all_gather_object(out, obj)
    return out


def broadcast_object(obj: T, ctx: DistContext, src: int = 0) -> T:
    """Rank `src`'s `obj` on every rank (the argument of the other ranks is ignored)."""
    if not ctx.active:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=src)
    return box[0]


def barrier(ctx: DistContext) -> None:
    """Wait until every rank arrives here (no-op for one process)."""
    if ctx.active:
        dist.barrier(device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)


class _AllReduceSum(torch.autograd.Function):
    """Sum over the ranks with a gradient: the gradient of a sum of the ranks' inputs is the sum of the ranks'
    output gradients (torch.distributed.nn's version is deprecated)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        y = x.clone()
        dist.all_reduce(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        g = grad.contiguous().clone()
        dist.all_reduce(g)
        return g


class _GlobalStatistics:
    """BatchNorm whose training-mode statistics are those of the global batch: per-channel sums, then the
    squared deviations from the global mean, are summed over the ranks (two passes: the head BatchNorm of
    the completion model sees features with a variance ≈ 1e-8 of their square mean, where E[x²] − E[x]²
    would cancel). Running statistics follow torch's update (unbiased variance, momentum or cumulative).
    Outside training, with `sync` off, or without an active process group it is the plain BatchNorm."""

    sync = True

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not (self.training and self.sync and dist.is_initialized() and dist.get_world_size() > 1):
            return super().forward(x)
        self._check_input_dim(x)
        dims = [0, *range(2, x.ndim)]
        shape = [1, -1] + [1] * (x.ndim - 2)
        local = torch.cat([x.sum(dims), x.new_tensor([x.numel() / x.shape[1]])])
        total = _AllReduceSum.apply(local)
        count = total[-1]
        mean = total[:-1] / count
        var = _AllReduceSum.apply(((x - mean.view(shape)) ** 2).sum(dims)) / count
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)
                factor = 1.0 / float(self.num_batches_tracked) if self.momentum is None else self.momentum
                n = float(count)
                self.running_mean.mul_(1 - factor).add_(factor * mean.detach())
                self.running_var.mul_(1 - factor).add_(factor * var.detach() * (n / max(n - 1, 1.0)))
        y = (x - mean.view(shape)) * torch.rsqrt(var.view(shape) + self.eps)
        if self.affine:
            y = y * self.weight.view(shape) + self.bias.view(shape)
        return y


class GlobalBatchNorm1d(_GlobalStatistics, nn.BatchNorm1d):
    """nn.BatchNorm1d with the statistics of the global batch under DDP (`_GlobalStatistics`)."""


class GlobalBatchNorm2d(_GlobalStatistics, nn.BatchNorm2d):
    """nn.BatchNorm2d with the statistics of the global batch under DDP (`_GlobalStatistics`)."""


class GlobalBatchNorm3d(_GlobalStatistics, nn.BatchNorm3d):
    """nn.BatchNorm3d with the statistics of the global batch under DDP (`_GlobalStatistics`)."""


_GLOBAL = {nn.BatchNorm1d: GlobalBatchNorm1d, nn.BatchNorm2d: GlobalBatchNorm2d, nn.BatchNorm3d: GlobalBatchNorm3d}


def use_global_batchnorm(model: nn.Module) -> int:
    """Make every BatchNorm{1,2,3}d of `model` a GlobalBatchNorm in place; returns how many. The class is swapped
    on the existing modules, so parameters, buffers, state-dict keys and isinstance checks are unchanged."""
    n = 0
    for m in model.modules():
        cls = _GLOBAL.get(type(m))
        if cls is not None:
            m.__class__ = cls
            n += 1
    return n


@contextmanager
def local_batchnorm(model: nn.Module) -> Iterator[None]:
    """Within the block the GlobalBatchNorms of `model` use this process's batch only (a pass that one rank, or
    every rank on the same data, runs alone: no collectives)."""
    mods = [m for m in model.modules() if isinstance(m, _GlobalStatistics)]
    for m in mods:
        m.sync = False
    try:
        yield
    finally:
        for m in mods:
            m.sync = True


def wrap_model(model: nn.Module, ctx: DistContext) -> nn.Module:
    """The module to train: `model` itself for one process; else DistributedDataParallel around it (already on
    its device) with global-batch BatchNorm. Parameters that take no gradient in a step (e.g. a frozen ranker)
    keep a None gradient as in a single process. Keep `model` for state dicts, validation and saving."""
    if not ctx.active:
        return model
    use_global_batchnorm(model)
    ids = [ctx.device.index] if ctx.device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids, find_unused_parameters=True)

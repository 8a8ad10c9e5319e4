"""Learning-rate and BatchNorm-momentum schedules (docs/completion.md), and AdamW parameter groups."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch


def lr_factor(schedule: str, step: int, steps_per_epoch: int, epochs: int, warmup_epochs: float = 0.0,
              min_lr_ratio: float = 0.02) -> float:
    """Multiplier of the peak lr at optimiser step `step` (0-based).

    - `pointr`: upstream PoinTr, stepped per epoch: max(0.9^(epoch/21), 0.02) with epoch = step // steps_per_epoch
      (continuous exponent, no warm-up; `warmup_epochs` and `min_lr_ratio` are ignored).
    - `cosine`: linear warm-up over `warmup_epochs` (from 1/warm-up-steps), then a cosine from 1 down to
      `min_lr_ratio` at the end of `epochs`, per step.
    - `constant`: the same warm-up, then 1."""
    spe = max(int(steps_per_epoch), 1)
    if schedule == "pointr":
        return max(0.9 ** ((step // spe) / 21), 0.02)
    warm = int(round(warmup_epochs * spe))
    if step < warm:
        return (step + 1) / warm
    if schedule == "constant":
        return 1.0
    if schedule != "cosine":
        raise ValueError(f"unknown lr schedule {schedule!r}")
    total = max(epochs * spe - warm, 1)
    t = min(max(step - warm, 0) / total, 1.0)
    return min_lr_ratio + (1.0 - min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * t))


def make_scheduler(optimizer: torch.optim.Optimizer, schedule: str, steps_per_epoch: int, epochs: int,
                   warmup_epochs: float, min_lr_ratio: float) -> torch.optim.lr_scheduler.LambdaLR:
    """A LambdaLR stepped once per optimiser step with `lr_factor` (its state dict is plain data)."""
    def f(step: int) -> float:
        return lr_factor(schedule, step, steps_per_epoch, epochs, warmup_epochs, min_lr_ratio)
    return torch.optim.lr_scheduler.LambdaLR(optimizer, f)


def bn_momentum(epoch: int) -> float:
    """Upstream PoinTr BatchNorm momentum (PyTorch convention) at `epoch`: max(0.9·0.5^(epoch/21), 0.01)."""
    return max(0.9 * 0.5 ** (epoch / 21), 0.01)


def set_bn_momentum(model: torch.nn.Module, momentum: float) -> None:
    """Set the momentum of every BatchNorm layer of `model`."""
    for m in model.modules():
        if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
            m.momentum = momentum


def param_groups(model: torch.nn.Module, weight_decay: float,
                 no_decay: Callable[[str, torch.Tensor], bool] | None = None) -> list[dict]:
    """AdamW groups as upstream `builder.add_weight_decay`: no decay for biases and 1-D parameters (norm
    weights), `weight_decay` for the rest; frozen parameters are left out."""
    rule = no_decay or (lambda name, p: p.ndim <= 1 or name.endswith(".bias"))
    decay, plain = [], []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        (plain if rule(name, p) else decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": plain, "weight_decay": 0.0}]

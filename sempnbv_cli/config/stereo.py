"""Typed config of the stereo-training stage (`stereo_train` section; docs/stereo.md)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from sempnbv_cli.config.train_common import TrainRunFields


class StereoTrainConfig(TrainRunFields):
    """IGEV-family training and evaluation: model size, optimisation (AdamW + OneCycle as upstream), crops,
    augmentation, validation, threads.

    Defaults suit a short CPU run of the `tiny` model; the paper's fine-tuning protocol is `model: paper,
    steps: 6000, batch_size: 40, lr: 3e-4, weight_decay: 1e-5` from a SceneFlow-trained checkpoint."""

    model: Literal["tiny", "paper"] = Field("tiny", description="stereo model config (STEREO_CONFIGS): "
                                            "tiny (CPU, 2.1 M parameters) or paper (Selective-IGEV-shaped, 13.1 M)")
    steps: int = Field(1000, ge=1, le=10_000_000, description="optimiser steps in total")
    batch_size: int = Field(2, ge=1, le=1024, description="crops per optimisation step")
    lr: float = Field(2e-4, gt=0, le=1.0, description="peak (OneCycle max) learning rate of AdamW")
    weight_decay: float = Field(1e-5, ge=0, le=1.0, description="AdamW weight decay (all parameters, upstream)")
    pct_start: float = Field(0.01, gt=0, lt=1, description="OneCycle: fraction of the schedule spent warming up")
    schedule_extra_steps: int = Field(100, ge=0, description="OneCycle runs over steps + this (upstream: 100), so "
                                      "the lr never reaches its floor")
    clip_grad_norm: float = Field(1.0, ge=0, description="gradient-norm clip; 0 disables clipping")
    crop_hw: tuple[int, int] = Field((128, 256), description="training crop height, width, px (multiples of 32)")
    train_iters: int | None = Field(None, ge=1, le=64, description="GRU iterations in training (null: the model's)")
    valid_iters: int | None = Field(None, ge=1, le=128, description="GRU iterations in validation/evaluation "
                                    "(null: the model's)")
    loss_gamma: float = Field(0.9, gt=0, le=1.0, description="sequence-loss decay, adjusted to γ^(15/(N−1))")
    freeze_bn: bool = Field(False, description="keep the 2-D BatchNorms in eval mode while training, as upstream "
                            "does when fine-tuning; from scratch their identity statistics leave the context net "
                            "unnormalised and its activations explode within ~100 steps, saturating the GRU gates")
    brightness: float = Field(0.4, ge=0, lt=1, description="brightness jitter: factor in [1 − b, 1 + b]")
    contrast: float = Field(0.4, ge=0, lt=1, description="contrast jitter: factor in [1 − c, 1 + c]")
    saturation: tuple[float, float] = Field((0.0, 1.4), description="saturation factor range")
    gamma: tuple[float, float] = Field((0.9, 1.1), description="gamma range (1, 1 disables)")
    asymmetric_prob: float = Field(0.2, ge=0, le=1, description="probability of jittering left and right "
                                   "independently")
    y_jitter_px: int = Field(0, ge=0, le=8, description="move the right crop up/down by up to this many px "
                             "(imperfect rectification); 0 disables")
    val_every: int = Field(250, ge=1, description="validate (val EPE on full images) every k steps and at the end")
    val_pairs: int = Field(16, ge=0, le=100_000, description="validation pairs: the file's val split if it has "
                           "one, else held out from train by whole scenes; 0: no validation")
    save_every: int = Field(100, ge=1, description="write last.pt every k steps (and at every validation)")
    seed: int = Field(0, ge=0, description="seed of model init, data order, crops and augmentation")
    init_from: str | None = Field(None, description="initial weights: another stereo checkpoint (fine-tuning, e.g. "
                                  "generic → plants); not read when resuming. null: random init")

    @model_validator(mode="after")
    def _check(self) -> StereoTrainConfig:
        h, w = self.crop_hw
        if h < 32 or w < 32 or h % 32 or w % 32:
            raise ValueError(f"crop_hw {list(self.crop_hw)}: height and width must be multiples of 32, ≥ 32")
        for name in ("saturation", "gamma"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{name} {[lo, hi]}: expected 0 ≤ low ≤ high")
        if self.gamma[0] <= 0:
            raise ValueError("gamma: the low end must be > 0")
        return self

"""Typed config of the completion-training stage (`completion_train` section; docs/completion.md), also read by
eval-completion for its threads, seed and device."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from sempnbv_cli.config.train_common import TrainRunFields

PairClass = Literal["whole", "stem", "leaf", "flower"]


class CompletionTrainConfig(TrainRunFields):
    """AdaPoinTr training and evaluation: model size, optimisation, schedule, validation, threads, data.

    Defaults suit a short CPU run of the `tiny` model (cosine with warm-up, a higher LR than the paper's);
    the paper's PCN settings are `model: paper, epochs: 600, batch_size: 16, lr: 1e-4, schedule: pointr`."""

    model: Literal["tiny", "paper"] = Field("tiny", description="completion model config (COMPLETION_CONFIGS): "
                                            "tiny (CPU, ≈1.8 M parameters) or paper (AdaPoinTr PCN, 32.5 M)")
    epochs: int = Field(5, ge=1, le=100000, description="epochs in total (a resumed run continues to this)")
    batch_size: int = Field(8, ge=1, le=1024, description="pairs per optimisation step")
    lr: float = Field(5e-4, gt=0, le=1.0, description="peak learning rate of AdamW")
    schedule: Literal["cosine", "pointr", "constant"] = Field(
        "cosine", description="cosine: linear warm-up then cosine decay to lr·min_lr_ratio, per step; "
        "pointr: lr·max(0.9^(epoch/21), 0.02) per epoch as upstream PoinTr; constant: lr after the warm-up")
    warmup_epochs: float = Field(0.5, ge=0, le=1000, description="linear warm-up length (cosine/constant), epochs")
    min_lr_ratio: float = Field(0.02, ge=0, le=1.0, description="final lr / lr of the cosine schedule")
    weight_decay: float = Field(5e-4, ge=0, le=1.0, description="AdamW decay, not applied to biases and 1-D params")
    clip_grad_norm: float = Field(10.0, ge=0, description="gradient-norm clip; 0 disables clipping")
    val_every: int = Field(1, ge=1, description="validate (val CD-l1 of the dense output) every k epochs and last")
    val_max_pairs: int | None = Field(None, ge=1, description="validate on k val pairs, evenly spread (speed)")
    seed: int = Field(0, ge=0, description="seed of model init, data order, partial choice, mirroring, jitter")
    init_from: str | None = Field(None, description="initial weights: a sempnbv completion checkpoint or an official "
                                  "AdaPoinTr .pth ({'base_model': ...}); not read when resuming. null: random init")
    chamfer_subsample: int | None = Field(
        None, ge=256, description="training Chamfer on this many random points of GT and dense prediction "
        "(speed); evaluation always uses all points. null: all points")
    mirror: bool = Field(True, description="random mirroring augmentation of partial and GT together")
    classes: tuple[PairClass, ...] = Field(("whole", "stem", "leaf", "flower"),
                                           description="pair classes to train/evaluate on (one: an individual model)")

    @model_validator(mode="after")
    def _check(self) -> CompletionTrainConfig:
        if not self.classes:
            raise ValueError("classes must name at least one of whole, stem, leaf, flower")
        if len(set(self.classes)) != len(self.classes):
            raise ValueError(f"classes has duplicates: {list(self.classes)}")
        return self

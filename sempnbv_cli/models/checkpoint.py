"""The training-checkpoint format of both networks, parametrised by kind (completion, stereo).

A checkpoint is one dict of plain data and tensors only, so that `models.weights.torch_load` reads it with
torch.load(weights_only=True), the only way this package loads checkpoints:

    format ("sempnbv.<kind>_checkpoint"), format_version, package_version, model_name, model_config (the
    model's config dataclass as plain data, tuples as lists), model_state (state dict), optimizer, scheduler
    (state dicts), step (optimiser steps done), train_config (the stage config as plain data), metrics, best
    ({"metric", "value", "epoch" | "step"}), history (list of metric dicts), world_size, init_from; the
    completion kind adds epoch and rng ({"seed", "torch"}), the stereo kind running (the running means since
    the last validation).

`CheckpointKind.export_weights` keeps the inference subset (no optimiser state) for shipping. The layout of
each network's files is described in docs/completion.md and docs/stereo.md.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from sempnbv_cli import __version__
from sempnbv_cli.errors import InputError
from sempnbv_cli.models.weights import mismatch_message, require_state_dict, torch_load, torch_save

FORMAT_VERSION = 1
REQUIRED = ("model_name", "model_config", "model_state")


@dataclass(frozen=True)
class CheckpointKind:
    """What differs between the completion and the stereo checkpoints: the format name, the model-config
    dataclass, the keys foreign weight files keep their state dict under, and the one-line hints of errors."""

    kind: str
    #: "module:Class" of the model-config dataclass (imported when needed: the models import this module)
    config_class: str
    #: Keys of a foreign file (official weights) that hold its state dict, tried in order.
    state_keys: tuple[str, ...]
    expected_state: str
    foreign_hint: str
    mismatch_hint: str
    inference_keys: tuple[str, ...]
    #: Accept upstream Conv1d/Conv2d kernels (O, I, 1[, 1]) where the model has a Linear (O, I).
    squeeze_singleton: bool = False

    @property
    def format(self) -> str:
        return f"sempnbv.{self.kind}_checkpoint"

    def api(self) -> tuple[Callable[..., Any], ...]:
        """The functions a network's checkpoint module exports: (model_config_from_plain, save_checkpoint,
        load_checkpoint, extract_state_dict, load_weights, export_weights), bound to this kind."""
        return (self.model_config_from_plain, self.save_checkpoint, self.load_checkpoint, self.extract_state_dict,
                self.load_weights, self.export_weights)

    def model_config_from_plain(self, data: Any, source: str = "checkpoint") -> Any:
        """The model config from its plain form (lists back to tuples where the field's default is a tuple);
        InputError for unknown fields or bad values."""
        module, _, name = self.config_class.partition(":")
        cls = getattr(importlib.import_module(module), name)
        if not isinstance(data, dict):
            raise InputError(f"{source}: model_config is {type(data).__name__}, expected a mapping")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise InputError(f"{source}: model_config has unknown field(s) {', '.join(unknown)} "
                             "(written by another version of sempnbv?)")
        kwargs = {name: _tuples(value) if isinstance(_default(fields[name]), tuple) else value
                  for name, value in data.items()}
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as e:
            raise InputError(f"{source}: invalid model_config: {e}") from None

    def save_checkpoint(self, path: str | Path, payload: dict) -> Path:
        """Write `payload` (`format`, `format_version`, `package_version` are added) atomically, with the same
        bytes for the same content wherever it is written."""
        data = {"format": self.format, "format_version": FORMAT_VERSION, "package_version": __version__, **payload}
        return torch_save(path, data)

    def load_checkpoint(self, path: str | Path, map_location: str | torch.device = "cpu") -> dict:
        """One of our training checkpoints of this kind (best.pt / last.pt), validated; InputError says what is
        wrong."""
        p = Path(path)
        data = torch_load(p, map_location)
        if not isinstance(data, dict):
            raise InputError(f"{p}: checkpoint holds a {type(data).__name__}, expected a dict")
        fmt = data.get("format")
        if fmt != self.format:
            if isinstance(fmt, str) and fmt.startswith("sempnbv.") and fmt.endswith("_checkpoint"):
                other = fmt.removeprefix("sempnbv.").removesuffix("_checkpoint")
                raise InputError(f"{p}: a {other} checkpoint, not a {self.kind} one")
            if any(k in data for k in self.state_keys):
                raise InputError(f"{p}: {self.foreign_hint}")
            keys = ", ".join(sorted(map(str, data))[:8])
            raise InputError(f"{p}: not a sempnbv {self.kind} checkpoint (keys: {keys})")
        if data.get("format_version") != FORMAT_VERSION:
            raise InputError(f"{p}: checkpoint format_version {data.get('format_version')} is not supported "
                             f"(expected {FORMAT_VERSION})")
        missing = [k for k in REQUIRED if k not in data]
        if missing:
            raise InputError(f"{p}: checkpoint lacks {', '.join(missing)}")
        state = data["model_state"]
        if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
            raise InputError(f"{p}: checkpoint model_state is not a state dict of tensors")
        return data

    def extract_state_dict(self, data: Any, source: str = "checkpoint") -> dict[str, torch.Tensor]:
        """The model state dict of ours, of a foreign file ({state_key: sd}) or of a bare state dict, with a
        DataParallel `module.` prefix stripped."""
        sd = data
        if isinstance(data, dict) and data.get("format") == self.format:
            sd = data.get("model_state")
        elif isinstance(data, dict):
            sd = next((data[k] for k in self.state_keys if isinstance(data.get(k), dict)), data)
        return require_state_dict(sd, data, source, self.expected_state)

    def load_weights(self, model: torch.nn.Module, state: dict[str, torch.Tensor], source: str = "checkpoint") -> None:
        """Load `state` into `model` strictly; mismatches raise an InputError listing missing / unexpected /
        misshaped keys."""
        own = model.state_dict()
        fixed, bad_shape = {}, []
        for k, v in state.items():
            if k in own and tuple(v.shape) != tuple(own[k].shape):
                if self.squeeze_singleton and v.numel() == own[k].numel() and _squeezed(v) == _squeezed(own[k]):
                    v = v.reshape(own[k].shape)
                else:
                    bad_shape.append(f"{k} {tuple(v.shape)} vs model {tuple(own[k].shape)}")
            fixed[k] = v
        problem = mismatch_message(own, fixed, bad_shape)
        if problem:
            raise InputError(f"{source}: weights do not fit the {self.kind} model ({problem}); {self.mismatch_hint}")
        model.load_state_dict(fixed, strict=True)

    def export_weights(self, src: str | Path, dst: str | Path) -> Path:
        """Copy a training checkpoint without optimiser, scheduler, RNG state and history (≈ 1/3 of the size:
        the file to ship); it can no longer be resumed."""
        data = self.load_checkpoint(src)
        kept = {k: data[k] for k in self.inference_keys if k in data}
        return self.save_checkpoint(dst, kept | {"exported_from": str(src)})


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else None


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def _squeezed(t: torch.Tensor) -> tuple[int, ...]:
    return tuple(s for s in t.shape if s != 1)

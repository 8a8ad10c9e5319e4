"""Stereo checkpoints: our training format and safe loading (the completion checkpoints' approach).

Our format (`FORMAT`) is one dict of plain data and tensors only, loaded with `torch.load(..., weights_only=True)`:

    format, format_version, package_version, model_name, model_config (IGEVConfig as plain data),
    model_state (state dict), optimizer, scheduler (state dicts), step (optimiser steps done),
    train_config (StereoTrainConfig as plain data), metrics (the latest validation), best ({"metric", "value",
    "step"}), history (list of per-validation metric dicts), init_from.

`extract_state_dict` also accepts `{"model": state_dict}`, `{"state_dict": …}` and bare state dicts with a
DataParallel `module.` prefix (the upstream IGEV files); these only load into a network of the same layout, which
the official Selective-IGEV checkpoints are not (see `igev.py`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from sempnbv_cli import __version__
from sempnbv_cli.errors import InputError
from sempnbv_cli.models.stereo.config import IGEVConfig
from sempnbv_cli.models.weights import mismatch_message, require_state_dict, torch_load, torch_save

FORMAT = "sempnbv.stereo_checkpoint"
FORMAT_VERSION = 1
REQUIRED = ("model_name", "model_config", "model_state")

__all__ = ["FORMAT", "FORMAT_VERSION", "export_weights", "extract_state_dict", "load_checkpoint", "load_weights",
           "model_config_from_plain", "save_checkpoint"]


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def model_config_from_plain(data: Any, source: str = "checkpoint") -> IGEVConfig:
    """IGEVConfig from its plain form (lists back to tuples); InputError for unknown fields or bad values."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: model_config is {type(data).__name__}, expected a mapping")
    names = {f.name for f in dataclasses.fields(IGEVConfig)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise InputError(f"{source}: model_config has unknown field(s) {', '.join(unknown)} "
                         "(written by another version of sempnbv?)")
    try:
        return IGEVConfig(**{k: _tuples(v) for k, v in data.items()})
    except (TypeError, ValueError) as e:
        raise InputError(f"{source}: invalid model_config: {e}") from None


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write `payload` (our format; `format`, `format_version`, `package_version` are added) atomically."""
    data = {"format": FORMAT, "format_version": FORMAT_VERSION, "package_version": __version__, **payload}
    return torch_save(path, data)


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """One of our stereo checkpoints (best.pt / last.pt), validated; InputError says what is wrong."""
    p = Path(path)
    data = torch_load(p, map_location)
    if not isinstance(data, dict):
        raise InputError(f"{p}: checkpoint holds a {type(data).__name__}, expected a dict")
    if data.get("format") != FORMAT:
        if data.get("format") == "sempnbv.completion_checkpoint":
            raise InputError(f"{p}: a completion checkpoint, not a stereo one")
        keys = ", ".join(sorted(map(str, data))[:8])
        raise InputError(f"{p}: not a sempnbv stereo checkpoint (keys: {keys}); weights of another layout "
                         "need --init-from")
    if data.get("format_version") != FORMAT_VERSION:
        raise InputError(f"{p}: checkpoint format_version {data.get('format_version')} is not supported "
                         f"(expected {FORMAT_VERSION})")
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise InputError(f"{p}: checkpoint lacks {', '.join(missing)}")
    if not isinstance(data["model_state"], dict) or not all(isinstance(v, torch.Tensor)
                                                            for v in data["model_state"].values()):
        raise InputError(f"{p}: checkpoint model_state is not a state dict of tensors")
    return data


def extract_state_dict(data: Any, source: str = "checkpoint") -> dict[str, torch.Tensor]:
    """The model state dict of ours, of {"model"|"state_dict": sd} or of a bare state dict, `module.` stripped."""
    if isinstance(data, dict) and data.get("format") == FORMAT:
        sd = data.get("model_state")
    elif isinstance(data, dict) and isinstance(data.get("model"), dict):
        sd = data["model"]
    elif isinstance(data, dict) and isinstance(data.get("state_dict"), dict):
        sd = data["state_dict"]
    else:
        sd = data
    return require_state_dict(sd, data, source, "a sempnbv stereo checkpoint or a state dict")


def load_weights(model: torch.nn.Module, state: dict[str, torch.Tensor], source: str = "checkpoint") -> None:
    """Load `state` into `model` strictly; mismatches raise an InputError listing missing / unexpected /
    misshaped keys."""
    own = model.state_dict()
    bad_shape = [f"{k} {tuple(v.shape)} vs model {tuple(own[k].shape)}" for k, v in state.items()
                 if k in own and tuple(v.shape) != tuple(own[k].shape)]
    problem = mismatch_message(own, state, bad_shape)
    if problem:
        raise InputError(f"{source}: weights do not fit the stereo model ({problem}); is it a checkpoint "
                         "of another --model?")
    model.load_state_dict(state, strict=True)


#: Entries `export_weights` keeps: what inference needs, plus provenance.
INFERENCE_KEYS = ("model_name", "model_config", "model_state", "step", "train_config", "metrics", "best", "init_from")


def export_weights(src: str | Path, dst: str | Path) -> Path:
    """Copy a training checkpoint without optimiser and scheduler state or history (≈ 1/3 of the size: the
    file to ship for `load_stereo_predictor`); it can no longer be resumed."""
    data = load_checkpoint(src)
    return save_checkpoint(dst, {k: data[k] for k in INFERENCE_KEYS if k in data} | {"exported_from": str(src)})

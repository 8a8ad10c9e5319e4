"""Completion checkpoints: our training format, the official AdaPoinTr layout, safe loading.

Our format (`FORMAT`) is one dict of plain data and tensors only, so that it loads with
`torch.load(..., weights_only=True)` (the only way this package loads checkpoints):

    format, format_version, package_version, model_name, model_config (asdict, tuples as lists),
    model_state (state dict), optimizer, scheduler (state dicts), epoch (epochs completed), step (optimiser
    steps done), train_config (CompletionTrainConfig as plain data), rng ({"seed", "torch"}), metrics (this
    epoch's), best ({"metric", "value", "epoch"}), history (list of per-epoch metric dicts).

The official AdaPoinTr files (`ckpt-best.pth`, `AdaPoinTr_PCN.pth`; reference/completion.md §7) hold
{"base_model": state_dict, "optimizer", "epoch", "metrics", "best_metrics"}, possibly with `module.` key
prefixes (DataParallel); `extract_state_dict` accepts them, `{"model": ...}` and bare state dicts.
`export_weights` writes the inference-only subset (no optimiser state) for shipping.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from sempnbv_cli import __version__
from sempnbv_cli.errors import InputError
from sempnbv_cli.models.weights import mismatch_message, require_state_dict, torch_load, torch_save

FORMAT = "sempnbv.completion_checkpoint"
FORMAT_VERSION = 1
REQUIRED = ("model_name", "model_config", "model_state")


def model_config_from_plain(data: dict, source: str = "checkpoint"):
    """AdaPoinTrConfig from its plain form; lists become tuples where the field's default is a tuple."""
    from sempnbv_cli.models.completion import AdaPoinTrConfig

    if not isinstance(data, dict):
        raise InputError(f"{source}: model_config is {type(data).__name__}, expected a mapping")
    fields = {f.name: f for f in dataclasses.fields(AdaPoinTrConfig)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise InputError(f"{source}: model_config has unknown field(s) {', '.join(unknown)} "
                         "(written by another version of sempnbv?)")
    kwargs = {}
    for name, value in data.items():
        f = fields[name]
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        kwargs[name] = _tuples(value) if isinstance(default, tuple) else value
    try:
        return AdaPoinTrConfig(**kwargs)
    except (TypeError, ValueError) as e:
        raise InputError(f"{source}: invalid model_config: {e}") from None


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write `payload` (our format; `format`, `format_version`, `package_version` are added) atomically."""
    data = {"format": FORMAT, "format_version": FORMAT_VERSION, "package_version": __version__, **payload}
    return torch_save(path, data)


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """One of our training checkpoints (best.pt / last.pt), validated; InputError says what is wrong."""
    p = Path(path)
    data = torch_load(p, map_location)
    if not isinstance(data, dict):
        raise InputError(f"{p}: checkpoint holds a {type(data).__name__}, expected a dict")
    if data.get("format") != FORMAT:
        if "base_model" in data or "model" in data:
            raise InputError(f"{p}: an official AdaPoinTr checkpoint (weights only, no model config); "
                             "use it with --init-from, or Completer.from_checkpoint(path, model='paper')")
        raise InputError(f"{p}: not a sempnbv completion checkpoint (keys: {', '.join(sorted(map(str, data))[:8])})")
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
    """The model state dict of ours, an official AdaPoinTr checkpoint ({"base_model"} or {"model"}) or a
    bare state dict, with a DataParallel `module.` prefix stripped."""
    if isinstance(data, dict) and data.get("format") == FORMAT:
        sd = data.get("model_state")
    elif isinstance(data, dict) and isinstance(data.get("base_model"), dict):
        sd = data["base_model"]
    elif isinstance(data, dict) and isinstance(data.get("model"), dict):
        sd = data["model"]
    else:
        sd = data
    return require_state_dict(sd, data, source, "{'base_model': state_dict} as in official AdaPoinTr "
                              "checkpoints, or a sempnbv checkpoint")


def load_weights(model: torch.nn.Module, state: dict[str, torch.Tensor], source: str = "checkpoint") -> None:
    """Load `state` into `model` strictly. Upstream Conv1d/Conv2d kernels (O, I, 1[, 1]) are squeezed where
    the model has a Linear (O, I). Mismatches raise an InputError listing missing / unexpected / misshaped keys."""
    own = model.state_dict()
    fixed, bad_shape = {}, []
    for k, v in state.items():
        if k in own and tuple(v.shape) != tuple(own[k].shape):
            if v.numel() == own[k].numel() and tuple(s for s in v.shape if s != 1) == \
                    tuple(s for s in own[k].shape if s != 1):
                v = v.reshape(own[k].shape)
            else:
                bad_shape.append(f"{k} {tuple(v.shape)} vs model {tuple(own[k].shape)}")
        fixed[k] = v
    problem = mismatch_message(own, fixed, bad_shape)
    if problem:
        raise InputError(f"{source}: weights do not fit the model ({problem}); official AdaPoinTr "
                         "weights fit only the 'paper' config")
    model.load_state_dict(fixed, strict=True)


#: Entries `export_weights` keeps: what inference needs, plus provenance.
INFERENCE_KEYS = ("model_name", "model_config", "model_state", "epoch", "step", "train_config", "metrics", "best")


def export_weights(src: str | Path, dst: str | Path) -> Path:
    """Copy a training checkpoint without optimiser, scheduler, RNG state and history (≈ 1/3 of the size:
    the file to ship for `Completer.from_checkpoint`); it can no longer be resumed."""
    data = load_checkpoint(src)
    return save_checkpoint(dst, {k: data[k] for k in INFERENCE_KEYS if k in data} | {"exported_from": str(src)})

"""Checkpoint plumbing shared by the completion and stereo models: safe loading and byte-reproducible atomic
saving of a file, plain-data conversion of configs, picking and validating the state dict, and a one-line account
of weights that do not fit a model."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path
from typing import Any

import torch

from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import atomic_path


def require_state_dict(sd: Any, data: Any, source: str, expected: str) -> dict[str, torch.Tensor]:
    """`sd` as a non-empty {name: tensor} with DataParallel's `module.` prefix stripped; else an InputError
    naming `source`, what was `expected` and the keys `data` (the loaded file) holds."""
    if not isinstance(sd, dict) or not sd or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        keys = ", ".join(sorted(map(str, data))[:8]) if isinstance(data, dict) else type(data).__name__
        raise InputError(f"{source}: no model state dict found (expected {expected}; found {keys})")
    return {(k[len("module."):] if k.startswith("module.") else k): v for k, v in sd.items()}


def mismatch_message(own: dict[str, torch.Tensor], state: dict[str, Any], bad_shape: list[str]) -> str | None:
    """'2 missing: a, b; 1 shape mismatch: …' for the keys of `state` against the model's `own` state dict (at
    most three names per kind), or None when they fit."""
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    parts = []
    for label, items in (("missing", missing), ("unexpected", unexpected), ("shape mismatch", bad_shape)):
        if items:
            more = f" (+{len(items) - 3} more)" if len(items) > 3 else ""
            parts.append(f"{len(items)} {label}: {', '.join(items[:3])}{more}")
    return "; ".join(parts) or None


def plain(obj: Any) -> Any:
    """Dataclasses / tuples / numpy scalars → dicts, lists and Python scalars (weights_only-safe)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        obj = dataclasses.asdict(obj)
    if hasattr(obj, "model_dump"):
        obj = obj.model_dump(mode="json")
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, torch.Tensor):
        return obj.item()
    return obj


def torch_save(path: str | Path, obj: Any) -> Path:
    """torch.save `obj` to `path` atomically, with the same bytes (and SHA-256) for the same content wherever it
    is written. Saving through a file handle matters: given a path, torch names the zip's records after the file
    name, here a random temporary one."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        torch.save(obj, f)
    return Path(path)


def torch_load(path: str | Path, map_location: str | torch.device = "cpu") -> Any:
    """`torch.load(path, weights_only=True)` with an InputError for a missing, corrupt or unsafe file."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: checkpoint not found")
    if not _looks_like_torch_file(p):
        raise InputError(f"{p}: not a PyTorch checkpoint (neither a torch zip archive nor a pickle; wrong file?)")
    try:
        return torch.load(p, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        refused = [ln.strip() for ln in str(e).splitlines() if "unsupported global" in ln.lower()]
        if refused:
            what = refused[0].split(" was not", 1)[0].removeprefix("WeightsUnpickler error: ")
            raise InputError(f"{p}: checkpoint holds Python objects that weights_only loading refuses "
                             f"({what}); only plain-data checkpoints are accepted") from None
        raise InputError(f"{p}: not a readable checkpoint (corrupt or truncated?): {first}") from None
    except Exception as e:  # torch.load of arbitrary bytes raises anything from IndexError to RuntimeError
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"{p}: not a readable checkpoint (corrupt or truncated?): {first}") from None


def _looks_like_torch_file(path: Path) -> bool:
    """Whether `path` starts like a torch.save file: a zip archive (torch ≥ 1.6) or a pickle (the legacy
    format starts with protocol opcode 0x80). Random bytes would otherwise reach the unpickler, whose complaint
    reads as if the file held Python objects."""
    with open(path, "rb") as f:
        head = f.read(4)
    return head.startswith(b"PK") or head[:1] == b"\x80"

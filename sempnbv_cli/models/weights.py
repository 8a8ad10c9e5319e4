"""State-dict plumbing shared by the completion and stereo checkpoints: pick and validate the state dict of a
loaded file, and describe why weights do not fit a model, in one line."""

from __future__ import annotations

from typing import Any

import torch

from sempnbv_cli.errors import InputError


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

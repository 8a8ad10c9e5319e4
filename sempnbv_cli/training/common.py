"""Plumbing shared by the training stages (completion, stereo): seeds derived from integer parts and the
torch device named by `--device`."""

from __future__ import annotations

import numpy as np
import torch

from sempnbv_cli.errors import InputError


def derive_seed(*parts: int) -> int:
    """A 63-bit seed from integer parts (SeedSequence hashing: independent streams per tuple)."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1, np.uint64)[0] >> np.uint64(1))


def resolve_device(device: str) -> torch.device:
    """`cpu` or `cuda[:k]`; an InputError when CUDA is asked for but unavailable."""
    if device not in ("cpu",) and not device.startswith("cuda"):
        raise InputError(f"--device {device!r}: expected cpu or cuda")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"--device {device}: this torch build or machine has no CUDA device")
    return torch.device(device)

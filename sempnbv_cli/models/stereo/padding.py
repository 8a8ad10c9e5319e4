"""Pad images to a multiple of 32 for the network and crop its output back (upstream `InputPadder`)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


class InputPadder:
    """Replicate-pads (…, H, W) tensors to multiples of `divis_by`, the extra rows/columns split evenly between
    both sides (the odd one at the bottom/right); `unpad` crops a padded-size tensor back to (…, H, W)."""

    def __init__(self, shape_hw: tuple[int, ...], divis_by: int = 32):
        h, w = int(shape_hw[-2]), int(shape_hw[-1])
        if h < 1 or w < 1 or divis_by < 1:
            raise ValueError(f"InputPadder: invalid image size {h}×{w} or divisor {divis_by}")
        self.hw = (h, w)
        ph, pw = (-h) % divis_by, (-w) % divis_by
        self.pad_lrtb = (pw // 2, pw - pw // 2, ph // 2, ph - ph // 2)

    @property
    def padded_hw(self) -> tuple[int, int]:
        l, r, t, b = self.pad_lrtb
        return self.hw[0] + t + b, self.hw[1] + l + r

    def pad(self, *tensors: torch.Tensor) -> list[torch.Tensor]:
        """Each (B,C,H,W) tensor padded to `padded_hw` by edge replication."""
        out = []
        for x in tensors:
            if tuple(x.shape[-2:]) != self.hw:
                raise ValueError(f"InputPadder.pad: tensor of size {tuple(x.shape[-2:])}, expected {self.hw}")
            out.append(F.pad(x, self.pad_lrtb, mode="replicate") if any(self.pad_lrtb) else x)
        return out

    def unpad(self, x: torch.Tensor) -> torch.Tensor:
        """(…, padded H, padded W) → (…, H, W)."""
        if tuple(x.shape[-2:]) != self.padded_hw:
            raise ValueError(f"InputPadder.unpad: tensor of size {tuple(x.shape[-2:])}, expected {self.padded_hw}")
        l, _, t, _ = self.pad_lrtb
        return x[..., t: t + self.hw[0], l: l + self.hw[1]]

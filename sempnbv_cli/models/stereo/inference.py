"""Inference API of the learned stereo network: `load_stereo_predictor(ckpt).predict(left_u8, right_u8)`.

Images are normalised 2·(img/255) − 1, replicate-padded to multiples of 32, run through `valid_iters` GRU
iterations (or `iters`) in eval mode without gradients, and cropped back: a positive left-view disparity
(H,W) float32 in pixels. Checkpoints are read with `torch.load(..., weights_only=True)` only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from sempnbv_cli.errors import InputError
from sempnbv_cli.models.stereo.checkpoint import load_checkpoint, load_weights, model_config_from_plain
from sempnbv_cli.models.stereo.igev import IGEVStereo, build_stereo_model, normalize
from sempnbv_cli.models.stereo.padding import InputPadder
from sempnbv_cli.workers import torch_threads

#: Smallest image side the predictor accepts (one 32-px padding unit).
MIN_SIDE_PX = 32


class StereoPredictor:
    """A stereo network ready for inference: (H,W,3) uint8 left/right → (H,W) float32 disparity, px.

    `iters`: GRU iterations (default: the model's valid_iters). `threads`: torch CPU threads during a call
    (None: leave as is)."""

    def __init__(self, model: IGEVStereo, device: str | torch.device = "cpu", iters: int | None = None,
                 threads: int | None = None, name: str = "model", metadata: dict | None = None):
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.iters = int(iters) if iters is not None else model.cfg.valid_iters
        if self.iters < 1:
            raise InputError(f"iters {iters}: expected ≥ 1")
        self.threads, self.name, self.metadata = threads, name, metadata or {}

    def predict(self, left_u8: np.ndarray, right_u8: np.ndarray) -> np.ndarray:
        """Disparity (H,W) float32 px of a rectified pair of (H,W,3) images (uint8, 0..255)."""
        return self._run(left_u8, right_u8, with_spread=False)

    def predict_with_spread(self, left_u8: np.ndarray, right_u8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(disparity, spread), both (H,W) float32 px: `predict` and the standard deviation of the network's
        initial disparity distribution (large where the match is ambiguous)."""
        return self._run(left_u8, right_u8, with_spread=True)

    def _run(self, left_u8: np.ndarray, right_u8: np.ndarray, with_spread: bool):
        """Check, normalise, pad, run without gradients, crop: disparity, or (disparity, spread)."""
        left, right = np.asarray(left_u8), np.asarray(right_u8)
        if left.ndim != 3 or left.shape[2] != 3 or left.shape != right.shape:
            raise InputError(f"stereo predict: left {left.shape} and right {right.shape}: expected two (H,W,3) "
                             "images of the same size")
        h, w = left.shape[:2]
        if h < MIN_SIDE_PX or w < MIN_SIDE_PX:
            raise InputError(f"stereo predict: image {h}×{w} is smaller than {MIN_SIDE_PX}×{MIN_SIDE_PX} px")
        padder = InputPadder((h, w))
        with torch_threads(self.threads), torch.no_grad():
            tl, tr = (normalize(torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1)[None]).to(self.device)
                      for a in (left, right))
            tl, tr = padder.pad(tl, tr)
            out = self.model(tl, tr, iters=self.iters, test_mode=True, with_spread=with_spread)
            arrays = [padder.unpad(t)[0, 0].float().cpu().numpy() for t in (out if with_spread else (out,))]
            return tuple(arrays) if with_spread else arrays[0]


def load_stereo_predictor(ckpt: str | Path, device: str | torch.device = "cpu", iters: int | None = None,
                          threads: int | None = None) -> StereoPredictor:
    """A StereoPredictor from a sempnbv stereo checkpoint (best.pt / last.pt); InputError for a missing,
    corrupt or mismatched file, or an unavailable device."""
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"device {device}: no CUDA device available")
    data = load_checkpoint(ckpt)
    cfg = model_config_from_plain(data["model_config"], str(ckpt))
    with torch.random.fork_rng(devices=[]):
        model = build_stereo_model(cfg)
    load_weights(model, data["model_state"], str(ckpt))
    meta: dict[str, Any] = {k: data.get(k) for k in ("step", "best", "metrics", "init_from", "train_config")}
    return StereoPredictor(model, dev, iters, threads, name=str(data.get("model_name", "model")), metadata=meta)

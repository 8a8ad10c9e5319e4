"""Inference API of the completion model for the planners: `Completer` (docs/completion.md, inference).

Preprocessing follows the authors' node (`pointr_predict.py`) and PCNv2: FPS (from index 0) to 2,000 points if
the cloud is larger, `UpSamplePoints` to 2,048 (`pcn_upsample`), metres, no rescaling. The one addition is
centring: the training pairs sit within a 10 cm box of the origin (each pair is translated by a random offset
in that box, docs/datasets.md), whereas the planners' clouds are in the world frame, metres away from it; so the
cloud is fed relative to its bounding-box centre c = (min + max) / 2, and c is added back to the prediction.
(The authors subtracted the robot base position instead, which leaves the plant roughly centred too.)

Checkpoints are read with `torch.load(..., weights_only=True)` only: a sempnbv training checkpoint (best.pt /
last.pt, carrying its model config) or an official AdaPoinTr file ({"base_model": state_dict}; `module.`
stripped), which is taken to be the `paper` config unless `model=` says otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sempnbv_cli.datasets.torch_completion import N_INPUT, pcn_upsample
from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.fps import farthest_point_sampling
from sempnbv_cli.models.completion.checkpoint import (
    FORMAT,
    extract_state_dict,
    load_weights,
    model_config_from_plain,
)
from sempnbv_cli.models.weights import torch_load
from sempnbv_cli.workers import torch_threads

#: Inputs larger than this are FPS-downsampled first (paper §III.B, the authors' node).
MAX_INPUT_POINTS = 2000


class Completer:
    """Point-cloud completion for the planners: world-frame partial cloud (N,3) m → dense cloud (P,3) m,
    P = 16,384 for `tiny` and `paper` (the model's num_points, plus its input points with `include_input`).

    Eval mode, no gradients, `threads` torch threads during a call (1 by default: fastest on shared cores).
    Deterministic: the upsampling to 2,048 uses a fresh numpy Generator seeded with `seed` on every call."""

    def __init__(self, model: torch.nn.Module, device: str | torch.device = "cpu", threads: int | None = 1,
                 seed: int = 0, batch_size: int = 8, name: str = "model", metadata: dict | None = None):
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.threads, self.seed, self.batch_size, self.name = threads, int(seed), int(batch_size), name
        self.metadata = metadata or {}

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str | torch.device = "cpu", threads: int | None = 1,
                        model: str | None = None, **kwargs: Any) -> Completer:
        """Load a sempnbv checkpoint (best.pt / last.pt) or an official AdaPoinTr one (then the config
        COMPLETION_CONFIGS[model or 'paper']). InputError for a missing, corrupt or mismatched file."""
        from sempnbv_cli.models.completion import COMPLETION_CONFIGS, build_completion_model

        dev = torch.device(device)
        if dev.type == "cuda" and not torch.cuda.is_available():
            raise InputError(f"device {device}: no CUDA device available")
        data = torch_load(path)
        if isinstance(data, dict) and data.get("format") == FORMAT:
            if "model_config" not in data:
                raise InputError(f"{path}: checkpoint lacks model_config")
            mcfg = model_config_from_plain(data["model_config"], str(path))
            name = str(data.get("model_name", "model"))
            meta = {k: data.get(k) for k in ("epoch", "step", "best", "package_version", "train_config")}
        else:
            name = model or "paper"
            if name not in COMPLETION_CONFIGS:
                raise InputError(f"model {name!r}: expected one of {', '.join(COMPLETION_CONFIGS)}")
            mcfg = COMPLETION_CONFIGS[name]
            meta = {"official": True}
        with torch_threads(threads):
            net = build_completion_model(mcfg)
            load_weights(net, extract_state_dict(data, str(path)), str(path))
        meta["path"] = str(path)
        return cls(net, dev, threads=threads, name=name, metadata=meta, **kwargs)

    @property
    def rebuilt_points(self) -> int:
        """Leading rows of every prediction that the network rebuilt; with the model's `include_input` the rows
        after them are the (centred, upsampled) input points, repeated to `input_points`."""
        return int(self.model.config.num_points)

    def preprocess(self, points_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,3) world-frame points → (model input (2048,3) float32 centred, centre (3,) float64 m).

        FPS to MAX_INPUT_POINTS if larger, subtract the bounding-box centre of the input, upsample to 2,048."""
        xyz = np.asarray(points_xyz, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise InputError(f"completion input: expected (N,3) points, got shape {xyz.shape}")
        if len(xyz) == 0:
            raise InputError("completion input: empty point cloud")
        if not np.isfinite(xyz).all():
            raise InputError("completion input: non-finite coordinates")
        centre = 0.5 * (xyz.min(axis=0) + xyz.max(axis=0))
        if len(xyz) > MAX_INPUT_POINTS:
            xyz = xyz[farthest_point_sampling(xyz, MAX_INPUT_POINTS)]
        local = (xyz - centre).astype(np.float32)
        return pcn_upsample(local, N_INPUT, np.random.default_rng(self.seed)), centre

    def predict(self, points_xyz: np.ndarray, organ: int | None = None) -> np.ndarray:
        """Complete one cloud: (N,3) m, world frame → (P,3) float32 m, world frame. `organ` (the planners'
        completer interface) is not needed: the model was trained on whole plants and organs alike."""
        return self.predict_batch([points_xyz])[0]

    def predict_batch(self, clouds: Sequence[np.ndarray], batch_size: int | None = None) -> list[np.ndarray]:
        """Complete several clouds (each (N_i,3) m), `batch_size` at a time; a list of (P,3) float32 m."""
        prepared = [self.preprocess(c) for c in clouds]
        bs = max(int(batch_size or self.batch_size), 1)
        out: list[np.ndarray] = []
        with torch_threads(self.threads), torch.no_grad():
            self.model.eval()
            for s in range(0, len(prepared), bs):
                chunk = prepared[s: s + bs]
                x = torch.from_numpy(np.stack([p for p, _ in chunk])).to(self.device)
                dense = self.model(x).dense.float().cpu().numpy().astype(np.float64)
                for d, (_, centre) in zip(dense, chunk):
                    out.append((d + centre).astype(np.float32))
        return out

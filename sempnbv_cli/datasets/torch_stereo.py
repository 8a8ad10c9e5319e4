"""A torch Dataset over stereo.h5 (the plant set or the generic set, schema `sempnbv.stereo`) with the
training input pipeline of IGEV / RAFT-Stereo (docs/stereo.md), minus spatial scaling and flips.

Training samples: a random crop (the same window in left, right, disparity and valid; with `y_jitter_px` the
right window moves up or down by a few pixels, simulating imperfect rectification), and photometric jitter
of brightness, contrast, saturation and gamma, applied to the stacked pair except with probability
`asymmetric_prob` (then drawn and applied independently per image). Evaluation samples are the full images, unchanged.

Randomness is a pure function of (seed, epoch, row) (`sample_rng`): the same sample is drawn whatever the
worker count, the order of requests or an interruption and resume. Items may be requested as `ds[i]` (the
epoch set by `set_epoch`) or `ds[(epoch, i)]` (what the training loop's batch sampler does).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from sempnbv_cli.datasets.torch_h5 import H5SplitDataset
from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.pointsets import even_indices
from sempnbv_cli.io.hdf5 import STEREO, decode, open_dataset, split_length

#: ITU-R 601 luma weights (torchvision's grayscale), RGB order.
_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


@dataclass(frozen=True)
class StereoAugment:
    """Photometric and rectification augmentation of training crops. Factors are drawn uniformly:
    brightness in [1 − b, 1 + b], contrast in [1 − c, 1 + c], saturation and gamma in their ranges."""

    brightness: float = 0.4
    contrast: float = 0.4
    saturation: tuple[float, float] = (0.0, 1.4)
    gamma: tuple[float, float] = (0.9, 1.1)
    asymmetric_prob: float = 0.2
    y_jitter_px: int = 0


def sample_rng(seed: int, epoch: int, row: int) -> np.random.Generator:
    """The random stream of training sample `row` in `epoch` ≥ 0."""
    if epoch < 0:
        raise ValueError(f"sample_rng: epoch {epoch} < 0")
    return np.random.default_rng([int(seed), int(epoch), int(row)])


def draw_photometric(aug: StereoAugment, rng: np.random.Generator) -> tuple[float, float, float, float]:
    """(brightness, contrast, saturation, gamma) factors of one image."""
    return (float(rng.uniform(1 - aug.brightness, 1 + aug.brightness)),
            float(rng.uniform(1 - aug.contrast, 1 + aug.contrast)),
            float(rng.uniform(*aug.saturation)), float(rng.uniform(*aug.gamma)))


def apply_photometric(img: np.ndarray, factors: tuple[float, float, float, float]) -> np.ndarray:
    """img (H,W,3) float32 0..255 → brightness × b, contrast about the mean luma, saturation about each pixel's
    luma, gamma 255·(x/255)^g; clipped to 0..255 after each step as torchvision's ColorJitter."""
    b, c, s, g = factors
    x = np.clip(img * b, 0, 255)
    mean = float((x @ _LUMA).mean())
    x = np.clip(mean + c * (x - mean), 0, 255)
    luma = (x @ _LUMA)[..., None]
    x = np.clip(luma + s * (x - luma), 0, 255)
    return (255.0 * (x / 255.0) ** g).astype(np.float32)


def holdout_rows(scenes: list[str], n_val: int, seed: int) -> tuple[list[int], list[int]]:
    """Split rows into (train, val) by whole scenes (pairs of one scene share plants): scenes are taken in a
    seeded random order until they hold ≥ n_val rows; val keeps n_val of them, evenly spread, and the rest of
    those scenes is used for neither, so that no val plant is trained on. n_val 0 → (all rows, [])."""
    if n_val <= 0 or not scenes:
        return list(range(len(scenes))), []
    names = sorted(set(scenes))
    order = np.random.default_rng([int(seed), 7]).permutation(len(names))
    held: set[str] = set()
    count = 0
    for k in order:
        if count >= n_val or len(held) == len(names) - 1:
            break
        held.add(names[k])
        count += sum(1 for s in scenes if s == names[k])
    val_all = [i for i, s in enumerate(scenes) if s in held]
    return [i for i, s in enumerate(scenes) if s not in held], [val_all[k] for k in even_indices(len(val_all), n_val)]


class StereoH5Dataset(H5SplitDataset):
    """Pairs of one split of stereo.h5: {"left", "right" (3,h,w) float32 0..255, "disparity" (1,h,w) float32
    px (left view, 0 where invalid), "valid" (1,h,w) bool, "semantic" (h,w) uint8, "row" int}.

    `rows`: the split's rows to use (default all). `train=True`: random `crop_hw` crops and `augment`
    (required then); `train=False`: full images. The schema is validated here (InputError)."""

    def __init__(self, path: str | Path, split: str, rows: list[int] | None = None, train: bool = False,
                 crop_hw: tuple[int, int] | None = None, augment: StereoAugment | None = None, seed: int = 0):
        super().__init__(path, split)
        self.train, self.seed = train, int(seed)
        self.augment = augment if augment is not None else StereoAugment()
        with open_dataset(self.path, STEREO) as f:
            n = split_length(f, split)
            self.scenes = decode(f[split]["scene"][:]) if n else []
            self.image_hw = tuple(int(v) for v in f[split]["left"].shape[1:3]) if n else (0, 0)
            attrs = dict(f.attrs)
        self.baseline_m = float(attrs["baseline_m"]) if "baseline_m" in attrs else None
        self.fx_px = float(np.asarray(attrs["K"])[0, 0]) if "K" in attrs else None
        #: the set's own disparity search for SGBM (real photographs), else None (fx·B / min depth)
        self.search_range_px = int(attrs["search_range_px"]) if "search_range_px" in attrs else None
        title = attrs.get("title")
        self.title = (title.decode() if isinstance(title, bytes) else str(title)) if title is not None else None
        self.rows = list(range(n)) if rows is None else [int(r) for r in rows]
        if any(r < 0 or r >= n for r in self.rows):
            raise InputError(f"{self.path}: rows outside the {split} split's {n} pairs")
        if train:
            if crop_hw is None:
                raise InputError("StereoH5Dataset: train=True needs crop_hw")
            ch, cw = crop_hw
            h, w = self.image_hw
            if n and (ch + 2 * self.augment.y_jitter_px > h or cw > w):
                raise InputError(f"{self.path}: crop {ch}×{cw} px (+ y-jitter {self.augment.y_jitter_px}) does not "
                                 f"fit the {h}×{w} images; choose a smaller crop_hw")
        self.crop_hw = crop_hw

    def read(self, i: int) -> dict[str, np.ndarray]:
        """Raw arrays of item i: left, right (H,W,3) uint8, disparity (H,W) float32, valid (H,W) bool,
        semantic (H,W) uint8."""
        return self.read_row(i, ("left", "right", "disparity", "valid", "semantic"))

    def __getitem__(self, key: int | tuple[int, int]) -> dict:
        epoch, i = key if isinstance(key, tuple) else (self.epoch, key)
        raw = self.read(i)
        row = self.rows[i]
        left = raw["left"].astype(np.float32)
        right = raw["right"].astype(np.float32)
        disp = np.asarray(raw["disparity"], np.float32)
        valid = np.asarray(raw["valid"], bool)
        semantic = np.asarray(raw["semantic"], np.uint8)
        if self.train:
            rng = sample_rng(self.seed, epoch, row)
            (ch, cw), (h, w) = self.crop_hw, left.shape[:2]
            j = self.augment.y_jitter_px
            y0 = int(rng.integers(j, h - ch - j + 1))
            x0 = int(rng.integers(0, w - cw + 1))
            y1 = y0 + (int(rng.integers(-j, j + 1)) if j > 0 else 0)
            left, disp = left[y0:y0 + ch, x0:x0 + cw], disp[y0:y0 + ch, x0:x0 + cw]
            valid, semantic = valid[y0:y0 + ch, x0:x0 + cw], semantic[y0:y0 + ch, x0:x0 + cw]
            right = right[y1:y1 + ch, x0:x0 + cw]
            factors = draw_photometric(self.augment, rng)
            if rng.random() < self.augment.asymmetric_prob:
                left, right = apply_photometric(left, factors), apply_photometric(right, draw_photometric(
                    self.augment, rng))
            else:
                # jitter the stacked pair, as upstream: one contrast mean, so equal colours stay equal
                left, right = np.split(apply_photometric(np.concatenate([left, right], 0), factors), 2, axis=0)

        def chw(a: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1)))

        return {"left": chw(left), "right": chw(right),
                "disparity": torch.from_numpy(np.ascontiguousarray(disp))[None],
                "valid": torch.from_numpy(np.ascontiguousarray(valid))[None],
                "semantic": torch.from_numpy(np.ascontiguousarray(semantic)), "row": row}

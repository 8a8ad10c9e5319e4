"""A tiny synthetic stereo.h5: exactly rectified pairs of a textured background plane and a textured
foreground band, with known left-view disparities (two depths, so no constant predictor fits them)."""

from pathlib import Path

import numpy as np

from sempnbv_cli.io.hdf5 import STEREO, H5Writer

#: Disparities of the background plane and the foreground band, px.
BACKGROUND_PX, FOREGROUND_PX = 6.0, 14.0


def _texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Blurred random RGB noise (H,W,3) uint8: matchable at every pixel."""
    import cv2

    noise = rng.uniform(0, 255, (h, w, 3)).astype(np.float32)
    return np.clip(cv2.GaussianBlur(noise, (0, 0), 1.0) * 1.6 - 76, 0, 255).astype(np.uint8)


def synthetic_pair(rng: np.random.Generator, h: int = 64, w: int = 128) -> dict[str, np.ndarray]:
    """One pair: right(x) = left(x + d) for a background at BACKGROUND_PX and a vertical band (semantic 2,
    "leaf") at FOREGROUND_PX; the background strip the band hides in the right view is marked invalid."""
    pad = int(FOREGROUND_PX) + 2
    bg, fg = _texture(rng, h, w + pad), _texture(rng, h, w + pad)
    db, df = int(BACKGROUND_PX), int(FOREGROUND_PX)
    x0 = int(rng.integers(w // 4, w // 2))
    x1 = x0 + int(rng.integers(w // 6, w // 3))
    left, right = bg[:, :w].copy(), bg[:, db:db + w].copy()
    left[:, x0:x1] = fg[:, x0:x1]
    right[:, x0 - df:x1 - df] = fg[:, x0:x1]
    disparity = np.full((h, w), BACKGROUND_PX, np.float32)
    disparity[:, x0:x1] = FOREGROUND_PX
    valid = np.ones((h, w), bool)
    cols = np.arange(w)
    # background pixels whose right-view match lies under the band are occluded
    occluded = (cols - db >= x0 - df) & (cols - db < x1 - df) & ((cols < x0) | (cols >= x1))
    valid[:, occluded] = False
    disparity[~valid] = 0.0
    semantic = np.zeros((h, w), np.uint8)
    semantic[:, x0:x1] = 2
    return {"left": left, "right": right, "disparity": disparity, "valid": valid, "semantic": semantic}


def write_stereo(path: Path, counts: dict[str, int] | None = None, h: int = 64, w: int = 128,
                 seed: int = 0) -> Path:
    """Write a synthetic stereo.h5 at `path`; counts = pairs per split (default train 4, test 2), two pairs
    per scene."""
    rng = np.random.default_rng(seed)
    fx = 0.42636 * w
    K = np.array([[fx, 0, w / 2], [0, fx, h / 2], [0, 0, 1]])
    attrs = {"baseline_m": 0.0381, "K": K, "width_px": w, "height_px": h, "camera": "rpi-cam3-wide"}
    with H5Writer(path, STEREO, "synthetic", attrs) as wr:
        for split, n in (counts or {"train": 4, "test": 2}).items():
            if n == 0:
                continue
            pairs = [synthetic_pair(rng, h, w) for _ in range(n)]
            rows = {k: np.stack([p[k] for p in pairs]) for k in pairs[0]}
            rows["scene"] = np.array([f"{split}_{i // 2}" for i in range(n)], dtype="S40")
            rows["T_world_cam"] = np.repeat(np.eye(4)[None], n, axis=0)
            wr.append(split, rows)
    return Path(path)


def micro_config():
    """A 0.4 M-parameter IGEV config for fast tests (max_disp 32 covers the synthetic disparities)."""
    from sempnbv_cli.models.stereo.config import IGEVConfig

    return IGEVConfig(
        max_disp=32, backbone_stem=8,
        backbone=(((1, 8, 1, 1),), ((2, 16, 1, 2),), ((2, 16, 1, 2),), ((2, 24, 1, 2),), ((2, 32, 1, 2),)),
        stem_channels=(8, 16), hourglass_channels=(8, 16, 16), context_channels=(16, 16, 16, 24, 24, 24),
        context_strides=(2, 1, 2, 1), hidden_dim=16, gru_levels=2, gru_type="conv", motion_channels=(16, 16, 16),
        disp_head_hidden=16, spx_channels=8, train_iters=3, valid_iters=4)

"""A tiny synthetic completion.h5 with the real shapes (16,384-point GT, 8 × 2,000-point partials)."""

from pathlib import Path

import numpy as np

from sempnbv_cli.io.hdf5 import COMPLETION, H5Writer

#: Pair classes per split of the synthetic file.
SPLIT_CLASSES = {"train": ("whole", "leaf", "stem", "flower"), "val": ("whole", "leaf"),
                 "test": ("whole", "leaf", "stem", "flower")}


def synthetic_pairs(classes, rng, n_complete=16384, n_partial=2000):
    """Rows of pairs: GT = an ellipsoid shell (≈ 4 × 3 × 6 cm) at a random offset in the 10 cm box;
    partial k = the GT points facing view direction k, FPS-free random subset of 300..n_partial points."""
    m = len(classes)
    complete = np.zeros((m, n_complete, 3), np.float32)
    partial = np.zeros((m, 8, n_partial, 3), np.float32)
    count = np.zeros((m, 8), np.int32)
    offset = rng.uniform(-0.05, 0.05, (m, 3)).astype(np.float32)
    for i in range(m):
        u = rng.normal(size=(n_complete, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        complete[i] = u * np.array([0.04, 0.03, 0.06]) + offset[i]
        for k in range(8):
            a = 2 * np.pi * k / 8
            facing = np.flatnonzero(u @ np.array([np.cos(a), np.sin(a), 0.3]) > 0.2)
            n = int(rng.integers(300, n_partial + 1))
            sel = rng.choice(facing, size=min(n, len(facing)), replace=False)
            count[i, k] = len(sel)
            partial[i, k, : len(sel)] = complete[i, sel]
    return {
        "complete": complete, "complete_semantic": np.full((m, n_complete), 2, np.uint8),
        "partial": partial, "partial_semantic": np.full((m, 8, n_partial), 2, np.uint8), "partial_count": count,
        "class": np.array(classes, dtype="S8"), "species": np.array(["taro"] * m, dtype="S40"),
        "model_id": np.array([f"taro#{i}" for i in range(m)], dtype="S48"),
        "scene": np.array(["synthetic"] * m, dtype="S40"), "instance": np.arange(1, m + 1, dtype=np.uint16),
        "offset": offset,
    }


def write_synthetic(path: Path, split_classes=None, seed: int = 0, **kw) -> Path:
    """Write the synthetic completion.h5 at `path` (splits and classes: SPLIT_CLASSES by default)."""
    rng = np.random.default_rng(seed)
    with H5Writer(path, COMPLETION, "synthetic") as w:
        for split, classes in (split_classes or SPLIT_CLASSES).items():
            if classes:
                w.append(split, synthetic_pairs(list(classes), rng, **kw))
    return Path(path)

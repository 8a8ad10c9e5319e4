"""Qualitative completion figure: input partial, prediction and ground truth for one pair per species."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sempnbv_cli.datasets.inspect import cloud_panel
from sempnbv_cli.io.atomic import write_png
from sempnbv_cli.io.hdf5 import COMPLETION, decode, open_dataset

#: Points drawn per cloud (a random subset; scatter plots of 16,384 points per panel are slow and no clearer).
DRAW_POINTS = 4000


def pick_pairs(data: str | Path, split: str = "test", cls: str = "whole") -> list[tuple[str, int]]:
    """(species, row) of the first `cls` pair of each species in `split`, species in file order."""
    with open_dataset(data, COMPLETION) as f:
        g = f[split]
        if len(g["class"]) == 0:
            return []
        classes, species = decode(g["class"][:]), decode(g["species"][:])
    seen: dict[str, int] = {}
    for row, (c, s) in enumerate(zip(classes, species)):
        if c == cls and s not in seen:
            seen[s] = row
    return list(seen.items())


def prediction_figure(completer, data: str | Path, out: str | Path, split: str = "test", cls: str = "whole",
                      seed: int = 0) -> Path | None:
    """A PNG with one row per species: partial 0 (the model input), the prediction, the ground truth, all in
    the dataset frame at the same scale, side view. None when the split has no `cls` pairs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = pick_pairs(data, split, cls)
    if not pairs:
        return None
    rng = np.random.default_rng(seed)
    fig = plt.figure(figsize=(9, 2.6 * len(pairs)))
    with open_dataset(data, COMPLETION) as f:
        g = f[split]
        for r, (species, row) in enumerate(pairs):
            n = int(g["partial_count"][row][0])
            partial, gt = g["partial"][row][0][:n], g["complete"][row]
            pred = completer.predict(partial)
            lo, hi = gt.min(axis=0), gt.max(axis=0)
            for c, (xyz, name, colour) in enumerate([(partial, f"input ({n} pts)", "#555555"),
                                                     (pred, f"prediction ({len(pred)})", "#1b7837"),
                                                     (gt, f"ground truth ({len(gt)})", "#2166ac")]):
                if len(xyz) > DRAW_POINTS:
                    xyz = xyz[rng.choice(len(xyz), DRAW_POINTS, replace=False)]
                cloud_panel(fig, (len(pairs), 3, 3 * r + c + 1), xyz, colour, lo, hi,
                            f"{species}: {name}" if c == 0 else name, elev=20.0, point_size=0.4, fontsize=8)
    fig.tight_layout()
    out = write_png(out, fig, dpi=80)
    plt.close(fig)
    return out

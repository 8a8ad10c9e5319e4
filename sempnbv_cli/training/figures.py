"""Qualitative completion figure: input partial, prediction and ground truth for one pair per species."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sempnbv_cli.datasets.inspect import cloud_panel
from sempnbv_cli.io.atomic import write_png
from sempnbv_cli.io.hdf5 import COMPLETION, decode, open_dataset

#: Points drawn per cloud (a random subset; scatter plots of 16,384 points per panel are slow and no clearer).
DRAW_POINTS = 4000
#: Colour of the points the network rebuilt.
PREDICTED = "#1b7837"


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
    """A PNG with one row per species: partial 0 (the model input), the prediction (rebuilt points green, the
    input part of the output grey), the ground truth, all in the dataset frame at the same scale, side view.
    None when the split has no `cls` pairs."""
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
            k = min(completer.rebuilt_points, len(pred))
            if k < len(pred):
                # the rest of the prediction repeats the input: draw the input once, grey, under the rebuilt points
                shown = np.concatenate([partial, pred[:k]])
                shown_colours = np.array(["#999999"] * n + [PREDICTED] * k)
                label = f"prediction ({k:,} rebuilt, green, + input)"
            else:
                shown, shown_colours, label = pred, np.array([PREDICTED] * len(pred)), f"prediction ({len(pred):,})"
            lo, hi = gt.min(axis=0), gt.max(axis=0)
            panels = [(partial, f"input ({n} pts)", np.array(["#555555"] * n)), (shown, label, shown_colours),
                      (gt, f"ground truth ({len(gt):,})", np.array(["#2166ac"] * len(gt)))]
            for c, (xyz, name, colour) in enumerate(panels):
                if len(xyz) > DRAW_POINTS:
                    keep = np.sort(rng.choice(len(xyz), DRAW_POINTS, replace=False))
                    xyz, colour = xyz[keep], colour[keep]
                cloud_panel(fig, (len(pairs), 3, 3 * r + c + 1), xyz, colour, lo, hi,
                            f"{species}: {name}" if c == 0 else name, elev=20.0, point_size=0.4, fontsize=8)
    fig.tight_layout()
    out = write_png(out, fig, dpi=80)
    plt.close(fig)
    return out

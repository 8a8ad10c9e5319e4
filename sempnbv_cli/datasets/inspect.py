"""Looking into dataset files: summary statistics and figures of one sample."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import LABEL_COLORS
from sempnbv_cli.io.atomic import write_png
from sempnbv_cli.io.hdf5 import COMPLETION, SPLITS, decode, open_dataset, require_finite, split_length


def dataset_info(path: str | Path) -> dict:
    """Schema, counts per split (and per class / species for completion) and point or pixel statistics; an
    InputError naming the field and row where the values it reads are NaN or inf (JSON has no NaN)."""
    with open_dataset(path) as f:
        schema = f.attrs["schema"]
        info: dict = {"file": str(path), "schema": schema, "schema_version": int(f.attrs["schema_version"]),
                      "created_by": f.attrs.get("created_by", ""), "config_sha256": f.attrs.get("config_sha256", ""),
                      "splits": {}}
        for s in SPLITS:
            n = split_length(f, s)
            entry: dict = {"count": n}
            if n and schema == COMPLETION.name:
                g = f[s]
                entry["class"] = dict(Counter(decode(g["class"][:])))
                entry["species"] = dict(sorted(Counter(decode(g["species"][:])).items()))
                entry["models"] = len(set(decode(g["model_id"][:])))
                pc = g["partial_count"][:]
                entry["partial_points"] = {"min": int(pc.min()), "mean": round(float(pc.mean()), 1),
                                           "max": int(pc.max())}
                first = g["complete"][0]
                require_finite(first, path, s, "complete", 0)
                require_finite(g["offset"][:], path, s, "offset")
                entry["complete_points"] = int(first.shape[0])
                ext = first.max(axis=0) - first.min(axis=0)
                entry["first_complete_extent_m"] = [round(float(e), 3) for e in ext]
            elif n:
                g = f[s]
                entry["image_hw"] = list(g["left"].shape[1:3])
                k = min(n, 16)
                d, v = g["disparity"][:k], g["valid"][:k]
                require_finite(d, path, s, "disparity")
                entry["valid_fraction"] = round(float(v.mean()), 3)
                entry["disparity_px"] = {"min": round(float(d[v].min()), 2), "median": round(float(np.median(d[v])), 2),
                                         "max": round(float(d[v].max()), 2)} if v.any() else {}
            info["splits"][s] = entry
    return info


def _sample(f, index: int, split: str | None) -> tuple[str, int]:
    """(split, row) of a global index across train, val, test (or within `split`)."""
    if split is not None:
        if index >= split_length(f, split) or index < 0:
            raise InputError(f"--index {index}: split '{split}' has {split_length(f, split)} samples")
        return split, index
    i = index
    for s in SPLITS:
        n = split_length(f, s)
        if 0 <= i < n:
            return s, i
        i -= n
    raise InputError(f"--index {index}: the file has {index - i} samples")


def cloud_panel(fig, position: tuple[int, int, int], xyz: np.ndarray, colours, lo: np.ndarray, hi: np.ndarray,
                title: str, elev: float = 25.0, point_size: float = 0.3, fontsize: int = 9) -> None:
    """One 3-D scatter subplot of xyz (N,3) m at `position` (rows, cols, index), axes fixed to the box lo…hi
    with true aspect ratio, so several panels of one figure share a scale."""
    ax = fig.add_subplot(*position, projection="3d")
    ax.scatter(xyz[:, 0], xyz[:, 1], xyz[:, 2], s=point_size, c=colours, depthshade=False)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo + 1e-6)
    ax.view_init(elev=elev, azim=-60)
    ax.set_title(title, fontsize=fontsize)
    ax.set_axis_off()


def show_sample(path: str | Path, index: int, out: str | Path, split: str | None = None) -> Path:
    """A PNG of one sample: the 8 partials and the complete cloud coloured by organ (completion), or the
    left, right and disparity images (stereo)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open_dataset(path) as f:
        s, i = _sample(f, index, split)
        g = f[s]
        if f.attrs["schema"] == COMPLETION.name:
            title = (f"{decode(g['class'][i:i + 1])[0]} pair of {decode(g['model_id'][i:i + 1])[0]} "
                     f"({s} #{i}, scene {decode(g['scene'][i:i + 1])[0]})")
            complete, csem = g["complete"][i], g["complete_semantic"][i]
            partial, psem, count = g["partial"][i], g["partial_semantic"][i], g["partial_count"][i]
            require_finite(complete, path, s, "complete", i)
            require_finite(partial, path, s, "partial", i)
            fig = plt.figure(figsize=(15, 9))
            lo, hi = complete.min(axis=0), complete.max(axis=0)
            clouds = [(partial[k, :count[k]], psem[k, :count[k]], f"partial {k + 1} ({count[k]} pts)")
                      for k in range(len(count))] + [(complete, csem, f"complete ({len(complete)} pts)")]
            for k, (xyz, sem, name) in enumerate(clouds):
                cloud_panel(fig, (2, 5, k + 1), xyz, LABEL_COLORS[sem] / 255.0, lo, hi, name)
        else:
            title = f"stereo pair ({s} #{i}, scene {decode(g['scene'][i:i + 1])[0]})"
            left, right, disp, valid = g["left"][i], g["right"][i], g["disparity"][i], g["valid"][i]
            require_finite(disp, path, s, "disparity", i)
            fig, axes = plt.subplots(1, 3, figsize=(18, 4.2))
            axes[0].imshow(left)
            axes[0].set_title("left")
            axes[1].imshow(right)
            axes[1].set_title("right")
            shown = np.where(valid, disp, np.nan)
            im = axes[2].imshow(shown, cmap="turbo")
            axes[2].set_title("ground-truth disparity (px), invalid blank")
            fig.colorbar(im, ax=axes[2], fraction=0.03)
            for ax in axes:
                ax.axis("off")
        fig.suptitle(title)
        fig.tight_layout()
        out = write_png(out, fig, dpi=90)
        plt.close(fig)
    return out

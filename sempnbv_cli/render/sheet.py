"""Figures of plants and scenes: the plant contact sheet (like the paper's Fig. 2) and a scene overview."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sempnbv_cli.geometry.types import LABEL_COLORS, LABEL_NAMES, LabeledMesh
from sempnbv_cli.io.atomic import write_png
from sempnbv_cli.render.preview import look_at_rays, ortho_rays, plant_views, shade_hits


def _legend_handles():
    from matplotlib.patches import Patch

    return [Patch(color=LABEL_COLORS[i] / 255, label=LABEL_NAMES[i]) for i in (1, 2, 3)]


def _save(fig, out: Path) -> Path:
    import matplotlib.pyplot as plt

    write_png(out, fig, dpi=100)
    plt.close(fig)
    return out


def contact_sheet(meshes: list[LabeledMesh], titles: list[str], out: str | Path, tile_px: int = 256,
                  cols: int = 6, progress=None) -> Path:
    """One cell per plant: top-down view above a side view, organ-coloured, titled, with its size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(meshes)
    cols = min(cols, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(2 * rows, cols, figsize=(cols * tile_px / 100, 2 * rows * tile_px / 100 + 0.6),
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for k, (mesh, title) in enumerate(zip(meshes, titles)):
        top, side = plant_views(mesh, tile_px)
        r, c = divmod(k, cols)
        h, w = mesh.height_width_m()
        axes[2 * r, c].imshow(top)
        axes[2 * r, c].set_title(title, fontsize=11, fontweight="bold")
        axes[2 * r + 1, c].imshow(side)
        axes[2 * r + 1, c].set_title(f"{h * 100:.0f} × {w * 100:.0f} cm", fontsize=8)
        if progress is not None:
            progress()
    fig.legend(handles=_legend_handles(), loc="lower center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return _save(fig, Path(out))


def scene_overview(meshes: list[LabeledMesh], instances: list[int], names: dict[int, str],
                   plant_xy: dict[int, tuple[float, float]], out: str | Path, title: str = "",
                   size_px: tuple[int, int] = (960, 540)) -> Path:
    """Oblique perspective view and labelled top-down map of a scene, organ-coloured."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo = np.min([m.bounds()[0] for m in meshes], axis=0)
    hi = np.max([m.bounds()[1] for m in meshes], axis=0)
    plants = [m for m, i in zip(meshes, instances) if i > 0]
    plo = np.min([m.bounds()[0] for m in plants], axis=0) if plants else lo
    phi = np.max([m.bounds()[1] for m in plants], axis=0) if plants else hi
    centre = 0.5 * (plo + phi)
    span = float(max(phi[0] - plo[0], phi[1] - plo[1])) + 0.4
    W, H = size_px
    eye = centre + np.array([-0.25 * span, -0.62 * span, 0.42 * span])
    oblique = shade_hits(meshes, look_at_rays(eye, centre, 0.75 * W, size_px), background=(235, 235, 240))
    top_h = int(W * (phi[1] - plo[1] + 0.4) / span)
    top = shade_hits(meshes, ortho_rays(centre, [0, 0, -1], [0, 1, 0], span, (W, top_h)),
                     background=(235, 235, 240))
    fig, axes = plt.subplots(1, 2, figsize=(2 * W / 100, H / 100 + 0.8))
    axes[0].imshow(oblique)
    axes[0].set_title("oblique view")
    axes[1].imshow(top)
    axes[1].set_title("top-down, instance ids")
    px = top.shape[1] / span
    for inst, (x, y) in plant_xy.items():
        u = (x - centre[0]) * px + top.shape[1] / 2
        v = (centre[1] - (y - 0.2)) * px + top.shape[0] / 2  # below the plant, not over it
        axes[1].text(u, v, f"{inst}:{names.get(inst, '')}", fontsize=7, ha="center", va="center",
                     color="white", bbox={"facecolor": "black", "alpha": 0.5, "pad": 1, "lw": 0})
    for ax in axes:
        ax.axis("off")
    fig.legend(handles=_legend_handles(), loc="lower center", ncol=3, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return _save(fig, Path(out))

"""Index of the saved NBV run tables (episodes by planner and by (plant, seed), step curves) and the formatting,
table and figure helpers that the report sections share (reports/nbv.py, reports/budgets.py)."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sempnbv_cli.eval.summary import mean_ci
from sempnbv_cli.io.atomic import write_png

EVEN_8 = "even:11"


@dataclass
class RunTables:
    """Rows of all runs (numbers parsed), first occurrence of each (plant, planner, seed) kept."""

    steps: list[dict]
    episodes: list[dict]
    bounds: list[dict]
    notes: list[str]



def even_count(label: str) -> int | None:
    m = re.fullmatch(r"even:(\d+)", label)
    return int(m.group(1)) if m else None


def fmt_number(x: float, digits: int = 1) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:,.{digits}f}"


def fmt_pct(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:+.2f} %"


def fmt_ci(values, scale: float = 1.0, digits: int = 1) -> str:
    m = mean_ci(np.asarray(values, float) * scale)
    if m.n == 0:
        return "–"
    half = f" ± {fmt_number(m.half_width, digits)}" if math.isfinite(m.half_width) else ""
    return fmt_number(m.mean, digits) + half


def md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def metric_suffixes(rows: list[dict]) -> list[str]:
    keys = rows[0].keys() if rows else []
    return [k.removeprefix("coverage_") for k in keys if re.fullmatch(r"coverage_[\d.]+mm", k)]


class RunData:
    """Index of the episodes: by planner, and by (plant, seed) within a planner."""

    def __init__(self, t: RunTables) -> None:
        self.t = t
        self.planners: list[str] = []
        self.final: dict[str, dict[tuple, dict]] = {}
        for e in t.episodes:
            if e["planner"] not in self.final:
                self.planners.append(e["planner"])
                self.final[e["planner"]] = {}
            self.final[e["planner"]][(e["plant"], e["seed"])] = e
        self.curves: dict[str, dict[tuple, dict[int, dict]]] = {}
        for s in t.steps:
            self.curves.setdefault(s["planner"], {}).setdefault((s["plant"], s["seed"]), {})[s["step"]] = s
        self.suffixes = metric_suffixes(t.episodes)

    def values(self, planner: str, key: str, pairs: Sequence[tuple] | None = None) -> np.ndarray:
        eps = self.final.get(planner, {})
        sel = eps.values() if pairs is None else [eps[p] for p in pairs if p in eps]
        return np.array([e.get(key, math.nan) for e in sel], float)

    def common(self, *planners: str) -> list[tuple]:
        keys = [set(self.final.get(p, {})) for p in planners]
        return sorted(set.intersection(*keys)) if keys else []

    def curve(self, planner: str, key: str) -> tuple[np.ndarray, list]:
        """Per step (0-based): the list of values over episodes."""
        per: dict[int, list[float]] = {}
        for steps in self.curves.get(planner, {}).values():
            for k, r in steps.items():
                per.setdefault(k, []).append(r.get(key, math.nan))
        ks = np.array(sorted(per))
        return ks, [per[k] for k in ks]


def save_figure(fig, path: Path) -> Path:
    return write_png(path, fig, dpi=110, bbox_inches="tight")


def new_figure(nrows: int, ncols: int, size: tuple[float, float]):
    """A figure on the Agg canvas (no pyplot, no global backend), integer ticks on the x axes (image counts)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for ax in axes.flat:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    return fig, axes


def coverage_axes(ax, xlabel: str, voxel: str, title: str) -> None:
    """Label a GT-coverage panel (y: coverage at `voxel`, %), with a light grid and a small legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"GT coverage {voxel} (%)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)


def plot_band(ax, x, groups, label: str, **kw) -> None:
    stats = [mean_ci(g) for g in groups]
    mean = np.array([s.mean for s in stats])
    lo = np.array([s.low if math.isfinite(s.low) else s.mean for s in stats])
    hi = np.array([s.high if math.isfinite(s.high) else s.mean for s in stats])
    (line,) = ax.plot(x, mean, marker="o", ms=3, label=label, **kw)
    ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)

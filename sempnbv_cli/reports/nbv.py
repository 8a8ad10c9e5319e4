"""`sempnbv compare`: planner comparison tables and figures from saved NBV runs only (never re-runs anything).

Reads each run folder's steps.csv, episodes.csv and bounds.csv and writes report.md with PNG figures:
a summary per planner; the paper's Table III analogue (per species, even-space-8 vs WholeNBV-8 vs SemP-NBV-8);
Fig. 6 (even-space with 3 … 40 images against the NBV planners at 8, 2 mm and 5 mm, mean and 95 % CI, and the
per-view efficiency); Fig. 7 (Pred-NBV constant radii against the radius search); Fig. 8 (organ-forced
variants); the oracle curve with the greedy bounds; the budget, views-to-even-8, reconstruction-quality,
organ-aware, completion-ablation and stopping-rule sections (reports/budgets.py); the modelled system time beside
the paper's; the fused clouds. A section without data is left out with a note saying which runs it needs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sempnbv_cli.episodes.results import read_csv
from sempnbv_cli.errors import InputError
from sempnbv_cli.eval.summary import equivalent_views, improvement_pct, mean_ci
from sempnbv_cli.io.atomic import write_text
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.paper_values import PAPER_EQUIVALENT_VIEWS, PAPER_SYSTEM_S, PAPER_TABLE3, PAPER_TABLE3_MEAN_PCT
from sempnbv_cli.plants.library import SPECIES
from sempnbv_cli.reports.budgets import budget_sections
from sempnbv_cli.reports.nbv_tables import (
    EVEN_8,
    RunData,
    RunTables,
    coverage_axes,
    even_count,
    fmt_ci,
    fmt_number,
    fmt_pct,
    md_table,
    new_figure,
    plot_band,
    save_figure,
)

ORGANS = ("stem", "leaf", "flower")
_TEXT = {"plant", "species", "planner", "organ", "system_time", "cloud_ply"}
#: The tables of a run folder that a report reads.
RUN_TABLES = ("steps.csv", "episodes.csv", "bounds.csv")


@dataclass
class Report:
    markdown: Path
    figures: list[Path] = field(default_factory=list)


def _parse(row: dict[str, str]) -> dict:
    out: dict = {}
    for k, v in row.items():
        if k in _TEXT or v is None:
            out[k] = v
            continue
        try:
            f = float(v) if v != "" else math.nan
        except ValueError:
            out[k] = v
            continue
        out[k] = int(f) if k in ("seed", "step", "k", "views") and math.isfinite(f) else f
    return out


def load_runs(runs: Sequence[str | Path]) -> RunTables:
    """Read steps.csv / episodes.csv (required) and bounds.csv (optional) of each run folder."""
    steps, episodes, bounds, notes = [], [], [], []
    seen: set[tuple] = set()
    seen_bounds: set[tuple] = set()
    for run in runs:
        run = Path(run)
        s_path, e_path = run / "steps.csv", run / "episodes.csv"
        if not run.exists():
            raise InputError(f"{run}: not found")
        if not (s_path.is_file() and e_path.is_file()):
            raise InputError(f"{run}: not an NBV run folder (steps.csv and episodes.csv expected)")
        fresh = set()
        for r in map(_parse, read_csv(e_path)):
            key = (r["plant"], r["planner"], r["seed"])
            if key in seen:
                notes.append(f"{run}: episode {'/'.join(map(str, key))} already read from an earlier run; skipped")
                continue
            seen.add(key)
            fresh.add(key)
            r["run"] = str(run)
            episodes.append(r)
        steps += [r for r in map(_parse, read_csv(s_path)) if (r["plant"], r["planner"], r["seed"]) in fresh]
        b_path = run / "bounds.csv"
        if b_path.is_file():
            for r in map(_parse, read_csv(b_path)):
                key = (r["plant"], r["seed"], r["k"])
                if key not in seen_bounds:
                    seen_bounds.add(key)
                    bounds.append(r)
    return RunTables(steps, episodes, bounds, notes)


# --- helpers ------------------------------------------------------------------------------------------------

def _abbr(species: str) -> str:
    info = SPECIES.get(species)
    return info.abbr if info is not None else species


def _name(species: str) -> str:
    info = SPECIES.get(species)
    return info.name if info is not None else species


def _is_organ(label: str) -> bool:
    return label in ORGANS or label.startswith("semp:")


# --- sections ---------------------------------------------------------------------------------------------------

def _summary(d: RunData) -> str:
    header = ["planner", "episodes", "views"]
    for s in d.suffixes:
        header += [f"coverage {s} (%)", f"visible-GT coverage {s} (%)", f"observed {s}"]
    header += ["plan s / view (median)", "system s (modelled)"]
    rows = []
    for p in d.planners:
        row = [p, str(len(d.final[p])), fmt_number(float(np.nanmean(d.values(p, "views"))), 0)]
        for s in d.suffixes:
            row += [fmt_ci(d.values(p, f"coverage_{s}"), 100.0), fmt_ci(d.values(p, f"coverage_visible_{s}"), 100.0),
                    fmt_ci(d.values(p, f"observed_{s}"), 1.0, 0)]
        row += [fmt_number(float(np.nanmedian(d.values(p, "plan_s_median"))), 2), fmt_ci(d.values(p, "system_s"))]
        rows.append(row)
    return ("## Planners\n\nFinal values per episode (plant × seed), mean ± 95 % CI half-width. Coverage is of "
            "the ground-truth surface voxels of the target; observed = occupied voxels of the fused cloud on the "
            "world-anchored grid (the paper's \"observed points\").\n\n" + md_table(header, rows))


def _table3(d: RunData) -> str | None:
    nbv = [p for p in ("whole", "semp") if p in d.final]
    if EVEN_8 not in d.final or not nbv:
        return None
    s = "2mm" if "2mm" in d.suffixes else d.suffixes[0]
    species = sorted({e["species"] for e in d.t.episodes if e["planner"] == EVEN_8},
                     key=lambda sp: list(SPECIES).index(sp) if sp in SPECIES else len(SPECIES))
    header = ["Abbr.", "Species", f"even-8 observed {s}"]
    for p in nbv:
        header += [f"{p}-8 observed {s}", f"{p} vs even"]
    header += [f"even-8 coverage {s}"] + [f"{p}-8 coverage {s}" for p in nbv]
    header += ["paper even-8", "paper WholeNBV-8", "paper improvement"]
    rows, means = [], {p: [] for p in nbv}
    for sp in species:
        pairs = [k for k, e in d.final[EVEN_8].items() if e["species"] == sp]
        row = [_abbr(sp), _name(sp), fmt_number(float(np.nanmean(d.values(EVEN_8, f"observed_{s}", pairs))))]
        for p in nbv:
            common = [k for k in pairs if k in d.final[p]]
            imp = improvement_pct(d.values(p, f"observed_{s}", common), d.values(EVEN_8, f"observed_{s}", common))
            m = float(np.nanmean(imp)) if len(imp) else math.nan
            means[p].append(m)
            row += [fmt_number(float(np.nanmean(d.values(p, f"observed_{s}", common))) if common else math.nan),
                    fmt_pct(m)]
        row += [fmt_number(100 * float(np.nanmean(d.values(EVEN_8, f"coverage_{s}", pairs))), 1) + " %"]
        row += [fmt_number(100 * float(np.nanmean(d.values(p, f"coverage_{s}", pairs))), 1) + " %" for p in nbv]
        paper = PAPER_TABLE3.get(sp)
        row += [fmt_number(paper[0]), fmt_number(paper[1]), fmt_pct(paper[2])] if paper else ["–", "–", "–"]
        rows.append(row)
    mean_row = ["", "**mean (unweighted)**", ""]
    for p in nbv:
        mean_row += ["", fmt_pct(float(np.nanmean(means[p])) if means[p] else math.nan)]
    mean_row += [""] * (1 + len(nbv)) + ["", "", fmt_pct(PAPER_TABLE3_MEAN_PCT)]
    rows.append(mean_row)
    return (f"## Table III analogue: observed points at {s}, 8 images\n\nMean over seeds per species; the "
            "improvement is the mean of the paired per-(plant, seed) improvements over even-space-8 (`even:11`). "
            "Paper columns: its Table III (UE5 scenes, its own voxel counting).\n\n" + md_table(header, rows))


def _fig6(d: RunData, out: Path, figures: list[Path]) -> str | None:
    evens = sorted((n, p) for p in d.planners if (n := even_count(p)) is not None)
    if not evens:
        return None
    # the equivalent-views table covers every ground-truth-depth planner; the figure draws the main ones only
    # (Fig. 7 and 8 have the Pred-NBV radii and the organ-forced variants, the stereo section the @depth runs)
    nbv = [p for p in d.planners if even_count(p) is None and not p.startswith("oracle") and "@" not in p]
    drawn = [p for p in nbv if not p.startswith("pred") and not _is_organ(p)]
    # even-space steps that give the same number of images (e.g. 27 … 38 → 3) are pooled per image count
    by_views: dict[int, list[str]] = {}
    for _, p in evens:
        by_views.setdefault(int(round(float(np.nanmean(d.values(p, "views"))))), []).append(p)
    xs = sorted(by_views)
    relative = EVEN_8 in d.final
    suffixes = d.suffixes[:2]
    fig, axes = new_figure(len(suffixes), 2, (11, 4.0 * len(suffixes)))
    lines = []
    for i, s in enumerate(suffixes):
        key = f"observed_{s}" if relative else f"coverage_{s}"

        def metric(p: str, key=key) -> tuple[np.ndarray, list[tuple]]:
            if not relative:
                return 100.0 * d.values(p, key), list(d.final[p])
            pairs = d.common(p, EVEN_8)
            return 100.0 + improvement_pct(d.values(p, key, pairs), d.values(EVEN_8, key, pairs)), pairs

        ax = axes[i][0]
        groups = [np.concatenate([metric(p)[0] for p in by_views[k]]) for k in xs]
        plot_band(ax, xs, groups, "even-space", color="tab:blue")
        means = np.array([np.nanmean(g) if len(g) else math.nan for g in groups])
        for p in nbv:
            vals, _ = metric(p)
            if len(vals) == 0:
                continue
            m = float(np.nanmean(vals))
            if p in drawn:
                ax.axhline(m, ls="--", lw=1.2, label=f"{p} ({np.nanmean(d.values(p, 'views')):.0f} images)",
                           color=f"C{(drawn.index(p) + 1) % 10}")
            ok = np.isfinite(means)
            eq = equivalent_views(np.array(xs, float)[ok], means[ok], m) if ok.sum() >= 2 else math.nan
            paper = PAPER_EQUIVALENT_VIEWS.get(s) if p == "whole" else None
            lines.append(f"| {s} | {p} | {fmt_number(m, 1)} | {fmt_number(eq, 1)} | {paper if paper else '–'} |")
        ax.set_xlabel("images per plant (even-space)")
        ax.set_ylabel(f"observed points {s}, % of even-space-8" if relative else f"GT coverage {s} (%)")
        ax.set_title(f"{s} voxels")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax = axes[i][1]
        for p in ([EVEN_8] if relative else []) + drawn:
            ks, vals = d.curve(p, f"efficiency_{s}")
            sel = ks >= 1
            if sel.any():
                plot_band(ax, ks[sel] + 1, [vals[j] for j in np.flatnonzero(sel)], p)
        ax.set_xlabel("image (iteration)")
        ax.set_ylabel(f"efficiency {s}: new voxels / plant pixels")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no even:11 or NBV planner with ground-truth depth in these runs", ha="center",
                    va="center", transform=ax.transAxes, fontsize=8)
    figures.append(save_figure(fig, out / "fig6_even_space.png"))
    what = "observed points relative to even-space-8 (paired per plant and seed)" if relative else "GT coverage"
    span = f"{min(xs):.0f}" if min(xs) == max(xs) else f"{min(xs):.0f}–{max(xs):.0f}"
    pooled = "; ".join(f"{k} images: {', '.join(by_views[k])}" for k in xs if len(by_views[k]) > 1)
    drawn_text = f" ({', '.join(drawn)})" if drawn else ""
    pooled_text = f"Even-space steps giving the same number of images are pooled ({pooled}). " if pooled else ""
    text = (f"## Fig. 6 analogue: even-space with {span} images vs NBV\n\n"
            f"![Fig. 6](fig6_even_space.png)\n\nLeft: {what}, mean and 95 % CI over plants × seeds; dashed lines: "
            f"the NBV planners{drawn_text}; the table lists every planner with ground-truth depth. {pooled_text}"
            "Right: the paper's per-view efficiency (new voxels ÷ plant pixels, from image 2). "
            "Even-space images needed to match each NBV planner (linear interpolation of the even-space means; the "
            "paper: WholeNBV-8 ≈ 20 images at 2 mm, ≈ 14 at 5 mm):\n\n"
            "| voxel | planner | value | equivalent even-space images | paper |\n|---|---|---|---|---|\n"
            + "\n".join(lines))
    return text


def _curves_figure(d: RunData, planners: list[str], out: Path, name: str, title: str) -> Path:
    suffixes = d.suffixes[:2]
    fig, axes = new_figure(1, len(suffixes), (5.5 * len(suffixes), 4.0))
    for j, s in enumerate(suffixes):
        ax = axes[0][j]
        for p in planners:
            ks, vals = d.curve(p, f"coverage_{s}")
            if len(ks):
                plot_band(ax, ks + 1, [100.0 * np.asarray(v, float) for v in vals], p)
        ax.set_xlabel("images")
        ax.set_ylabel(f"GT coverage {s} (%)")
        ax.set_title(f"{title}, {s} voxels")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, out / name)


def _final_table(d: RunData, planners: list[str]) -> str:
    header = ["planner", "episodes"] + [f"coverage {s} (%)" for s in d.suffixes] + \
             [f"observed {s}" for s in d.suffixes]
    rows = [[p, str(len(d.final[p]))] + [fmt_ci(d.values(p, f"coverage_{s}"), 100.0) for s in d.suffixes]
            + [fmt_ci(d.values(p, f"observed_{s}"), 1.0, 0) for s in d.suffixes] for p in planners]
    return md_table(header, rows)


def _fig7(d: RunData, out: Path, figures: list[Path]) -> str | None:
    preds = [p for p in d.planners if p.startswith("pred")]
    if not preds:
        return None
    planners = preds + [p for p in ("whole", EVEN_8) if p in d.final]
    figures.append(_curves_figure(d, planners, out, "fig7_radius.png", "HPR radius"))
    return ("## Fig. 7 analogue: Pred-NBV constant radii vs the radius search\n\n![Fig. 7](fig7_radius.png)\n\n"
            "Coverage after each image, mean and 95 % CI. `pred:rR` is WholeNBV's pipeline at a constant HPR "
            "radius R (m); `whole` searches the radius per view (the paper: the constant radii are only "
            "negligibly better than even-space).\n\n" + _final_table(d, planners))


def _fig8(d: RunData, out: Path, figures: list[Path]) -> str | None:
    organs = [p for p in d.planners if _is_organ(p)]
    if not organs:
        return None
    s = "2mm" if "2mm" in d.suffixes else d.suffixes[0]
    base = EVEN_8 if EVEN_8 in d.final else None
    planners = organs + [p for p in ("whole", "semp") if p in d.final]
    species = sorted({e["species"] for p in planners for e in d.final[p].values()},
                     key=lambda sp: list(SPECIES).index(sp) if sp in SPECIES else len(SPECIES))

    def episode_values(p: str, sp: str | None) -> np.ndarray:
        """Per (plant, seed) of species `sp` (None: all): improvement over even-8 (%) or GT coverage (%)."""
        pairs = [k for k, e in d.final[p].items() if sp is None or e["species"] == sp]
        if base is None:
            return 100.0 * d.values(p, f"coverage_{s}", pairs)
        pairs = [k for k in pairs if k in d.final[base]]
        return improvement_pct(d.values(p, f"observed_{s}", pairs), d.values(base, f"observed_{s}", pairs))

    def per_species(p: str, sp: str) -> float:
        vals = episode_values(p, sp)
        return float(np.nanmean(vals)) if len(vals) else math.nan

    fig, axes = new_figure(1, 1, (max(6.0, 0.9 * len(species) + 3), 4.0))
    ax = axes[0][0]
    width = 0.8 / max(1, len(organs))
    x = np.arange(len(species) + 1)
    for i, p in enumerate(organs):
        stats = [mean_ci(episode_values(p, sp)) for sp in [*species, None]]
        err = [st.half_width if math.isfinite(st.half_width) else 0.0 for st in stats]
        ax.bar(x + (i - (len(organs) - 1) / 2) * width, [st.mean for st in stats], width, yerr=err, capsize=2,
               label=p)
    for j, p in enumerate(p for p in ("whole", "semp") if p in d.final):
        vals = [per_species(p, sp) for sp in species]
        ax.axhline(float(np.nanmean(vals)), ls="--", color=f"C{len(organs) + j}", label=f"{p} (mean)")
    ax.set_xticks(x, [_abbr(sp) for sp in species] + ["all"])
    ax.set_ylabel(f"observed {s}: improvement over even-space-8 (%)" if base else f"GT coverage {s} (%)")
    ax.set_xlabel("species (error bars: 95 % CI over plants × seeds, where there are two or more)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    figures.append(save_figure(fig, out / "fig8_organs.png"))
    header = ["planner"] + [_abbr(sp) for sp in species] + ["mean"]
    rows = []
    for p in planners:
        vals = [per_species(p, sp) for sp in species]
        rows.append([p] + [fmt_number(v, 2) for v in vals] + [fmt_number(float(np.nanmean(vals)), 2)])
    unit = "improvement in observed points over even-space-8 (%)" if base else f"GT coverage {s} (%)"
    return ("## Fig. 8 analogue: organ-forced NBV\n\n![Fig. 8](fig8_organs.png)\n\nPer species, " + unit +
            "; dashed lines: WholeNBV and SemP-NBV means (the paper: SemP-NBV +3.5 % over WholeNBV, FlowerNBV "
            "worse for 3 of 4 flowering plants).\n\n" + md_table(header, rows))


def _stereo_depth(d: RunData) -> str | None:
    """Per planner with stereo-depth episodes (label `name@sgbm` / `name@net`): final coverage with GT depth
    and with stereo depth on the episodes both have, and the change."""
    pairs = [(p.split("@", 1)[0], p) for p in d.planners if "@" in p]
    pairs = [(g, st) for g, st in pairs if g in d.final]
    if not pairs:
        return None
    header = ["planner", "depth", "episodes"]
    for s in d.suffixes:
        header += [f"coverage {s} GT depth (%)", f"coverage {s} stereo (%)", f"change {s} (pp)"]
    quality = ["planner", "depth"]
    for s in d.suffixes:
        quality += [f"precision {s} GT depth (%)", f"precision {s} stereo (%)", f"F-score {s} GT depth (%)",
                    f"F-score {s} stereo (%)", f"observed {s} GT depth", f"observed {s} stereo"]
    rows, quality_rows = [], []
    for g, st in pairs:
        common = d.common(g, st)
        row = [g, st.split("@", 1)[1], str(len(common))]
        quality_row = row[:2]
        for s in d.suffixes:
            a, b = d.values(g, f"coverage_{s}", common), d.values(st, f"coverage_{s}", common)
            row += [fmt_ci(a, 100.0), fmt_ci(b, 100.0), fmt_ci(b - a, 100.0)]
            for key, scale, digits in ((f"precision_{s}", 100.0, 1), (f"fscore_{s}", 100.0, 1),
                                       (f"observed_{s}", 1.0, 0)):
                quality_row += [fmt_ci(d.values(g, key, common), scale, digits),
                                fmt_ci(d.values(st, key, common), scale, digits)]
        rows.append(row)
        quality_rows.append(quality_row)
    return ("## Ground-truth vs stereo depth\n\nThe same episodes (plant × seed) with the renderer's depth and with "
            "depth from stereo disparity of the rendered RGB pair (`@sgbm`: OpenCV SGBM; `@net`: the learned "
            "stereo model); segmentation is the renderer's in both. Change = stereo − GT in percentage points, "
            "mean ± 95 % CI over the common episodes. Stereo errors put points off the surface, so coverage of "
            "the ground-truth voxels drops even where as many points are fused.\n\n" + md_table(header, rows)
            + "\n\nOn the same episodes: precision (the share of fused voxels within τ of the true surface), "
            "F-score and observed voxels, GT depth beside stereo depth. More observed voxels with less coverage "
            "is noise.\n\n" + md_table(quality, quality_rows))


def _oracle(d: RunData, out: Path, figures: list[Path]) -> str | None:
    oracles = [p for p in d.planners if p.startswith("oracle")]
    if not oracles and not d.t.bounds:
        return None
    suffixes = d.suffixes[:2]
    fig, axes = new_figure(1, len(suffixes), (5.5 * len(suffixes), 4.0))
    rows = []
    for j, s in enumerate(suffixes):
        ax = axes[0][j]
        for p in d.planners:
            ks, vals = d.curve(p, f"coverage_{s}")
            if len(ks):
                plot_band(ax, ks + 1, [100.0 * np.asarray(v, float) for v in vals], p,
                      lw=2.0 if p in oracles else 1.0)
        for name, style in (("greedy", ":"), ("bound", "--"), ("online_bound", "-.")):
            col = f"{name}_coverage_{s}"
            per: dict[int, list[float]] = {}
            for b in d.t.bounds:
                if isinstance(b.get(col), float) and math.isfinite(b[col]):
                    per.setdefault(b["k"], []).append(b[col])
            if per:
                ks = sorted(per)
                ax.plot(ks, [100.0 * np.mean(per[k]) for k in ks], style, color="k", lw=1.0,
                        label={"greedy": "greedy (grid, GT)", "bound": "greedy / (1 − 1/e)",
                               "online_bound": "online bound"}[name])
                for k in ks:
                    if k in (3, 8, 20):
                        rows.append((s, name, k, 100.0 * float(np.mean(per[k]))))
        coverage_axes(ax, "images", s, f"oracle and bounds, {s} voxels")
    figures.append(save_figure(fig, out / "oracle_bounds.png"))
    table = ""
    if rows:
        table = "\n\n" + md_table(["voxel", "curve", "images", "coverage (%)"],
                                [[s, n, str(k), fmt_number(v, 2)] for s, n, k, v in rows])
    return ("## Oracle and the greedy bound\n\n![oracle](oracle_bounds.png)\n\nThe greedy ground-truth oracle over "
            "the reachable 5 × 16 grid (top-down first) is an achievable curve; OPT_k is at most greedy/(1 − 1/e) "
            "(residual form with the forced first view) and at most the data-dependent online bound "
            "(docs/evaluation.md, bounds). Means over plants × seeds." + table)


#: Planning-time components of steps.csv (seconds per view); they add up to plan_s.
PLAN_PARTS = (("completion_s", "completion (AdaPoinTr)"), ("candidates_s", "view candidates (PCA)"),
              ("hpr_s", "HPR + radius search"), ("other_s", "other (ranking, IK checks)"))


def _planning_time(d: RunData, out: Path, figures: list[Path]) -> str | None:
    """Per planner that plans: mean and median per planned view of each planning component, and a stacked bar
    figure of the means. Views after the first (the top-down view is not planned)."""
    per: dict[str, dict[str, list[float]]] = {}
    for s in d.t.steps:
        if s.get("step", 0) < 1 or not math.isfinite(s.get("plan_s", math.nan)):
            continue
        per.setdefault(s["planner"], {}).setdefault("plan_s", []).append(s["plan_s"])
        for key, _ in PLAN_PARTS:
            v = s.get(key, math.nan)
            per[s["planner"]].setdefault(key, []).append(v if isinstance(v, float) else math.nan)
    planners = [p for p in d.planners if p in per and float(np.nanmedian(per[p]["plan_s"])) > 0.01]
    if not planners:
        return None
    fig, axes = new_figure(1, 1, (7.5, 0.45 * len(planners) + 1.6))
    ax = axes[0][0]
    y = np.arange(len(planners))
    left = np.zeros(len(planners))
    for key, label in PLAN_PARTS:
        vals = np.array([float(np.nanmean(per[p][key])) if np.isfinite(per[p][key]).any() else 0.0
                         for p in planners])
        ax.barh(y, vals, left=left, label=label)
        left += vals
    totals = [mean_ci(per[p]["plan_s"]) for p in planners]
    ax.errorbar([t.mean for t in totals], y, xerr=[t.half_width if math.isfinite(t.half_width) else 0.0
                                                   for t in totals], fmt="none", ecolor="k", capsize=3,
                label="total: 95 % CI")
    ax.set_yticks(y, planners)
    ax.invert_yaxis()
    ax.set_xlabel("planning time per view, mean (s)")
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=7, loc="lower right")
    figures.append(save_figure(fig, out / "planning_time.png"))
    header = ["planner", "planned views", "plan s (median)", "plan s (mean ± 95 % CI)"] + \
             [f"{label} s (mean)" for _, label in PLAN_PARTS]
    rows = []
    for p in planners:
        vals = per[p]
        rows.append([p, str(len(vals["plan_s"])), fmt_number(float(np.nanmedian(vals["plan_s"])), 2),
                     fmt_ci(vals["plan_s"], 1.0, 2)] + [fmt_number(float(np.nanmean(vals[k])), 3)
                                                     if np.isfinite(vals[k]).any() else "–" for k, _ in PLAN_PARTS])
    return ("## Planning time per view (measured)\n\n![planning time](planning_time.png)\n\nWall-clock seconds per "
            "planned view (views 2 …, one CPU thread per episode), split into the planner's stages. The paper: "
            "WholeNBV takes 0.5–4 s from the AdaPoinTr prediction to the sorted view candidates (§V.C), on its "
            "GPU workstation.\n\n" + md_table(header, rows))


#: How the system-time section names the paper's planners of PAPER_SYSTEM_S.
_PAPER_SYSTEM_NAMES = {"even:11": "even-space 8", "whole": "WholeNBV 8", "semp": "SemP-NBV 8",
                       "even:4": "even-space 20 = `even:4`"}


def _system_time(d: RunData) -> str | None:
    if not d.planners:
        return None
    rows = []
    for p in d.planners:
        paper = PAPER_SYSTEM_S.get(p)
        rows.append([p, fmt_number(float(np.nanmean(d.values(p, "views"))), 0), fmt_ci(d.values(p, "system_s")),
                     fmt_number(float(np.nanmedian(d.values(p, "plan_s_median"))), 2),
                     fmt_number(float(np.nanmean(d.values(p, "motion_s"))), 1), fmt_number(paper) if paper else "–"])
    quoted = ", ".join(f"{PAPER_SYSTEM_S[p]} s ({name})" for p, name in _PAPER_SYSTEM_NAMES.items())
    return ("## System time per plant (modelled)\n\nCalibrated model (docs/robot.md, timing model): per-plant and "
            "per-view overheads fitted to the paper's even-space figures, plus the measured planning time and the "
            f"modelled joint moves (2.14 rad/s, 10 rad/s², IK). Paper: {quoted}.\n\n"
            + md_table(["planner", "views", "system s (modelled)", "plan s / view (median)", "moves s",
                      "paper s"], rows))


def _clouds(d: RunData) -> str:
    lines = [f"- `{Path(e['run']) / e['cloud_ply']}` — {e['plant']}, {e['planner']}, seed {e['seed']}"
             for e in d.t.episodes if e.get("cloud_ply")]
    return "## Fused clouds (PLY, coloured by organ, per-vertex `label`)\n\n" + "\n".join(lines)


@dataclass
class NBVSections:
    """The NBV part of a report: Markdown sections (each starting with `## `), the figures they reference (written
    into the report folder), the sections left out for lack of data, and reading notes."""

    runs: list[str]
    planners: list[str]
    n_episodes: int
    sections: list[str]
    figures: list[Path]
    omitted: list[str]
    notes: list[str]


def nbv_sections(runs: Sequence[str | Path], out: str | Path) -> NBVSections:
    """Every NBV section that the saved runs have data for; figures are written into `out`."""
    if not runs:
        raise InputError("compare: give at least one run folder")
    tables = load_runs(runs)
    if not tables.episodes:
        raise InputError(f"{', '.join(map(str, runs))}: no episodes in these runs")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    d = RunData(tables)
    figures: list[Path] = []
    sections = [_summary(d)]
    omitted = []
    for fn, need in ((lambda: _table3(d), "Table III needs even:11 and whole and/or semp"),
                     (lambda: _fig6(d, out, figures), "Fig. 6 needs even:n runs"),
                     (lambda: _fig7(d, out, figures), "Fig. 7 needs pred:r* runs"),
                     (lambda: _fig8(d, out, figures), "Fig. 8 needs organ-forced runs (stem, leaf, flower)"),
                     (lambda: _stereo_depth(d), "GT vs stereo depth needs runs with --depth sgbm or net"),
                     (lambda: _oracle(d, out, figures), "the oracle section needs oracle runs or bounds.csv"),
                     *budget_sections(d, out, figures),
                     (lambda: _planning_time(d, out, figures), "the planning-time breakdown needs planners that "
                                                               "plan (not only even-space)"),
                     (lambda: _system_time(d), "system time needs episodes")):
        text = fn()
        if text is None:
            omitted.append(need)
        else:
            sections.append(text)
    sections.append(_clouds(d))
    return NBVSections([str(r) for r in runs], d.planners, len(tables.episodes), sections, figures, omitted,
                       tables.notes)


def write_report(runs: Sequence[str | Path], out: str | Path) -> Report:
    """Build report.md (+ PNGs) in `out` from the saved runs, with its run record (the folder is locked while
    it is written)."""
    with RunRecord(out, "compare", {"compare": {"runs": [str(r) for r in runs]}}, lock=True) as record:
        nbv = nbv_sections(runs, out)
        head = [f"# NBV planner comparison\n\nRuns: {', '.join(f'`{r}`' for r in nbv.runs)}. "
                f"{nbv.n_episodes} episodes, planners: {', '.join(nbv.planners)}. System times are modelled, "
                "not measured on a robot."]
        if nbv.omitted:
            head.append("Omitted (no data): " + "; ".join(nbv.omitted) + ".")
        head += [f"Note: {n}" for n in nbv.notes]
        record.accept()
        md = write_text(Path(out) / "report.md", "\n\n".join(head + nbv.sections) + "\n")
        for f in (Path(r) / name for r in runs for name in RUN_TABLES):
            if f.is_file():
                record.add_input(f)
        for f in [md, *nbv.figures]:
            record.add_output(f)
        record.finish()
    return Report(md, nbv.figures)

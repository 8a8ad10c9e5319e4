"""NBV report sections on image budgets and reconstruction quality, from saved steps.csv / episodes.csv only.

Coverage after 3, 5, 8 and 12 views against even-space with the same image count and both oracles; the views
each planner needs to reach even-space-8's coverage, and the share of the gap to the rich oracle it closes;
precision, recall and F-score (Tanks and Temples / DTU) with per-organ coverage; the organ-aware planner against
its whole-plant variant; the completion ablation (`--completer model|truth|none`); the stopping rule. Paired
values pair episodes of the same plant and seed; ± is the 95 % t-interval half-width over those pairs.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from sempnbv_cli.eval.summary import mean_ci
from sempnbv_cli.reports.nbv_tables import (
    EVEN_8,
    RunData,
    coverage_axes,
    even_count,
    fmt_ci,
    fmt_number,
    md_table,
    new_figure,
    plot_band,
    save_figure,
)

#: Image budgets of the budget table, and the even-space planner that takes each many images.
BUDGETS = (3, 5, 8, 12)
EVEN_AT = {3: "even:38", 5: "even:16", 8: "even:11", 12: "even:7"}
ORACLES = ("oracle", "oracle:rich")
RICH_ORACLE = "oracle:rich"
#: the organ-aware oracle: oracle:rich with stem voxels weighted
STEM_ORACLE = "oracle:stem"
ORGANS = ("stem", "leaf", "flower")
#: Completers of the ablation switch, the model first (the reference of the paired differences).
COMPLETERS = ("model", "truth", "none")
#: A planner label: base planner, optional `/completer` (no suffix: the model), optional `@depth`.
_LABEL = re.compile(r"(?P<base>[^/@]+)(?:/(?P<completer>[^@]+))?(?P<depth>@.+)?")

Pair = tuple[str, int]


def _main_suffix(d: RunData) -> str:
    return "2mm" if "2mm" in d.suffixes else d.suffixes[0]


def _suffixes(d: RunData) -> list[str]:
    return [s for s in ("2mm", "5mm") if s in d.suffixes] or d.suffixes[:2]


def at_views(d: RunData, planner: str, key: str, k: int) -> dict[Pair, float]:
    """Per (plant, seed) of `planner`: column `key` of steps.csv after k views (step k − 1); episodes with fewer
    views, or without a finite value, are left out."""
    out = {}
    for pair, steps in d.curves.get(planner, {}).items():
        v = steps[k - 1].get(key, math.nan) if k - 1 in steps else math.nan
        if isinstance(v, float) and math.isfinite(v):
            out[pair] = v
    return out


def paired(a: dict[Pair, float], b: dict[Pair, float]) -> np.ndarray:
    """a − b over the (plant, seed) pairs both have, in sorted pair order."""
    return np.array([a[q] - b[q] for q in sorted(set(a) & set(b))], float)


def _cells(values: list) -> str:
    """Mean of the reached views of one plant's seeds, with how many never reached (None)."""
    got = [v for v in values if v is not None]
    if not got:
        return "never"
    never = len(values) - len(got)
    return fmt_number(float(np.mean(got))) + (f" ({never} never)" if never else "")


def _budgets(d: RunData, out: Path, figures: list[Path]) -> str | None:
    evens = {k: p for k, p in EVEN_AT.items() if p in d.final}
    nbv = [p for p in d.planners if even_count(p) is None]
    if not evens or not nbv:
        return None
    suffixes = _suffixes(d)
    header = ["planner"] + [f"{s}, {k} views" for s in suffixes for k in BUDGETS]

    def coverage(p: str, s: str, k: int) -> dict[Pair, float]:
        return at_views(d, p, f"coverage_{s}", k)

    even_row = ["even-space, same count"] + [fmt_ci(list(coverage(evens[k], s, k).values()), 100.0) if k in evens
                                             else "–" for s in suffixes for k in BUDGETS]
    rows = [even_row] + [[p] + [fmt_ci(list(coverage(p, s, k).values()), 100.0) for s in suffixes for k in BUDGETS]
                         for p in nbv]
    diffs = [[p] + [fmt_ci(paired(coverage(p, s, k), coverage(evens[k], s, k)), 100.0) if k in evens else "–"
                    for s in suffixes for k in BUDGETS] for p in nbv]
    fig, axes = new_figure(1, len(suffixes), (5.5 * len(suffixes), 4.0))
    for j, s in enumerate(suffixes):
        ax = axes[0][j]
        for p in (p for p in nbv if "@" not in p):
            ks, vals = d.curve(p, f"coverage_{s}")
            if len(ks):
                plot_band(ax, ks + 1, [100.0 * np.asarray(v, float) for v in vals], p, lw=2.0 if p in ORACLES else 1.0)
        stats = {k: mean_ci(100.0 * np.array(list(coverage(evens[k], s, k).values()))) for k in evens}
        ks = [k for k in stats if stats[k].n]
        ax.errorbar(ks, [stats[k].mean for k in ks], yerr=[0.0 if math.isnan(stats[k].half_width)
                                                           else stats[k].half_width for k in ks],
                    fmt="ks", ms=5, capsize=3, label="even-space (same count)")
        coverage_axes(ax, "views", s, f"budgets, {s} voxels")
    figures.append(save_figure(fig, out / "budgets.png"))
    used = ", ".join(f"{k}: `{p}`" for k, p in evens.items())
    return ("## Budgets: coverage after 3, 5, 8 and 12 views\n\n![budgets](budgets.png)\n\nGT coverage (%) after "
            f"k views (steps.csv, view k), mean ± 95 % CI over plants × seeds; even-space with the same image count "
            f"({used}); `oracle` is the greedy GT oracle on the grid, `oracle:rich` on the rich candidate set. "
            "A planner with fewer than k views has no value at k.\n\n" + md_table(header, rows) +
            "\n\nPaired difference to even-space with the same count (pp; same plant and seed):\n\n"
            + md_table(header, diffs))


def views_needed(d: RunData, planner: str, key: str, target: dict[Pair, float]) -> dict[Pair, int | None]:
    """Per (plant, seed) in both: the first view count k whose `key` reaches the target (None: never within the
    planner's views)."""
    out = {}
    for pair in sorted(set(d.curves.get(planner, {})) & set(target)):
        steps = d.curves[planner][pair]
        hit = [k for k, r in steps.items() if r.get(key, math.nan) >= target[pair]]
        out[pair] = min(hit) + 1 if hit else None
    return out


def _views_to_even8(d: RunData) -> str | None:
    planners = [p for p in d.planners if even_count(p) is None]
    if EVEN_8 not in d.final or not planners:
        return None
    s = _main_suffix(d)
    key = f"coverage_{s}"
    target = {q: e[key] for q, e in d.final[EVEN_8].items() if math.isfinite(e.get(key, math.nan))}
    need = {p: views_needed(d, p, key, target) for p in planners}
    plants = sorted({q[0] for p in planners for q in need[p]})
    rows = [[pl] + [_cells([v for q, v in need[p].items() if q[0] == pl]) if any(q[0] == pl for q in need[p])
                    else "–" for p in planners] for pl in plants]
    rows.append(["**mean (plant × seed, reached)**"] + [fmt_ci([v for v in need[p].values() if v is not None])
                                                        for p in planners])
    rows.append(["**never**"] + [f"{sum(v is None for v in need[p].values())} of {len(need[p])}" for p in planners])
    even8 = at_views(d, EVEN_8, key, 8)
    rich = at_views(d, RICH_ORACLE, key, 8) if RICH_ORACLE in d.final else {}
    gap_rows = []
    for p in planners:
        mine = at_views(d, p, key, 8)
        common = sorted(set(mine) & set(even8) & set(rich))
        gain = np.mean([mine[q] - even8[q] for q in common]) if common else math.nan
        gap = np.mean([rich[q] - even8[q] for q in common]) if common else math.nan
        share = 100.0 * gain / gap if common and gap != 0 else math.nan
        gap_rows.append([p, str(len(paired(mine, even8))), fmt_ci(list(mine.values()), 100.0),
                         fmt_ci(paired(mine, even8), 100.0), fmt_number(share)])
    rich_text = ("share of the gap closed = mean(planner − even-8) / mean(oracle:rich − even-8) over the pairs all "
                 "three have" if rich else "share of the gap closed needs `oracle:rich` runs (–)")
    return (f"## Views to reach even-space-8's coverage\n\nPer plant (mean over seeds) and over all plant × seed "
            f"pairs: the first view count k at which the planner's GT coverage at {s} reaches that plant and "
            f"seed's even-space-8 (`{EVEN_8}`) final coverage; never = not within the planner's views (counted, "
            "and left out of the mean).\n\n" + md_table(["plant"] + planners, rows) +
            f"\n\nAt 8 views: coverage {s} (%), paired difference to even-space-8 (pp) and {rich_text}.\n\n"
            + md_table(["planner", "pairs", f"coverage {s} at 8 (%)", "vs even-8 (pp)", "share of gap closed (%)"],
                     gap_rows))


def _has(d: RunData, prefix: str) -> bool:
    return any(k.startswith(prefix) and isinstance(v, float) and math.isfinite(v)
               for e in d.t.episodes for k, v in e.items())


def _quality(d: RunData) -> str | None:
    if not _has(d, "precision_"):
        return None
    cols = []
    for s in _suffixes(d):
        cols += [(f"precision_{s}", f"precision {s}"), (f"coverage_{s}", f"recall {s}"),
                 (f"fscore_{s}", f"F-score {s}")]
    s = _main_suffix(d)
    cols += [(f"coverage_{o}_{s}", f"{o} coverage {s}") for o in ORGANS if _has(d, f"coverage_{o}_{s}")]
    rows = [[p, str(len(d.final[p]))] + [fmt_ci(d.values(p, c), 100.0) for c, _ in cols] for p in d.planners]
    return ("## Reconstruction quality: precision, recall, F-score and coverage per organ\n\nAt the final view "
            "(episodes.csv), in %, mean ± 95 % CI over plants × seeds. Precision: the share of fused points within "
            "τ of the true surface; recall: GT coverage; F-score = 2PR / (P + R) per episode; organ coverage over "
            "the plants that have the organ.\n\n" + md_table(["planner", "episodes"] + [h for _, h in cols], rows))


def _organ_vs_whole(d: RunData) -> str | None:
    pairs = [(q.replace(":whole", "", 1), q) for q in d.planners if ":whole" in q] + [(STEM_ORACLE, RICH_ORACLE)]
    pairs = [(a, b) for a, b in pairs if a in d.final and b in d.final]
    if not pairs:
        return None
    s = _main_suffix(d)
    rows = []
    for a, b in pairs:
        row = [a, b]
        for key in (f"coverage_stem_{s}", f"coverage_{s}"):
            va, vb = at_views(d, a, key, 8), at_views(d, b, key, 8)
            row += [fmt_ci(list(va.values()), 100.0), fmt_ci(list(vb.values()), 100.0), fmt_ci(paired(va, vb), 100.0)]
        rows.append(row)
    header = ["organ-aware", "whole-plant", f"stem {s} (%)", f"stem {s}, whole-plant (%)", "stem difference (pp)",
              f"coverage {s} (%)", f"coverage {s}, whole-plant (%)", "coverage difference (pp)"]
    return ("## Organ-aware vs whole-plant planning\n\nAt 8 views: stem coverage and whole-plant GT coverage of "
            "each organ-aware planner and its whole-plant variant (`:whole`; the ground-truth oracle that weighs "
            "stems, `oracle:stem`, against `oracle:rich`), mean ± 95 % CI; difference = organ-aware − whole-plant, "
            "paired by plant and seed.\n\n" + md_table(header, rows))


def _ablation(d: RunData) -> str | None:
    groups: dict[str, dict[str, str]] = {}
    for p in d.planners:
        m = _LABEL.fullmatch(p)
        if m and even_count(m["base"]) is None:
            groups.setdefault(m["base"] + (m["depth"] or ""), {})[m["completer"] or "model"] = p
    groups = {g: c for g, c in groups.items() if len(c) > 1}
    if not groups:
        return None
    s = _main_suffix(d)
    key = f"coverage_{s}"
    rows = []
    for g, comp in groups.items():
        order = [c for c in COMPLETERS if c in comp] + sorted(set(comp) - set(COMPLETERS))
        model = at_views(d, comp["model"], key, 8) if "model" in comp else {}
        for c in order:
            mine = at_views(d, comp[c], key, 8)
            diff = fmt_ci(paired(mine, model), 100.0) if model and c != "model" else "–"
            rows.append([g, c, comp[c], str(len(mine)), fmt_ci(list(mine.values()), 100.0), diff])
    return ("## Completion ablation\n\nEach planner with more than one completer (`--completer`): `model` the "
            "completion network, `truth` dense samples of the target's true surface in its place, `none` the "
            f"observed cloud only. GT coverage at {s} after 8 views, mean ± 95 % CI; difference to the model "
            "variant paired by plant and seed.\n\n"
            + md_table(["planner", "completer", "label", "episodes", f"coverage {s} at 8 (%)", "vs model (pp)"], rows))


def _flag(v) -> bool | None:
    """A steps.csv `stop` cell: True / False (written 1 / 0 or True / False), None where empty."""
    if isinstance(v, float):
        return None if math.isnan(v) else bool(v)
    if isinstance(v, str) and v.strip().lower() in ("true", "false"):
        return v.strip().lower() == "true"
    return None


def first_stop(d: RunData, planner: str) -> dict[Pair, int | None]:
    """Per (plant, seed): the first view (1-based) whose row has stop = True (None: the rule never fired)."""
    out = {}
    for pair, steps in d.curves.get(planner, {}).items():
        fired = [k for k, r in steps.items() if _flag(r.get("stop"))]
        out[pair] = min(fired) + 1 if fired else None
    return out


def _stopping(d: RunData) -> str | None:
    planners = [p for p in d.planners if any(_flag(r.get("stop")) is not None
                                             for steps in d.curves.get(p, {}).values() for r in steps.values())]
    if not planners:
        return None
    s = _main_suffix(d)
    key = f"coverage_{s}"
    rows, stops = [], {p: first_stop(d, p) for p in planners}
    for p in planners:
        fired = {q: v for q, v in stops[p].items() if v is not None}
        there = {q: d.curves[p][q][v - 1][key] for q, v in fired.items()}
        at8 = {q: v for q, v in at_views(d, p, key, 8).items() if q in fired}
        rows.append([p, f"{len(fired)} of {len(stops[p])}", fmt_ci(list(fired.values())),
                     fmt_ci(list(there.values()), 100.0), fmt_ci(list(at8.values()), 100.0),
                     fmt_ci(paired(there, at8), 100.0)])
    plants = sorted({q[0] for p in planners for q in stops[p]})
    per_plant = [[pl] + [_cells([v for q, v in stops[p].items() if q[0] == pl]) for p in planners] for pl in plants]
    return ("## Stopping rule\n\nThe view at which the planner's stopping rule (predicted remaining gain below its "
            "threshold; steps.csv `stop`) first fired, over the episodes where it fired, mean ± 95 % CI; GT coverage "
            f"at {s} at that view and after 8 views, and their paired difference (pp; at the stop − at 8).\n\n"
            + md_table(["planner", "fired", "view fired", f"coverage {s} there (%)", f"coverage {s} at 8 (%)",
                      "difference (pp)"], rows)
            + "\n\nPer plant, mean over seeds (never = the rule did not fire):\n\n"
            + md_table(["plant"] + planners, per_plant))


def budget_sections(d: RunData, out: Path, figures: list[Path]) -> list[tuple]:
    """(build, note) per section, in report order: build() gives the Markdown or None when the runs lack the
    planners it needs, and the note then says which."""
    return [(lambda: _budgets(d, out, figures), "budgets need even-space with 3/5/8/12 images (even:38, even:16, "
                                                "even:11, even:7) and another planner"),
            (lambda: _views_to_even8(d), "views to reach even-8 need even:11 and another planner"),
            (lambda: _quality(d), "reconstruction quality needs precision columns (runs of run-nbv with precision)"),
            (lambda: _organ_vs_whole(d), "organ-aware vs whole-plant needs a planner and its :whole variant "
                                         "(sim, sim:whole)"),
            (lambda: _ablation(d), "the completion ablation needs a planner with more than one --completer"),
            (lambda: _stopping(d), "the stopping-rule section needs planners with a stop column (sim)")]

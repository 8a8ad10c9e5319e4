"""Budget, views-to-even-8, reconstruction-quality, organ-aware, completion-ablation and stopping-rule sections of
`compare`, checked against an independent computation from the run's CSV files."""

import csv
import math

import numpy as np
import pytest
from nbv_runs import write_run
from scipy import stats

from sempnbv_cli.reports.nbv import write_report

PLANNERS = ["even:38", "even:16", "even:11", "even:7", "whole", "whole/truth", "whole/none", "semp", "oracle",
            "oracle:rich", "oracle:stem", "sim", "sim:whole", "sim/truth"]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _at(steps, planner, key, k):
    """{(plant, seed): value of `key` after k views}, read straight from steps.csv."""
    return {(r["plant"], r["seed"]): float(r[key]) for r in steps
            if r["planner"] == planner and int(r["step"]) == k - 1 and r[key] != ""}


def _ci_text(values):
    x = np.asarray(values, float)
    half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
    return f"{x.mean():.1f} ± {half:.1f}"


def _paired(a, b):
    return [a[q] - b[q] for q in sorted(set(a) & set(b))]


def _cell(md, title, row, column, table=0):
    """The cell of a section's `table`-th Markdown table in the row whose first cell is `row`."""
    section = md.split(f"## {title}")[1].split("\n## ")[0]
    tables = [t for t in section.split("\n\n") if t.startswith("| ")]
    lines = tables[table].splitlines()
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    for line in lines[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] == row:
            return cells[header.index(column)]
    raise AssertionError(f"{row} not in {title}")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("budgets")
    run = write_run(tmp / "run", PLANNERS)
    rep = write_report([run], tmp / "rep")
    return rep, rep.markdown.read_text(), _rows(run / "steps.csv"), _rows(run / "episodes.csv")


def test_budgets_pair_each_planner_with_even_space_of_the_same_count(report):
    rep, md, steps, _ = report
    assert "budgets.png" in [p.name for p in rep.figures] and "Omitted (no data): Fig. 7" in md
    title = "Budgets: coverage after 3, 5, 8 and 12 views"
    for k, even in ((3, "even:38"), (5, "even:16"), (8, "even:11"), (12, "even:7")):
        for s in ("2mm", "5mm"):
            col = f"{s}, {k} views"
            even_v = _at(steps, even, f"coverage_{s}", k)
            assert _cell(md, title, "even-space, same count", col) == _ci_text([100 * v for v in even_v.values()])
            sim = _at(steps, "sim", f"coverage_{s}", k)
            assert _cell(md, title, "sim", col) == _ci_text([100 * v for v in sim.values()])
            assert _cell(md, title, "sim", col, table=1) == _ci_text([100 * v for v in _paired(sim, even_v)])
    # by hand: whole after 3 of 8 views = 3/8 of 1100 (boxwood) and 600 (taro) of 4000; even:38's 800 and 400:
    # paired differences (412.5 − 800) / 40 = −9.6875 and (225 − 400) / 40 = −4.375 pp, twice each (two seeds)
    diff = np.array([-9.6875, -4.375, -9.6875, -4.375])
    half = stats.t.ppf(0.975, 3) * diff.std(ddof=1) / 2
    assert _cell(md, title, "whole", "2mm, 3 views", table=1) == f"{diff.mean():.1f} ± {half:.1f}" == "-7.0 ± 4.9"
    # whole has 8 views: no value at 12; the oracles' curves are in the table
    assert _cell(md, title, "whole", "2mm, 12 views") == "–"
    assert _cell(md, title, "oracle:rich", "2mm, 12 views") == _ci_text([37.5, 37.5, 20.0, 20.0])  # 1500, 800 / 40


def test_views_to_reach_even8_per_plant_with_never_and_the_gap_closed(report):
    _, md, steps, episodes = report
    title = "Views to reach even-space-8's coverage"
    target = {(e["plant"], e["seed"]): float(e["coverage_2mm"]) for e in episodes if e["planner"] == "even:11"}
    for p in ("whole", "semp", "sim"):
        need = {}
        for q, t in target.items():
            hits = [int(r["step"]) + 1 for r in steps if r["planner"] == p and (r["plant"], r["seed"]) == q
                    and float(r["coverage_2mm"]) >= t]
            need[q] = min(hits)
        for plant in ("boxwood#0", "taro#0"):
            assert _cell(md, title, plant, p) == f"{np.mean([v for q, v in need.items() if q[0] == plant]):.1f}"
        assert _cell(md, title, "**mean (plant × seed, reached)**", p) == _ci_text(list(need.values()))
    # by hand: whole reaches 1000 of boxwood at 8 views (1100 · 7/8 = 962.5 < 1000), 500 of taro at 7 (525)
    assert _cell(md, title, "boxwood#0", "whole") == "8.0" and _cell(md, title, "taro#0", "whole") == "7.0"
    # whole/none on boxwood: 1050 · 7/8 = 918.75 < 1000, 1050 ≥ 1000 at 8; nothing here never reaches it
    assert _cell(md, title, "**never**", "whole") == "0 of 4"
    # share of the gap at 8 views: sim (1400 · 8/12, 750 · 8/12), oracle:rich (1500 · 8/12, 800 · 8/12),
    # even-8 (1000, 500): mean(sim − even) / mean(rich − even)
    sim, rich, even = (np.array([1400, 750]) * 8 / 12, np.array([1500, 800]) * 8 / 12, np.array([1000, 500]))
    share = 100 * np.mean(sim - even) / np.mean(rich - even)
    assert _cell(md, title, "sim", "share of gap closed (%)", table=1) == f"{share:,.1f}"
    assert _cell(md, title, "oracle:rich", "share of gap closed (%)", table=1) == "100.0"
    diff = _paired(_at(steps, "sim", "coverage_2mm", 8), _at(steps, "even:11", "coverage_2mm", 8))
    assert _cell(md, title, "sim", "vs even-8 (pp)", table=1) == _ci_text([100 * v for v in diff])


def test_never_is_counted_and_the_gap_needs_the_rich_oracle(tmp_path):
    run = write_run(tmp_path / "run", ["even:11", "semp:stem"])      # semp:stem ends at 900 < 1000 on boxwood
    md = write_report([run], tmp_path / "rep").markdown.read_text()
    title = "Views to reach even-space-8's coverage"
    assert _cell(md, title, "boxwood#0", "semp:stem") == "never"
    assert _cell(md, title, "taro#0", "semp:stem") == "8.0"           # 560 · 7/8 = 490 < 500 ≤ 560
    assert _cell(md, title, "**never**", "semp:stem") == "2 of 4"
    assert _cell(md, title, "semp:stem", "share of gap closed (%)", table=1) == "–"
    assert "share of the gap closed needs `oracle:rich` runs" in md


def test_reconstruction_quality_and_organ_aware_vs_whole_plant(report):
    _, md, steps, episodes = report
    title = "Reconstruction quality: precision, recall, F-score and coverage per organ"
    for p in ("whole", "sim", "even:11"):
        eps = [e for e in episodes if e["planner"] == p]
        for col, key in (("precision 2mm", "precision_2mm"), ("recall 5mm", "coverage_5mm"),
                         ("F-score 2mm", "fscore_2mm"), ("stem coverage 2mm", "coverage_stem_2mm")):
            assert _cell(md, title, p, col) == _ci_text([100 * float(e[key]) for e in eps])
        # flower: taro only (boxwood has none), two equal values → no interval
        flower = [100 * float(e["coverage_flower_2mm"]) for e in eps if e["coverage_flower_2mm"] != ""]
        assert len(flower) == 2 and _cell(md, title, p, "flower coverage 2mm") == _ci_text(flower)
    title = "Organ-aware vs whole-plant planning"
    for key, col in (("coverage_stem_2mm", "stem difference (pp)"), ("coverage_2mm", "coverage difference (pp)")):
        for aware, whole in (("sim", "sim:whole"), ("oracle:stem", "oracle:rich")):
            diff = _paired(_at(steps, aware, key, 8), _at(steps, whole, key, 8))
            assert _cell(md, title, aware, col) == _ci_text([100 * v for v in diff])
    assert _cell(md, title, "oracle:stem", "whole-plant") == "oracle:rich"
    # by hand, stem at 8 of 12 views: (0.7 · 1400 − 0.5 · 1380) · 8/12 / 40 = 4.833 pp (boxwood), 2.417 (taro)
    assert _cell(md, title, "sim", "stem difference (pp)").startswith("3.6 ± ")


def test_completion_ablation_and_stopping_rule(report):
    _, md, steps, _ = report
    title = "Completion ablation"
    rows = md.split(f"## {title}")[1].split("\n## ")[0]
    assert "| whole | model | whole |" in rows and "| sim | truth | sim/truth |" in rows and "semp" not in rows
    model = _at(steps, "whole", "coverage_2mm", 8)
    for c in ("truth", "none"):
        diff = _paired(_at(steps, f"whole/{c}", "coverage_2mm", 8), model)
        line = next(x for x in rows.splitlines() if x.startswith(f"| whole | {c} |"))
        assert line.split("|")[6].strip() == _ci_text([100 * v for v in diff])
    # by hand: truth − model at 8 = (1150 − 1100) / 40 = 1.25 pp (boxwood) and (620 − 600) / 40 = 0.5 pp (taro)
    assert next(x for x in rows.splitlines() if x.startswith("| whole | truth |")).split("|")[6].strip() == \
        _ci_text([1.25, 0.5, 1.25, 0.5])
    title = "Stopping rule"
    # the rule fires at step 5 (boxwood) / 9 (taro) on seed 0, one later on seed 1: views 6, 7, 10, 11
    assert _cell(md, title, "sim", "view fired") == _ci_text([6, 7, 10, 11])
    assert _cell(md, title, "boxwood#0", "sim", table=1) == "6.5"
    assert _cell(md, title, "taro#0", "sim:whole", table=1) == "10.5"
    fired = {("boxwood#0", "0"): 6, ("boxwood#0", "1"): 7, ("taro#0", "0"): 10, ("taro#0", "1"): 11}
    there = {q: next(float(r["coverage_2mm"]) for r in steps if r["planner"] == "sim" and (r["plant"], r["seed"]) == q
                     and int(r["step"]) == v - 1) for q, v in fired.items()}
    assert _cell(md, title, "sim", "difference (pp)") == _ci_text(
        [100 * v for v in _paired(there, _at(steps, "sim", "coverage_2mm", 8))])
    assert _cell(md, title, "sim", "fired") == "4 of 4" and "| whole |" not in \
        md.split("## Stopping rule")[1].split("\n## ")[0]


def test_the_new_sections_are_left_out_without_their_planners(tmp_path):
    run = write_run(tmp_path / "run", ["whole", "semp"], quality=False)
    md = write_report([run], tmp_path / "rep").markdown.read_text()
    for title in ("Budgets", "Views to reach", "Reconstruction quality", "Organ-aware vs whole-plant",
                  "Completion ablation", "Stopping rule"):
        assert f"## {title}" not in md
    for note in ("budgets need even-space with 3/5/8/12 images", "views to reach even-8 need even:11",
                 "reconstruction quality needs precision columns", "organ-aware vs whole-plant needs a planner and "
                 "its :whole variant", "completion ablation needs a planner with more than one --completer",
                 "stopping-rule section needs planners with a stop column"):
        assert note in md
    # even-space alone: no planner to compare, so neither the budgets nor the views-to-even-8 section
    run = write_run(tmp_path / "even", ["even:11", "even:38"])
    md = write_report([run], tmp_path / "rep2").markdown.read_text()
    assert "## Budgets" not in md and "## Views to reach" not in md and "## Reconstruction quality" in md

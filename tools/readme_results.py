"""Write the README's result tables from saved runs, so that no README number is typed by hand.

    .venv/bin/python tools/readme_results.py [--demo runs/demo/nbv] [--planning docs/results/planning]

Fills the blocks between `<!-- BEGIN NAME -->` and `<!-- END NAME -->` in README.md:
- `demo`: the `make demo` table from DEMO/episodes.csv (means over the episodes of each planner);
- `planning`: the headline sections of the planning evaluation's `compare` reports under PLANNING (budgets,
  views to reach even-space-8, organ-aware vs whole-plant, completion ablation; and the budgets of the plants of
  kinds the library does not contain);
- `stereo-real`: Table II on real photographs from eval-stereo's table2.json (default: the shipped model's,
  `make eval-stereo-real`);
- `reproduction`: the GT vs stereo depth section of the committed paper reproduction (REPRODUCTION,
  `make reproduce-paper`'s report.md, copied to docs/results/).
A block whose inputs are missing is left as it is, with a line saying so on stderr.
"""

from __future__ import annotations

import argparse
import csv
import re
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: planner label → (README name, images) for the demo table, in row order.
DEMO_ROWS = {"even:11": "even-space (`even:11`)", "even:4": "even-space (`even:4`)",
             "volumetric": "volumetric", "whole": "WholeNBV (`whole`)", "sim": "SimNBV (`sim`)"}


def shown(path: Path) -> str:
    """A path as the README shows it: relative to the repository when inside it."""
    try:
        return path.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return path.as_posix()


def demo_table(run: Path) -> str | None:
    """The demo's per-planner means from episodes.csv, or None when the run is missing."""
    path = run / "episodes.csv"
    if not path.is_file():
        return None
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    out = ["| planner | images | GT coverage 2 mm | GT coverage 5 mm | precision 2 mm | F-score 2 mm | "
           "observed 2 mm (mean) | planning s/view (median) | system s (modelled) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for label, name in DEMO_ROWS.items():
        eps = [r for r in rows if r["planner"] == label]
        if not eps:
            continue

        def mean(key: str, eps: list[dict] = eps) -> float:
            return statistics.fmean(float(r[key]) for r in eps)
        out.append(f"| {name} | {eps[0]['views']} | {100 * mean('coverage_2mm'):.1f} % | "
                   f"{100 * mean('coverage_5mm'):.1f} % | {100 * mean('precision_2mm'):.1f} % | "
                   f"{100 * mean('fscore_2mm'):.1f} % | {mean('observed_2mm'):,.0f} | "
                   f"{statistics.median(float(r['plan_s_median']) for r in eps):.2f} | {mean('system_s'):.1f} |")
    return "\n".join(out) + f"\n\n{len(rows)} episodes, means over plants (`{shown(run)}/episodes.csv`)."


def sections(report: Path, titles: list[str]) -> list[str]:
    """The `## ` sections of a compare report whose titles start with one of `titles`, headings demoted."""
    if not report.is_file():
        return []
    parts = re.split(r"(?m)^(?=## )", report.read_text())
    out = []
    for t in titles:
        for p in parts:
            if p.startswith(f"## {t}"):
                body = re.sub(r"(?m)^!\[[^\]]*\]\([^)]*\)\n+", "", p)       # figures stay in the report
                out.append("#" + body.strip())
    return out


def planning_block(folder: Path) -> str | None:
    """The planning evaluation's headline sections, or None when its reports are missing."""
    test = sections(folder / "test" / "report.md", ["Budgets", "Views to reach", "Organ-aware",
                                                    "Completion ablation", "Stopping rule"])
    if not test:
        return None
    foreign = sections(folder / "foreign" / "report.md", ["Budgets"])
    text = "\n\n".join(test)
    if foreign:
        text += "\n\n#### Plants of kinds the library does not contain\n\n" + foreign[0].split("\n", 1)[1].strip()
    return text + f"\n\nFrom `{shown(folder)}/test/report.md` and `foreign/report.md` (`make eval-planning`)."


def reproduction_block(report: Path) -> str | None:
    """The paper reproduction's GT vs stereo depth section, or None when the report is missing."""
    found = sections(report, ["Ground-truth vs stereo depth"])
    if not found:
        return None
    return found[0] + f"\n\nFrom `{shown(report)}` (`make reproduce-paper`)."


def fill(readme: str, name: str, body: str) -> str:
    """README text with block `name` replaced by `body`."""
    pat = re.compile(rf"(<!-- BEGIN {name} -->\n).*?(<!-- END {name} -->)", re.S)
    if not pat.search(readme):
        raise SystemExit(f"README.md has no <!-- BEGIN {name} --> … <!-- END {name} --> block")
    return pat.sub(lambda m: m.group(1) + body.strip() + "\n" + m.group(2), readme)


def stereo_real_table(table2: Path) -> str | None:
    """Table II rows (all pixels) of a real-photograph evaluation, or None when the file is missing."""
    import json

    if not table2.is_file():
        return None
    result = json.loads(table2.read_text())
    out = ["| method | Bad 0.5 % | Bad 2.0 % | Bad 4.0 % | Bad 5.0 % | EPE px | density % | s / pair (1 core) |",
           "|---|---|---|---|---|---|---|---|"]
    for label, row in result["rows"].items():
        m = row["all"]
        out.append(f"| {label} | {m['bad_0.5']:.2f} | {m['bad_2.0']:.2f} | {m['bad_4.0']:.2f} | {m['bad_5.0']:.2f} | "
                   f"{m['epe_px']:.2f} | {m['density_pct']:.1f} | {row['s_per_pair']:.2f} |")
    return "\n".join(out) + f"\n\n{result['title']}, {result['pairs']} pair (`{shown(table2)}`)."


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", type=Path, default=ROOT / "runs" / "demo" / "nbv")
    ap.add_argument("--planning", type=Path, default=ROOT / "docs" / "results" / "planning")
    ap.add_argument("--stereo-real", type=Path,
                    default=ROOT / "data" / "models" / "stereo_tiny_eval_real" / "table2.json")
    ap.add_argument("--reproduction", type=Path, default=ROOT / "docs" / "results" / "report.md")
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    args = ap.parse_args()
    text = args.readme.read_text()
    for name, body in (("demo", demo_table(args.demo)), ("planning", planning_block(args.planning)),
                       ("stereo-real", stereo_real_table(args.stereo_real)),
                       ("reproduction", reproduction_block(args.reproduction))):
        if body is None:
            print(f"readme_results: no inputs for the {name} block; left as it is", file=sys.stderr)
        else:
            text = fill(text, name, body)
    tmp = args.readme.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(args.readme)


if __name__ == "__main__":
    main()

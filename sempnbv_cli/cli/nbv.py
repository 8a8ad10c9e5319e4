"""`sempnbv run-nbv` (NBV episodes) and `sempnbv compare` (tables and figures from saved runs)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from sempnbv_cli.cli.common import (
    CacheOpt,
    ConfigOpt,
    NoCacheOpt,
    SetOpt,
    cache_dir,
    console,
    out_console,
    progress_bar,
    user_errors,
)
from sempnbv_cli.cli.flags import ConfigFlags, Flag, Overrides, config_command, split_commas
from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.planners import PLANNERS, parse_planner_list

SECTION = "nbv"


def _planner_specs(values: list[str]) -> list[str]:
    """`--planner` values → planner spec texts, unknown planners refused here (the config holds plain text)."""
    return [s.text for s in parse_planner_list(split_commas(values))]


FLAGS = ConfigFlags(
    NBVConfig, SECTION,
    Flag("planners", ("--planner", "-p"), parse=_planner_specs, metavar="SPEC",
         note=f"comma-separated or repeated; planners: {', '.join(PLANNERS)}; even:n takes every n-th grid view "
              "(even:11: 8 images)"),
    Flag("views", note="even:n runs have their own count"),
    Flag("scene", metavar="test|PATH"),
    Flag("seeds"),
    Flag("seed", note="0 = the scene as it is"),
    Flag("ckpt", metavar="PATH", note="for the planners pred, whole and semp"),
    Flag("plants", parse=list, metavar="PATH", note="from `plants import`, repeatable"),
    Flag("species", note="ids or abbreviations, e.g. B,BH, repeatable"),
    Flag("depth_source", ("--depth",)),
    Flag("options.completer", ("--completer",)),
    Flag("stop_early"),
    Flag("stereo_ckpt", metavar="PATH"),
    Flag("device"),
    Flag("threads"),
    Flag("workers"),
    Flag("executor"),
    Flag("address"),
    Flag("retries"),
)


def _run_nbv(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option(help="Run folder: steps.csv, episodes.csv, clouds/, manifest.")] = Path(
        "runs/nbv"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
    overrides: Overrides | None = None,
    cache: CacheOpt = None,
    no_cache: NoCacheOpt = False,
) -> None:
    """Run NBV episodes: for each plant × planner × seed, view 1 top-down at 0.40 m, then plan → move → capture →
    fuse, with observed voxels and ground-truth coverage at 2 / 5 mm per view. Killed runs resume."""
    with user_errors(ctx):
        cfg = FLAGS.load(config, set_, overrides or {})
        from sempnbv_cli.episodes.runner import run_nbv as run

        with progress_bar() as bar:
            task = bar.add_task("episodes", total=None)

            def hook(event: str, value: Any) -> None:
                if event == "start":
                    bar.update(task, total=value)
                else:
                    note = " (done before)" if event == "skipped" else ""
                    bar.update(task, advance=1, description=f"episodes — {value}{note}")

            res = run(cfg, out, progress=hook, cache_dir=cache_dir(cache, no_cache))
        _print_summary(res.summaries)
        out_console.print(f"{len(res.computed)} episodes run, {len(res.skipped)} done before; "
                          f"steps: {res.steps_csv}; episodes: {res.episodes_csv}; clouds: {res.out / 'clouds'}")


run_nbv = config_command(_run_nbv, FLAGS)


def _print_summary(summaries: list[dict]) -> None:
    """Per planner: episodes, views, mean final coverage / observed voxels at 2 mm, modelled system time."""
    by: dict[str, list[dict]] = {}
    for s in summaries:
        by.setdefault(s["planner"], []).append(s)
    for name, rows in by.items():
        def mean(key: str, rows=rows) -> float:
            vals = [float(r[key]) for r in rows if isinstance(r.get(key), (int, float))]
            return sum(vals) / len(vals) if vals else float("nan")
        console.print(f"  {name:14s} {len(rows):3d} episodes, {mean('views'):4.1f} views: coverage 2 mm "
                      f"{100 * mean('coverage_2mm'):5.1f} %, observed 2 mm {mean('observed_2mm'):9.0f}, "
                      f"system {mean('system_s'):6.1f} s (modelled)", highlight=False)


def compare(
    ctx: typer.Context,
    runs: Annotated[list[Path], typer.Argument(help="Run folders of `run-nbv` (steps.csv + episodes.csv).")],
    out: Annotated[Path, typer.Option(help="Report folder: report.md and PNG figures.")] = Path("runs/compare"),
) -> None:
    """Compare planners from saved runs: Table III (even-8 vs WholeNBV-8 vs SemP-8 per species), Fig. 6–8
    analogues, the oracle curve with its greedy bound, and the modelled system time beside the paper's."""
    with user_errors(ctx):
        from sempnbv_cli.reports.nbv import write_report

        report = write_report(runs, out)
        out_console.print(f"report: {report.markdown}" + (f"; figures: {', '.join(str(p) for p in report.figures)}"
                                                          if report.figures else ""))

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
from sempnbv_cli.config.loader import load_stage_config
from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.errors import InputError
from sempnbv_cli.planners import PLANNERS, parse_planner_list

SECTION = "nbv"
DEPTH_SOURCES = ("gt", "sgbm", "net")


def _split(values: list[str] | None) -> list[str] | None:
    """Repeated and/or comma-separated option values → one list (None when not given)."""
    if not values:
        return None
    return [v.strip() for item in values for v in item.split(",") if v.strip()]


def run_nbv(
    ctx: typer.Context,
    planner: Annotated[list[str] | None, typer.Option(
        "--planner", "-p", help=f"Planner spec(s), comma-separated or repeated: {', '.join(PLANNERS)}; name:arg "
                                "e.g. even:11 (every 11th grid view: 8 images), pred:r1000 (config: planners).")
    ] = None,
    views: Annotated[int | None, typer.Option(help="Images per episode, top-down view included (config: views, 8); "
                                                   "even:n runs have their own count.")] = None,
    scene: Annotated[str | None, typer.Option(help="'test' (the 12 test plants) or a scene JSON file.")] = None,
    seeds: Annotated[int | None, typer.Option(help="Seeds per plant; each re-rolls the plant's yaw and its "
                                                   "neighbours (config: seeds).")] = None,
    seed: Annotated[int | None, typer.Option(help="First seed (config: seed, 0 = the scene as it is).")] = None,
    ckpt: Annotated[Path | None, typer.Option(help="Completion checkpoint for pred/whole/semp "
                                                   "(default: the shipped data/models/completion_tiny.pt).")] = None,
    out: Annotated[Path, typer.Option(help="Run folder: steps.csv, episodes.csv, clouds/, manifest.")] = Path(
        "runs/nbv"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
    workers: Annotated[int | None, typer.Option(help="Parallel episodes (processes); 0 = all cores "
                                                     "(config: workers).")] = None,
    plants: Annotated[list[Path] | None, typer.Option(
        "--plants", help="Imported plant PLYs (from `plants import`) to run on instead of a scene, repeatable.")
    ] = None,
    species: Annotated[list[str] | None, typer.Option(
        "--species", help="Only these species (ids or abbreviations, e.g. B,BH), repeatable.")] = None,
    depth: Annotated[str | None, typer.Option(
        help="Depth of the captures: gt (the renderer's), sgbm (OpenCV SGBM on the rendered stereo pair) or net "
             "(the learned stereo model) (config: depth_source).")] = None,
    stereo_ckpt: Annotated[Path | None, typer.Option(
        help="Stereo checkpoint for --depth net (default: the shipped data/models/stereo_tiny.pt).")] = None,
    device: Annotated[str | None, typer.Option(help="Torch device for the completion model (config: device).")] = None,
    threads: Annotated[int | None, typer.Option(help="Torch / ray-casting threads per worker (config: threads).")
                       ] = None,
    executor: Annotated[str | None, typer.Option(
        help="Where the episodes run: local (processes of this machine) or dask (a Dask cluster: --address, or "
             "a local one of --workers processes); results are identical (config: executor).")] = None,
    address: Annotated[str | None, typer.Option(
        help="Dask scheduler tcp://HOST:PORT for --executor dask; its workers must see --out, --cache and the "
             "checkpoints at the same paths (config: address).")] = None,
    retries: Annotated[int | None, typer.Option(
        help="Re-runs of a failed unit before the run reports it (config: retries, 2).")] = None,
    cache: CacheOpt = None,
    no_cache: NoCacheOpt = False,
) -> None:
    """Run NBV episodes: for each plant × planner × seed, view 1 top-down at 0.40 m, then plan → move → capture →
    fuse, with observed voxels and ground-truth coverage at 2 / 5 mm per view. Killed runs resume."""
    with user_errors(ctx):
        if depth is not None and depth not in DEPTH_SOURCES:
            raise InputError(f"--depth {depth!r}: expected one of {', '.join(DEPTH_SOURCES)}")
        specs = _split(planner)
        if specs is not None:
            specs = [s.text for s in parse_planner_list(specs)]
        flags: dict[str, Any] = {"planners": specs, "views": views, "scene": scene, "seeds": seeds, "seed": seed,
                                 "ckpt": None if ckpt is None else str(ckpt), "workers": workers,
                                 "plants": None if not plants else [str(p) for p in plants],
                                 "species": _split(species), "device": device, "threads": threads,
                                 "depth_source": depth, "executor": executor, "address": address,
                                 "retries": retries,
                                 "stereo_ckpt": None if stereo_ckpt is None else str(stereo_ckpt)}
        cfg = load_stage_config(NBVConfig, SECTION, config, set_, flags)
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

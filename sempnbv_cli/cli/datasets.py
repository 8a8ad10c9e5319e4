"""`sempnbv gen-dataset` and `sempnbv dataset info|show`."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Annotated

import typer

from sempnbv_cli.cli.common import (
    CacheOpt,
    ConfigOpt,
    NoCacheOpt,
    SetOpt,
    cache_dir,
    out_console,
    progress_bar,
    user_errors,
)
from sempnbv_cli.config import DatasetConfig, ScenesConfig, load_stage_config
from sempnbv_cli.config.stereo_generic import StereoGenericRecipe
from sempnbv_cli.datasets.build import build_dataset
from sempnbv_cli.datasets.inspect import dataset_info, show_sample
from sempnbv_cli.datasets.stereo_generic import build_stereo_generic
from sempnbv_cli.errors import InputError
from sempnbv_cli.executors import ExecutorSpec
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.scenes.generate import generate_scene
from sempnbv_cli.scenes.spec import read_scene

app = typer.Typer(help="Inspect dataset files (completion.h5, stereo.h5).", no_args_is_help=True)


def gen_dataset(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option(help="Output folder: shards/, completion.h5, stereo.h5.")] = Path("runs/dataset"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
    kind: Annotated[str, typer.Option(
        help="plant: the plant datasets from rendered scenes; stereo-generic: the procedural shapes stereo set "
             "(stereo_generic.h5, config section stereo_generic) for pre-training stereo networks.")] = "plant",
    only: Annotated[list[str] | None, typer.Option(help="Build only this kind: completion or stereo.")] = None,
    scenes: Annotated[Path | None, typer.Option(
        help="Folder of scene JSON files (from gen-scenes); default: generate them from the config.")] = None,
    n: Annotated[int | None, typer.Option(help="Number of scenes to generate (config: scenes.n); with "
                                               "--kind stereo-generic the number of pairs (stereo_generic.pairs).")
                 ] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of both the scenes and the dataset.")] = None,
    workers: Annotated[int, typer.Option(help="Parallel processes (one scene each); default: all cores.")] = 0,
    executor: Annotated[str, typer.Option(
        help="Where the units (scenes, shards) run: local (processes of this machine) or dask (a Dask cluster: "
             "--address, or a local one of --workers processes); the files are identical.")] = "local",
    address: Annotated[str | None, typer.Option(
        help="Dask scheduler tcp://HOST:PORT for --executor dask; its workers must see --out and --cache at the "
             "same paths.")] = None,
    retries: Annotated[int, typer.Option(help="Re-runs of a failed unit before the stage reports it.")] = 2,
    cache: CacheOpt = None,
    no_cache: NoCacheOpt = False,
) -> None:
    """Render scenes and build completion pairs (8 partials + a 16,384-point complete cloud, paper §III.B)
    and stereo pairs (left/right RGB + ground-truth disparity). Killed runs resume where they stopped."""
    with user_errors(ctx):
        if kind not in ("plant", "stereo-generic"):
            raise InputError(f"--kind {kind!r}: expected plant or stereo-generic")
        spec = ExecutorSpec(executor, address, workers if workers > 0 else (os.cpu_count() or 1), retries)
        if kind == "stereo-generic":
            if only or scenes is not None:
                raise InputError("--only and --scenes apply to --kind plant only")
            _gen_stereo_generic(out, config, set_, n, seed, spec)
            return
        kinds = tuple(only) if only else None
        for k in kinds or ():
            if k not in ("completion", "stereo"):
                raise InputError(f"--only {k!r}: expected completion or stereo")
        dcfg = load_stage_config(DatasetConfig, "dataset", config, set_, {"seed": seed, "kinds": kinds})
        scfg = load_stage_config(ScenesConfig, "scenes", config, set_, {"n": n, "seed": seed, "split": "train"})
        if scenes is not None:
            files = sorted(Path(scenes).glob("*.json"))
            specs = [read_scene(p) for p in files if p.name not in ("manifest.json",)]
            if not specs:
                raise InputError(f"{scenes}: no scene JSON files")
        else:
            specs = [generate_scene(scfg, i) for i in range(scfg.n)]
        with progress_bar() as bar:
            task = bar.add_task(f"scenes ({spec.label()})", total=len(specs))
            paths = build_dataset(dcfg, specs, out, spec.workers, cache_dir(cache, no_cache),
                                  lambda _sid: bar.advance(task), executor=spec, scenes_cfg=scfg,
                                  scene_files=sorted(Path(scenes).glob("*.json")) if scenes is not None else ())
        summary = {k: dataset_info(p)["splits"] for k, p in paths.items()}
        for kind, p in paths.items():
            counts = ", ".join(f"{s} {v['count']}" for s, v in summary[kind].items())
            out_console.print(f"{kind}: {p} ({counts})")


def _gen_stereo_generic(out: Path, config: Path | None, sets: list[str] | None, n: int | None, seed: int | None,
                        spec: ExecutorSpec) -> None:
    """The generic procedural stereo set into out/stereo_generic.h5 (+ stereo_generic.manifest.json)."""
    recipe = load_stage_config(StereoGenericRecipe, "stereo_generic", config, sets, {"pairs": n, "seed": seed})
    record = RunRecord(out, "stereo_generic", recipe, recipe.seed, name="stereo_generic")
    with progress_bar() as bar:
        task = bar.add_task(f"stereo-generic pairs ({spec.label()})", total=recipe.pairs)
        path = build_stereo_generic(recipe, out, spec.workers, lambda k: bar.advance(task, k), executor=spec)
    record.add_output(path)
    splits = dataset_info(path)["splits"]
    record.finish(splits={s: v["count"] for s, v in splits.items()}, executor=spec.describe())
    counts = ", ".join(f"{s} {v['count']}" for s, v in splits.items())
    out_console.print(f"stereo-generic: {path} ({counts})")


@app.command()
def info(
    ctx: typer.Context,
    file: Annotated[Path, typer.Argument(help="completion.h5 or stereo.h5")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a summary.")] = False,
) -> None:
    """Counts per split, class and species, point / pixel statistics and the schema of a dataset file."""
    with user_errors(ctx):
        d = dataset_info(file)
        if as_json:
            out_console.print_json(json.dumps(d))
            return
        out_console.print(f"[bold]{d['file']}[/]: {d['schema']} v{d['schema_version']} ({d['created_by']}), "
                          f"config {str(d['config_sha256'])[:12]}")
        for s, e in d["splits"].items():
            extra = {k: v for k, v in e.items() if k != "count"}
            out_console.print(f"  {s:5s} {e['count']:6d}  {json.dumps(extra) if extra else ''}", highlight=False)


@app.command()
def show(
    ctx: typer.Context,
    file: Annotated[Path, typer.Argument(help="completion.h5 or stereo.h5")],
    index: Annotated[int, typer.Option(help="Sample index (across train, val, test unless --split).")] = 0,
    split: Annotated[str | None, typer.Option(help="Index within this split.")] = None,
    out: Annotated[Path, typer.Option(help="PNG file to write.")] = Path("runs/sample.png"),
) -> None:
    """Draw one sample: the 8 partials and the complete cloud coloured by organ, or left/right/disparity."""
    with user_errors(ctx):
        if split is not None and split not in ("train", "val", "test"):
            raise InputError(f"--split {split!r}: expected train, val or test")
        show_sample(file, index, out, split)
        out_console.print(f"sample figure: {out}")

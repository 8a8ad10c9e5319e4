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
from sempnbv_cli.cli.flags import ConfigFlags, Flag, Overrides, config_command
from sempnbv_cli.config import DatasetConfig, ExecutorFields, ScenesConfig, load_stage_config
from sempnbv_cli.config.stereo_generic import StereoGenericRecipe
from sempnbv_cli.datasets.build import build_dataset
from sempnbv_cli.datasets.inspect import dataset_info, show_sample
from sempnbv_cli.datasets.stereo_generic import build_stereo_generic
from sempnbv_cli.datasets.stereo_real import build_stereo_real
from sempnbv_cli.errors import InputError
from sempnbv_cli.executors import ExecutorSpec
from sempnbv_cli.io.hdf5 import SPLITS
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.scenes.generate import generate_scene
from sempnbv_cli.scenes.spec import read_scene

app = typer.Typer(help="Inspect dataset files (completion.h5, stereo.h5).", no_args_is_help=True)


DATASET_FLAGS = ConfigFlags(
    DatasetConfig, "dataset",
    Flag("kinds", ("--only",), note="repeatable, for --kind plant"),
    Flag("seed", note="also the scenes' seed (scenes.seed) and, with --kind stereo-generic, stereo_generic.seed"),
    Flag("workers"),
    Flag("executor"),
    Flag("address"),
    Flag("retries"),
)
SCENE_FLAGS = ConfigFlags(ScenesConfig, "scenes",
                          Flag("n", note="with --kind stereo-generic the number of pairs (stereo_generic.pairs)"))


def executor_spec(cfg: ExecutorFields) -> ExecutorSpec:
    """Where a stage's units run, from its config's run-level fields (workers 0: all cores)."""
    return ExecutorSpec(cfg.executor, cfg.address, cfg.workers or (os.cpu_count() or 1), cfg.retries)


def _gen_dataset(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option(help="Output folder: shards/, completion.h5, stereo.h5.")] = Path("runs/dataset"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
    kind: Annotated[str, typer.Option(
        metavar="[plant|stereo-generic|stereo-real]",
        help="plant: the plant datasets from rendered scenes; stereo-generic: the procedural shapes stereo set "
             "(stereo_generic.h5, config section stereo_generic) for pre-training stereo networks; stereo-real: "
             "real photographs with ground-truth disparity (stereo_real.h5, Middlebury 2014 Motorcycle as "
             "scikit-image ships it) for testing matchers beyond our renderer.")] = "plant",
    scenes: Annotated[Path | None, typer.Option(
        help="Folder of scene JSON files (from gen-scenes); default: generate them from the config.")] = None,
    overrides: Overrides | None = None,
    cache: CacheOpt = None,
    no_cache: NoCacheOpt = False,
) -> None:
    """Render scenes and build completion pairs (8 partials + a 16,384-point complete cloud, paper §III.B)
    and stereo pairs (left/right RGB + ground-truth disparity). Killed runs resume where they stopped."""
    with user_errors(ctx):
        overrides = overrides or {}
        if kind not in ("plant", "stereo-generic", "stereo-real"):
            raise InputError(f"--kind {kind!r}: expected plant, stereo-generic or stereo-real")
        flags = DATASET_FLAGS.given(overrides)
        if kind == "stereo-real":
            if flags or scenes is not None:
                raise InputError("--kind stereo-real takes only --out (the pair and its calibration are fixed)")
            _gen_stereo_real(out)
            return
        if kind == "stereo-generic":
            if "kinds" in flags or scenes is not None:
                raise InputError("--only and --scenes apply to --kind plant only")
            _gen_stereo_generic(out, config, set_, flags | {"pairs": SCENE_FLAGS.given(overrides).get("n")})
            return
        dcfg = DATASET_FLAGS.load(config, set_, overrides)
        scfg = SCENE_FLAGS.load(config, set_, overrides, {"seed": flags.get("seed"), "split": "train"})
        spec = executor_spec(dcfg)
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


gen_dataset = config_command(_gen_dataset, SCENE_FLAGS, DATASET_FLAGS)


def _gen_stereo_generic(out: Path, config: Path | None, sets: list[str] | None, flags: dict) -> None:
    """The generic procedural stereo set into out/stereo_generic.h5 (+ stereo_generic.manifest.json); `flags`:
    the given dataset flags (seed, run-level fields) and --n as pairs."""
    recipe = load_stage_config(StereoGenericRecipe, "stereo_generic", config, sets, flags,
                               flag_names=DATASET_FLAGS.names | {"pairs": "--n"})
    spec = executor_spec(recipe)
    record = RunRecord(out, "stereo_generic", recipe, recipe.seed, name="stereo_generic")
    with progress_bar() as bar:
        task = bar.add_task(f"stereo-generic pairs ({spec.label()})", total=recipe.pairs)
        path = build_stereo_generic(recipe, out, spec.workers, lambda k: bar.advance(task, k), executor=spec)
    record.add_output(path)
    splits = dataset_info(path)["splits"]
    record.finish(splits={s: v["count"] for s, v in splits.items()}, executor=spec.describe())
    counts = ", ".join(f"{s} {v['count']}" for s, v in splits.items())
    out_console.print(f"stereo-generic: {path} ({counts})")


def _gen_stereo_real(out: Path) -> None:
    """The real-photograph stereo set into out/stereo_real.h5 (+ stereo_real.manifest.json)."""
    record = RunRecord(out, "stereo_real", {}, 0, name="stereo_real")
    path = build_stereo_real(out)
    record.add_output(path)
    splits = dataset_info(path)["splits"]
    record.finish(splits={s: v["count"] for s, v in splits.items()})
    counts = ", ".join(f"{s} {v['count']}" for s, v in splits.items())
    out_console.print(f"stereo-real: {path} ({counts})")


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
        if split is not None and split not in SPLITS:
            raise InputError(f"--split {split!r}: expected one of {', '.join(SPLITS)}")
        show_sample(file, index, out, split)
        out_console.print(f"sample figure: {out}")

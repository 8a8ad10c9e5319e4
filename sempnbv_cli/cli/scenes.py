"""`sempnbv gen-scenes` and `sempnbv scenes show`."""

from __future__ import annotations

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
from sempnbv_cli.config import ScenesConfig
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.plants.library import PlantCache
from sempnbv_cli.render.sheet import scene_overview
from sempnbv_cli.scenes.build import build_scene
from sempnbv_cli.scenes.generate import imported_pool, load_scene, write_scenes

app = typer.Typer(help="Inspect scenes (pot grids of plants).", no_args_is_help=True)


FLAGS = ConfigFlags(ScenesConfig, "scenes", Flag("n"), Flag("split"), Flag("seed"))


def _gen_scenes(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option(help="Folder for the scene JSON files.")] = Path("runs/scenes"),
    overrides: Overrides | None = None,
    plants: Annotated[list[Path] | None, typer.Option(
        help="Place these imported plant PLYs (from `plants import`) instead of the library.")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Write scene specs: rows × cols pot grids (0.60 m spacing), random plants, yaw and offsets; half the
    scenes labelled by organ, half as whole plants (paper §III.B). Re-running resumes."""
    with user_errors(ctx):
        cfg = FLAGS.load(config, set_, overrides or {})
        pool = imported_pool(plants) if plants else None
        with progress_bar() as bar:
            task = bar.add_task("writing scenes", total=cfg.n)
            paths = write_scenes(cfg, out, pool, lambda: bar.advance(task))
        out_console.print(f"{len(paths)} scenes ({cfg.rows} × {cfg.cols}, split {cfg.split}) in {out}")


gen_scenes = config_command(_gen_scenes, FLAGS)


@app.command()
def show(
    ctx: typer.Context,
    scene: Annotated[str, typer.Argument(help="'test' (built-in) or a scene JSON file.")] = "test",
    out: Annotated[Path, typer.Option(help="PNG file to write.")] = Path("runs/scene.png"),
    seed: Annotated[int, typer.Option(help="Seed of the built-in test scene (re-rolls yaw and pots).")] = 0,
    cache: CacheOpt = None,
    no_cache: NoCacheOpt = False,
) -> None:
    """Render an overview of a scene: an oblique view and a labelled top-down map, coloured by organ."""
    with user_errors(ctx):
        spec = load_scene(scene, seed)
        record = RunRecord(out.parent, "scenes", {"scene": scene, "seed": seed}, seed, name=out.name)
        if Path(scene).is_file():
            record.add_input(scene)
        cache_obj = PlantCache(cache_dir(cache, no_cache))
        with progress_bar() as bar:
            task = bar.add_task("building scene", total=1)
            geom = build_scene(spec, cache_obj)
            bar.advance(task)
        names = {p.instance: p.name for p in geom.parts if p.instance > 0}
        xy = {k + 1: (p.x_m, p.y_m) for k, p in enumerate(spec.pots)}
        scene_overview([p.mesh for p in geom.parts], [p.instance for p in geom.parts], names, xy, out,
                       title=f"scene {spec.id} ({spec.labelling} labels, {len(spec.pots)} plants)")
        record.add_output(out)
        record.finish(scene_sha256=geom.sha256())
        out_console.print(f"scene preview: {out}")

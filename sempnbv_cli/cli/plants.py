"""`sempnbv plants …`: list, contact sheet, export and import of plant models."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from sempnbv_cli.cli.common import (
    CacheOpt,
    ConfigOpt,
    NoCacheOpt,
    SetOpt,
    cache_dir,
    console,
    out_console,
    print_table,
    progress_bar,
    user_errors,
)
from sempnbv_cli.cli.flags import split_commas
from sempnbv_cli.config import PlantsConfig, load_stage_config
from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import LabeledMesh
from sempnbv_cli.io.atomic import atomic_path
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.io.ply import write_labeled_ply
from sempnbv_cli.plants.foreign import FOREIGN_SPLIT, export_foreign
from sempnbv_cli.plants.imports import import_plant, list_imported, load_imported
from sempnbv_cli.plants.library import (
    TEST_VARIANT,
    PlantCache,
    PlantRef,
    describe,
    get_species,
    library_models,
)
from sempnbv_cli.plants.pot import PotGeometry, pot_mesh, soil_mesh
from sempnbv_cli.render.sheet import contact_sheet

app = typer.Typer(help="The plant library: 12 procedural species (88 models) and your imported plants.",
                  no_args_is_help=True)

SplitOpt = Annotated[str, typer.Option(help="Which models: train, test or all.")]
LibraryOpt = Annotated[Path, typer.Option(help="Folder of imported plants.")]


def _refs(split: str, species: list[str] | None) -> list[PlantRef]:
    refs = library_models(split)
    if species:
        wanted = {get_species(s).id for s in split_commas(species)}
        refs = [r for r in refs if r.species in wanted]
    return refs


def _load_all(refs: list[PlantRef], cache: PlantCache, library_seed: int) -> list[LabeledMesh]:
    meshes = []
    with progress_bar() as bar:
        task = bar.add_task("generating plants", total=len(refs))
        for r in refs:
            meshes.append(cache.load(r, library_seed))
            bar.advance(task)
    return meshes


@app.command("list")
def list_cmd(
    ctx: typer.Context,
    split: SplitOpt = "all",
    species: Annotated[list[str] | None, typer.Option(
        help="Only these species (ids or abbreviations, e.g. B,BH), repeatable.")] = None,
    library: LibraryOpt = Path("plant_library"),
    csv_out: Annotated[Path | None, typer.Option("--csv", help="Also write the table as CSV.")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    cache: CacheOpt = None,
    no_cache: NoCacheOpt = False,
) -> None:
    """Table of models: species, variant, split, triangles, organ face counts, height × width."""
    with user_errors(ctx):
        cfg = load_stage_config(PlantsConfig, "plants", config, set_)
        refs = _refs(split, species)
        meshes = _load_all(refs, PlantCache(cache_dir(cache, no_cache)), cfg.library_seed)
        rows = [describe(m) for m in meshes]
        for rec in list_imported(library):
            rows.append(describe(load_imported(Path(library) / f"{rec['name']}.ply", name=f"user:{rec['name']}")))
        table = Table(title=f"plant models ({len(rows)})")
        for col in ("species", "variant", "split", "triangles", "stem", "leaf", "flower", "H × W (cm)",
                    "area (m²)"):
            table.add_column(col, justify="left" if col in ("species", "split") else "right")
        for r in rows:
            table.add_row(r["species"], str(r["variant"]), r["split"], f"{r['triangles']:,}",
                          f"{r['stem_faces']:,}", f"{r['leaf_faces']:,}", f"{r['flower_faces']:,}",
                          f"{r['height_m'] * 100:.0f} × {r['width_m'] * 100:.0f}", f"{r['area_m2']:.3f}")
        print_table(table)
        if csv_out is not None:
            with atomic_path(csv_out) as tmp, open(tmp, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
            console.print(f"wrote {csv_out}")


@app.command()
def sheet(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option(help="PNG file to write.")] = Path("runs/sheet.png"),
    split: SplitOpt = "test",
    species: Annotated[list[str] | None, typer.Option(help="Only these species.")] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    cache: CacheOpt = None,
    no_cache: NoCacheOpt = False,
) -> None:
    """Contact sheet like the paper's Fig. 2: top-down and side view per plant, coloured by organ."""
    with user_errors(ctx):
        cfg = load_stage_config(PlantsConfig, "plants", config, set_)
        refs = _refs(split, species)
        if not refs:
            raise InputError("no plant models match the given --split/--species")
        record = RunRecord(out.parent, "plants", cfg, cfg.library_seed, name=out.name)
        meshes = _load_all(refs, PlantCache(cache_dir(cache, no_cache)), cfg.library_seed)
        titles = [f"{get_species(r.species).abbr}" + ("" if r.variant == TEST_VARIANT else f" #{r.variant}")
                  for r in refs]
        with progress_bar() as bar:
            task = bar.add_task("rendering sheet", total=len(meshes))
            contact_sheet(meshes, titles, out, tile_px=cfg.sheet_px, progress=lambda: bar.advance(task))
        record.add_output(out)
        record.finish(models=[r.label for r in refs])
        out_console.print(f"contact sheet: {out}")


@app.command()
def export(
    ctx: typer.Context,
    species: Annotated[str, typer.Argument(help="Species id (e.g. boxwood) or abbreviation (B).")],
    out: Annotated[Path, typer.Option(help="PLY file to write.")],
    variant: Annotated[int | None, typer.Option(help="Variant number (0 is the test model).")] = None,
    split: Annotated[str | None, typer.Option(help="'test' picks the species' test model.")] = None,
    with_pot: Annotated[bool, typer.Option(help="Include a pot with soil (label 0).")] = False,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Export one plant as binary PLY with face properties `label` and `organ`."""
    with user_errors(ctx):
        cfg = load_stage_config(PlantsConfig, "plants", config, set_)
        info = get_species(species)
        if (variant is None) == (split is None):
            raise InputError("give exactly one of --variant K or --split test")
        if split is not None and split != "test":
            raise InputError(f"--split {split!r}: only 'test' names a single model; use --variant for train")
        v = TEST_VARIANT if split == "test" else int(variant)
        mesh = PlantCache(None).load(PlantRef(info.id, v), cfg.library_seed)
        if with_pot:
            pot = PotGeometry()
            mesh = LabeledMesh.concatenate([mesh, pot_mesh(pot), soil_mesh(pot)], mesh.species, mesh.variant,
                                           mesh.split)
        record = RunRecord(out.parent, "plants", cfg, cfg.library_seed, name=out.name)
        write_labeled_ply(out, mesh)
        record.add_output(out)
        record.finish(species=info.id, variant=v)
        out_console.print(f"{info.id} variant {v} ({mesh.split}, {mesh.n_faces:,} triangles): {out}")


@app.command("import")
def import_cmd(
    ctx: typer.Context,
    file: Annotated[Path, typer.Argument(help="PLY (face property 'label') or OBJ/GLB with organ-named parts.")],
    name: Annotated[str, typer.Option(help="Name of the plant in the library (lowercase, - or _).")],
    scale: Annotated[float, typer.Option(help="Multiply coordinates by this (0.001 for millimetres).")] = 1.0,
    up: Annotated[str, typer.Option(help="Up axis of the file: z or y.")] = "z",
    library: LibraryOpt = Path("plant_library"),
    default_label: Annotated[int | None, typer.Option(
        help="Label (1 stem, 2 leaf, 3 flower) for parts whose name names no organ.")] = None,
    force: Annotated[bool, typer.Option(help="Replace a plant of the same name in the library.")] = False,
) -> None:
    """Import your own plant mesh; it can then be placed in scenes and used as an NBV test plant."""
    with user_errors(ctx):
        if default_label is not None and default_label not in (1, 2, 3):
            raise InputError(f"--default-label {default_label}: expected 1 (stem), 2 (leaf) or 3 (flower)")
        path, warnings = import_plant(file, name, library, scale, up, default_label, force)
        for w in warnings:
            console.print(f"[yellow]warning:[/] {w}", highlight=False)
        mesh = load_imported(path, name=f"user:{name}")
        h, w = mesh.height_width_m()
        out_console.print(f"imported {name}: {mesh.n_faces:,} triangles, {h * 100:.1f} × {w * 100:.1f} cm, "
                          f"faces {mesh.label_face_counts()} → {path}")


@app.command()
def foreign(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option(help="Folder to write <name>.ply into, one per foreign plant.")],
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Export the 4 foreign plants (kinds outside the library: sunflower, sedge tuft, echeveria, twining vine)
    as labelled PLY for `sempnbv run-nbv --plants DIR/*.ply`; plants.library_seed seeds them."""
    with user_errors(ctx):
        cfg = load_stage_config(PlantsConfig, "plants", config, set_)
        record = RunRecord(out, "plants", cfg, cfg.library_seed)
        record.accept()
        paths = export_foreign(out, cfg.library_seed)
        for p in paths:
            record.add_output(p)
        record.finish(split=FOREIGN_SPLIT, plants=[p.stem for p in paths])
        for p in paths:
            mesh = load_imported(p)
            h, w = mesh.height_width_m()
            out_console.print(f"{p.stem} ({mesh.n_faces:,} triangles, {h * 100:.0f} × {w * 100:.0f} cm): {p}")

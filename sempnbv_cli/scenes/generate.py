"""Scene generation: random pot grids from a plant split (paper §III.B) and the built-in test scene."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sempnbv_cli.config.models import PotRange, ScenesConfig
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import remove_stale_temps, write_text
from sempnbv_cli.io.manifest import RunRecord, sha256_file
from sempnbv_cli.plants.imports import load_imported
from sempnbv_cli.plants.library import SPECIES, TEST_VARIANT, PlantRef, library_models
from sempnbv_cli.plants.pot import PotGeometry
from sempnbv_cli.scenes.spec import PotSpec, SceneSpec, read_scene

#: The built-in test scene: the 12 test models, in the paper's size order, on a 2 × 6 grid.
TEST_SCENE_ID = "test"


def grid_xy(row: int, col: int, rows: int, cols: int, spacing_m: float) -> tuple[float, float]:
    """World xy (m) of a grid node; the grid is centred on the world origin."""
    return (col - (cols - 1) / 2) * spacing_m, (row - (rows - 1) / 2) * spacing_m


def sample_pot(rng: np.random.Generator, r: PotRange) -> PotGeometry:
    top = float(rng.uniform(*r.top_radius_m))
    return PotGeometry(top_radius_m=top, bottom_radius_m=top * float(rng.uniform(*r.taper)),
                       height_m=float(rng.uniform(*r.height_m)))


def is_organs_scene(index: int, organs_fraction: float) -> bool:
    """Exactly `organs_fraction` of any prefix of scenes (rounded) is organ-labelled, interleaved."""
    return int(np.floor((index + 1) * organs_fraction)) > int(np.floor(index * organs_fraction))


def generate_scene(cfg: ScenesConfig, index: int, pool: list[PlantRef] | None = None) -> SceneSpec:
    """Scene `index` of a run; depends only on (seed, index), so runs can be sharded and resumed."""
    rng = np.random.default_rng([cfg.seed, index])
    models = pool if pool is not None else library_models(cfg.split)
    if not models:
        raise InputError("no plant models to place in scenes")
    pots = []
    for row in range(cfg.rows):
        for col in range(cfg.cols):
            ref = models[int(rng.integers(len(models)))]
            gx, gy = grid_xy(row, col, cfg.rows, cfg.cols, cfg.spacing_m)
            rad = cfg.max_offset_m * np.sqrt(rng.uniform())
            ang = rng.uniform(0, 2 * np.pi)
            pots.append(PotSpec(row, col, gx + rad * np.cos(ang), gy + rad * np.sin(ang),
                                float(rng.uniform(0, 2 * np.pi)), ref, sample_pot(rng, cfg.pot)))
    labelling = "organs" if is_organs_scene(index, cfg.organs_fraction) else "whole"
    return SceneSpec(f"{cfg.split}-{index:04d}", cfg.seed, cfg.split, labelling, cfg.rows, cfg.cols,
                     cfg.spacing_m, tuple(pots), cfg.library_seed)


#: The built-in tuning scene: one extra library variant per species (neither train nor test data).
TUNE_SCENE_ID = "tune"


def _builtin_scene(scene_id: str, split: str, variant_of, seed: int, library_seed: int) -> SceneSpec:
    """One plant per species on a 2 × 6 grid (0.60 m spacing) with organ labels; `variant_of(info)` picks it.
    The seed re-rolls each plant's yaw and pot, not which plants are where."""
    rng = np.random.default_rng([seed, 0x7E57])
    spacing, rows, cols = 0.60, 2, 6
    pots = []
    for k, info in enumerate(SPECIES.values()):
        row, col = divmod(k, cols)
        x, y = grid_xy(row, col, rows, cols, spacing)
        pots.append(PotSpec(row, col, x, y, float(rng.uniform(0, 2 * np.pi)),
                            PlantRef(info.id, variant_of(info)), sample_pot(rng, PotRange())))
    return SceneSpec(scene_id, seed, split, "organs", rows, cols, spacing, tuple(pots), library_seed)


def builtin_test_scene(seed: int = 0, library_seed: int = 0) -> SceneSpec:
    """The 12 held-out test plants on a 2 × 6 grid (0.60 m spacing) with organ labels."""
    return _builtin_scene(TEST_SCENE_ID, "test", lambda _info: TEST_VARIANT, seed, library_seed)


def builtin_tune_scene(seed: int = 0, library_seed: int = 0) -> SceneSpec:
    """The tuning scene: the first extra variant of each species (never train or test data), laid out as the
    test scene, so that planner options are tuned on plants that are not reported."""
    return _builtin_scene(TUNE_SCENE_ID, "extra", lambda info: info.n_train + 1, seed, library_seed)


#: Built-in scene name → builder.
BUILTIN_SCENES = {TEST_SCENE_ID: builtin_test_scene, TUNE_SCENE_ID: builtin_tune_scene}


def load_scene(name_or_path: str, seed: int = 0) -> SceneSpec:
    """A built-in scene (`test`, `tune`) or a path to a scene JSON file."""
    if name_or_path in BUILTIN_SCENES:
        return BUILTIN_SCENES[name_or_path](seed)
    return read_scene(name_or_path)


def imported_pool(paths: list[str | Path]) -> list[PlantRef]:
    """PlantRefs for imported plant PLYs (from `sempnbv plants import`), with their hashes recorded
    so that a scene refuses to build if the mesh changes later."""
    refs = []
    for p in paths:
        p = Path(p)
        load_imported(p)  # validates now, with a clear error, rather than at render time
        refs.append(PlantRef(f"user:{p.stem}", 0, str(p.resolve()), sha256_file(p)))
    return refs


def write_scenes(cfg: ScenesConfig, out_dir: str | Path, pool: list[PlantRef] | None = None,
                 progress: Callable[[], None] | None = None) -> list[Path]:
    """Write scene specs `<out>/<split>-<index>.json` plus `scenes.csv`, a resolved config and a manifest.

    Re-running skips scenes already written identically, so an interrupted run resumes; the folder is locked
    while the scenes are written."""
    out = Path(out_dir)
    paths, rows = [], ["id,labelling,rows,cols,plants"]
    with RunRecord(out, "scenes", cfg, cfg.seed, lock=True) as record:
        record.accept()
        remove_stale_temps(out)             # of a killed run: the lock says no other run writes here
        for p in pool or []:
            record.add_input(p.mesh_path)
        for i in range(cfg.n):
            spec = generate_scene(cfg, i, pool)
            path = out / f"{spec.id}.json"
            try:
                same = path.is_file() and json.loads(path.read_text()) == spec.to_json()
            except (json.JSONDecodeError, UnicodeDecodeError):
                same = False
            if not same:
                spec.save(path)
            paths.append(path)
            record.add_output(path)
            rows.append(f"{spec.id},{spec.labelling},{spec.rows},{spec.cols},"
                        + ";".join(p.plant.label for p in spec.pots))
            if progress is not None:
                progress()
        write_text(out / "scenes.csv", "\n".join(rows) + "\n")
        record.add_output(out / "scenes.csv")
        record.finish(n_scenes=cfg.n)
    return paths

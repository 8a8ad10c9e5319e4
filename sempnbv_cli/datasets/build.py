"""The data factory: scenes → renders → completion pairs and stereo pairs, one shard per scene.

Shards are written atomically and skipped on re-run, so a killed run resumes (a damaged shard is named and
rebuilt); the final HDF5 files are merged from the shards in scene order, so the result does not depend on the
number of workers. The stage writes its own run record (docs/datasets.md).
"""

from __future__ import annotations

import hashlib
import json
import sys
import zipfile
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from sempnbv_cli.config.models import DatasetConfig, ScenesConfig, result_dump
from sempnbv_cli.datasets.completion import make_pairs
from sempnbv_cli.datasets.inspect import dataset_info
from sempnbv_cli.datasets.splits import model_splits, split_for
from sempnbv_cli.datasets.stereo import stereo_sample
from sempnbv_cli.errors import InputError
from sempnbv_cli.executors import ExecutorSpec, Unit, run_units
from sempnbv_cli.io.atomic import atomic_path, remove_stale_temps, write_json, write_text
from sempnbv_cli.io.hdf5 import COMPLETION, STEREO, H5Writer
from sempnbv_cli.io.manifest import RunRecord
from sempnbv_cli.plants.library import PlantCache
from sempnbv_cli.render.raycast import RaycastRenderer
from sempnbv_cli.scenes.build import build_scene
from sempnbv_cli.scenes.spec import SceneSpec
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics, intrinsics_preset
from sempnbv_cli.sensors.samplers import sample_dataset_views
from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M


def camera(cfg: DatasetConfig) -> CameraIntrinsics:
    return intrinsics_preset(cfg.camera, cfg.width_px, cfg.height_px)


def config_sha256(cfg: DatasetConfig, scenes: list[SceneSpec]) -> str:
    """Identity of a dataset build: its recipe and every scene spec."""
    blob = json.dumps({"dataset": result_dump(cfg), "scenes": [s.to_json() for s in scenes]},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _scene_rng(cfg: DatasetConfig, spec: SceneSpec, stream: int) -> np.random.Generator:
    """Independent streams per scene and per kind: building stereo pairs never changes completion pairs."""
    return np.random.default_rng([cfg.seed, zlib.crc32(spec.id.encode()), stream])


def scene_shards(spec: SceneSpec, cfg: DatasetConfig, cache_dir: str | None, nthreads: int = 0
                 ) -> dict[str, dict[str, np.ndarray]]:
    """Render one scene and build its completion rows and stereo rows ({kind: {column: array}})."""
    geom = build_scene(spec, PlantCache(cache_dir))
    renderer = RaycastRenderer([p.mesh for p in geom.parts], [p.instance for p in geom.parts], nthreads=nthreads)
    intr = camera(cfg)
    table = model_splits(cfg.model_splits)
    out: dict[str, dict[str, np.ndarray]] = {}
    if "completion" in cfg.kinds:
        rng = _scene_rng(cfg, spec, 0)
        recipe = cfg.completion
        classes = recipe.classes if spec.labelling == "organs" else tuple(c for c in recipe.classes if c == "whole")
        rows: dict[str, list] = {k: [] for k in (
            "split", "class", "species", "model_id", "scene", "instance", "offset", "centre_world", "complete",
            "complete_semantic", "partial", "partial_semantic", "partial_count")}
        for k, pot in enumerate(spec.pots):
            inst = k + 1
            split = split_for(pot.plant, table)
            poses = sample_dataset_views(rng, recipe.views_per_plant, geom.plant(inst).bbox_centre(),
                                         cfg.view_radius_m, cfg.aim_cube_m)
            views = []
            for T in poses:
                frame = renderer.render(T, intr, rgb=False)
                views.append(frame.to_points(mask=frame.instance == inst))
            for pair in (p for cls in classes for p in make_pairs(views, cls, recipe, rng)):
                for key, value in (("split", split), ("class", pair.cls), ("species", pot.plant.species),
                                   ("model_id", pot.plant.label), ("scene", spec.id), ("instance", inst),
                                   ("offset", pair.offset), ("centre_world", pair.centre_world),
                                   ("complete", pair.complete), ("complete_semantic", pair.complete_semantic),
                                   ("partial", pair.partial), ("partial_semantic", pair.partial_semantic),
                                   ("partial_count", pair.partial_count)):
                    rows[key].append(value)
        out["completion"] = _stack(rows)
    if "stereo" in cfg.kinds and cfg.stereo.pairs_per_scene > 0:
        rng = _scene_rng(cfg, spec, 1)
        srows: dict[str, list] = {k: [] for k in ("split", "scene", "instance", "T_world_cam", "left", "right",
                                                   "disparity", "valid", "semantic")}
        for _ in range(cfg.stereo.pairs_per_scene):
            inst = int(rng.integers(len(spec.pots))) + 1
            T = sample_dataset_views(rng, 1, geom.plant(inst).bbox_centre(), cfg.view_radius_m, cfg.aim_cube_m)[0]
            frame = renderer.render(T, intr, rgb=True, rng=rng)
            sample = stereo_sample(frame, cfg.stereo.max_disparity_px)
            srows["split"].append("test" if rng.random() < cfg.stereo.test_fraction else "train")
            srows["scene"].append(spec.id)
            srows["instance"].append(inst)
            srows["T_world_cam"].append(T)
            for key in ("left", "right", "disparity", "valid", "semantic"):
                srows[key].append(sample[key])
        out["stereo"] = _stack(srows)
    return out


_STRINGS = {"split": "S8", "class": "S8", "species": "S40", "model_id": "S48", "scene": "S40"}


def _stack(rows: dict[str, list]) -> dict[str, np.ndarray]:
    out = {}
    for k, v in rows.items():
        if k in _STRINGS:
            out[k] = np.array(v, dtype=_STRINGS[k]).reshape(-1)
        elif k == "instance":
            out[k] = np.array(v, dtype=np.uint16).reshape(-1)
        else:
            out[k] = np.stack(v) if v else np.zeros((0,))
    return out


def shard_path(shard_dir: Path, spec: SceneSpec, kind: str) -> Path:
    return shard_dir / f"{spec.id}.{kind}.npz"


def _build_shard_files(spec_json: dict, cfg_json: dict, shard_dir: str, cache_dir: str | None,
                       nthreads: int) -> str:
    """Worker entry point (picklable): build one scene's shards and write them atomically."""
    spec = SceneSpec.from_json(spec_json)
    cfg = DatasetConfig.model_validate(cfg_json)
    shards = scene_shards(spec, cfg, cache_dir, nthreads)
    for kind in cfg.kinds:
        rows = shards.get(kind, {})
        with atomic_path(shard_path(Path(shard_dir), spec, kind)) as tmp, open(tmp, "wb") as f:
            np.savez_compressed(f, **rows)
    return spec.id


def shard_damage(path: Path) -> str | None:
    """Why the shard at `path` cannot be read back (its zip directory or a member's CRC is broken: a file cut
    short by a full disk or a copy), or None when every array of it loads."""
    try:
        with np.load(path) as z:
            for k in z.files:
                z[k]
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        return f"{type(e).__name__}: {' '.join(str(e).split())}"
    return None


def _todo(scenes: list[SceneSpec], kinds: tuple[str, ...], shard_dir: Path, log: Callable[[str], None]
          ) -> tuple[list[SceneSpec], list[str]]:
    """The scenes whose shards are missing or damaged (a damaged shard is named in `log` and deleted, so that
    its scene is built again), and the names of the damaged shards."""
    todo, damaged = [], []
    for s in scenes:
        redo = False
        for k in kinds:
            path = shard_path(shard_dir, s, k)
            if not path.is_file():
                redo = True
                continue
            why = shard_damage(path)
            if why is not None:
                log(f"{path}: damaged shard ({why}); rebuilding scene {s.id}")
                damaged.append(path.name)
                path.unlink()
                redo = True
        if redo:
            todo.append(s)
    return todo, damaged


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def build_dataset(cfg: DatasetConfig, scenes: list[SceneSpec], out_dir: str | Path, workers: int = 1,
                  cache_dir: str | Path | None = None, progress: Callable[[str], None] | None = None,
                  executor: ExecutorSpec | None = None, scenes_cfg: ScenesConfig | None = None,
                  scene_files: Sequence[str | Path] = (), log: Callable[[str], None] | None = None
                  ) -> dict[str, Path]:
    """Build (or resume) the dataset of `scenes` into `out_dir`: shards/, completion.h5, stereo.h5, and the run
    record (resolved_config.yaml with `scenes_cfg` when given, manifest.json naming the `scene_files` read).

    One unit per scene writes that scene's shards; `executor` says where the units run (default: a local pool
    of `workers` processes). Returns {kind: path}. The folder is locked while the build lasts. Shards made with
    another config make this refuse, naming the folder, and change nothing; a damaged shard is named in `log`
    (default: stderr) and rebuilt; scenes that still fail after their retries raise UnitsFailed naming them,
    after the other scenes' shards are written."""
    out = Path(out_dir)
    shard_dir = out / "shards"
    sha = config_sha256(cfg, scenes)
    stamp = shard_dir / "config_sha256.txt"
    sections = {"scenes": scenes_cfg, "dataset": cfg} if scenes_cfg is not None else {"dataset": cfg}
    with RunRecord(out, "dataset", sections, cfg.seed, lock=True) as record:
        if stamp.is_file() and stamp.read_text().strip() != sha:
            raise InputError(f"{shard_dir}: shards were built with a different config or scenes; "
                             "use another --out or delete that folder")
        record.accept()
        shard_dir.mkdir(parents=True, exist_ok=True)
        for folder in (out, shard_dir):
            remove_stale_temps(folder)          # of a killed run: the lock says no other run writes here
        write_text(stamp, sha + "\n")
        for p in scene_files:
            record.add_input(p)
        todo, damaged = _todo(scenes, cfg.kinds, shard_dir, log or _stderr)
        for s in scenes:
            if s not in todo and progress is not None:
                progress(s.id)
        spec = executor or ExecutorSpec("local", workers=max(1, workers))
        cfg_json = cfg.model_dump(mode="json")
        cache = None if cache_dir is None else str(Path(cache_dir).absolute())
        # in this process the renderer may use every core; a worker gets one thread (processes share the cores)
        nthreads = 0 if spec.in_process(len(todo)) else 1
        # absolute paths: a worker may run on another machine, in another working directory
        units = [Unit(f"scene {s.id}", _build_shard_files,
                      (s.to_json(), cfg_json, str(shard_dir.absolute()), cache, nthreads)) for s in todo]
        run_units(units, spec, None if progress is None else lambda _u, sid: progress(sid))
        paths = merge_shards(cfg, scenes, out, sha)
        for p in paths.values():
            record.add_output(p)
        splits = {k: {s: v["count"] for s, v in dataset_info(p)["splits"].items()} for k, p in paths.items()}
        record.finish(n_scenes=len(scenes), splits=splits, computed=len(todo), skipped=len(scenes) - len(todo),
                      rebuilt_shards=damaged, executor=spec.describe())
    return paths


def merge_shards(cfg: DatasetConfig, scenes: list[SceneSpec], out: Path, sha: str) -> dict[str, Path]:
    """Concatenate the shards in scene order into one HDF5 file per kind (atomically)."""
    intr = camera(cfg)
    paths = {}
    for kind in cfg.kinds:
        schema = COMPLETION if kind == "completion" else STEREO
        attrs = {"n_scenes": len(scenes), "camera": cfg.camera}
        if kind == "stereo":
            attrs.update(baseline_m=STEREO_BASELINE_M, K=intr.K, width_px=intr.width_px, height_px=intr.height_px)
        path = out / f"{kind}.h5"
        with H5Writer(path, schema, sha, attrs) as w:
            for s in scenes:
                _merge_shard(w, shard_path(out / "shards", s, kind))
        paths[kind] = path
    write_json(out / "dataset_index.json", {"config_sha256": sha, "scenes": [s.id for s in scenes],
                                            "files": {k: str(p) for k, p in paths.items()}})
    return paths


def _merge_shard(w: H5Writer, path: Path) -> None:
    """Append one shard's rows to their splits; a shard that cannot be read is an InputError naming it."""
    try:
        with np.load(path) as z:
            if "split" not in z.files:
                return
            split = z["split"].astype(str)
            cols = {k: z[k] for k in z.files if k != "split"}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        raise InputError(f"{path}: damaged shard ({type(e).__name__}); re-run the command to rebuild it") from None
    for name in ("train", "val", "test"):
        sel = split == name
        if sel.any():
            w.append(name, {k: v[sel] for k, v in cols.items()})

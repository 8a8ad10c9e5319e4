"""`sempnbv run-nbv`: every plant × planner × seed episode, in parallel, resumable per episode.

Work is split into units that a process pool or a Dask cluster runs (`sempnbv_cli.executors`): the first
unit of a (plant, seed) builds its scene, renders the candidate views once (ground-truth visibility and the
greedy bound, cached in `visibility/`) and runs the ground-truth planners (the oracle) on those very renders;
the other episodes of that (plant, seed) follow as one unit each. Each episode writes its PLY, then its JSON
record, atomically; a re-run skips episodes whose record exists, so a killed run resumes. The CSVs are rebuilt
from the records in plant, planner, seed order, so they do not depend on the number of workers, the executor
or interruptions. A unit that fails is retried; one that still fails is named in the run's error once the
others have finished.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import sempnbv_cli
from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.episodes.capture import TargetCamera, check_depth_source, episode_intrinsics, make_disparity_fn
from sempnbv_cli.episodes.episode import depth_label, episode_views, run_episode
from sempnbv_cli.episodes.results import (
    cloud_path,
    episode_json_path,
    read_episode_json,
    step_columns,
    visibility_path,
    write_csv,
    write_episode_json,
)
from sempnbv_cli.episodes.targets import TargetPlant, build_target_geometry, resolve_targets
from sempnbv_cli.episodes.visibility import (
    compute_visibility,
    ground_truth_samples,
    load_visibility,
    save_visibility,
)
from sempnbv_cli.errors import InputError
from sempnbv_cli.executors import ExecutorSpec, Unit, UnitsReport, run_units
from sempnbv_cli.io.atomic import remove_stale_temps, write_text
from sempnbv_cli.io.manifest import RunRecord, sha256_file
from sempnbv_cli.io.ply import write_points_ply
from sempnbv_cli.planners import PlannerSpec, make_planner, parse_planner_list
from sempnbv_cli.planners.completers import make_completer
from sempnbv_cli.plants.library import PlantCache
from sempnbv_cli.robot.arm import ArmModel
from sempnbv_cli.robot.timing import SystemTimeModel
from sempnbv_cli.scenes.generate import BUILTIN_SCENES

#: The shipped completion model (repository `data/models/`), used when nbv.ckpt is not set.
DEFAULT_CKPT = Path(sempnbv_cli.__file__).resolve().parent.parent / "data" / "models" / "completion_tiny.pt"
#: Config fields that do not change an episode's result (so a run folder may be extended with them).
NON_RESULT_FIELDS = ("planners", "seeds", "seed", "species", "workers", "threads", "device", "ckpt", "executor",
                     "address", "retries")
#: Config fields that only stereo depth reads: ground-truth-depth episodes do not depend on them.
STEREO_FIELDS = ("stereo_ckpt", "stereo_filters", "sgbm")
#: Episode-order columns of episodes.csv before the summary values.
BOUND_COLUMNS = ("plant", "species", "seed", "k")

#: progress(event, value): ("start", total episodes), then per episode ("done", name) when it finished now or
#: ("skipped", name) when it had finished before.
Progress = Callable[[str, Any], None]


@dataclass(frozen=True)
class PlannerInfo:
    """A planner of the run: its spec, label (planner.name, e.g. even:11; with stereo depth suffixed by the
    depth source, e.g. even:11@sgbm), views and model needs."""

    spec: PlannerSpec
    label: str
    views: int
    needs_completer: bool
    needs_ground_truth: bool
    #: model, truth or none for a planner that needs a completer, else None
    completer: str | None = None


@dataclass(frozen=True)
class EpisodeKey:
    target: TargetPlant
    planner: PlannerInfo
    seed: int

    @property
    def name(self) -> str:
        return f"{self.target.plant_id} / {self.planner.label} / seed {self.seed}"


@dataclass
class NBVRun:
    """What a run produced: the output paths and the per-episode summaries (episodes.csv rows)."""

    out: Path
    steps_csv: Path
    episodes_csv: Path
    bounds_csv: Path
    summaries: list[dict[str, Any]] = field(default_factory=list)
    computed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def resolve_planners(cfg: NBVConfig) -> list[PlannerInfo]:
    """Parse and build every planner once (a bad spec or argument fails here, before any work)."""
    out = []
    for spec in parse_planner_list(cfg.planners):
        p = make_planner(spec, cfg.options)
        label = depth_label(str(getattr(p, "name", spec.text)), cfg.depth_source)
        out.append(PlannerInfo(spec, label, episode_views(p, cfg.views),
                               bool(getattr(p, "needs_completer", False)),
                               bool(getattr(p, "needs_ground_truth", False)), getattr(p, "completer_mode", None)))
    labels = [p.label for p in out]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise InputError(f"planner {dup[0]!r} is given twice")
    return out


def resolve_checkpoint(cfg: NBVConfig, planners: list[PlannerInfo]) -> Path | None:
    """The completion checkpoint when a planner needs one (nbv.ckpt or DEFAULT_CKPT); a missing file is a
    one-line InputError naming the planners that need it."""
    need = [p.label for p in planners if p.needs_completer and p.completer == "model"]
    if not need:
        return None
    path = Path(cfg.ckpt) if cfg.ckpt else DEFAULT_CKPT
    if not path.is_file():
        raise InputError(f"completion checkpoint {path} not found (needed by planner {', '.join(need)}); "
                         "train one with `sempnbv train-completion` and pass --ckpt PATH")
    return path


def config_stamp(cfg: NBVConfig) -> str:
    """Hash of the fields that determine an episode's result (the stereo settings only for stereo depth, so that
    a ground-truth-depth run folder resumes whatever they are)."""
    d = cfg.model_dump(mode="json")
    for k in NON_RESULT_FIELDS + (STEREO_FIELDS if cfg.depth_source == "gt" else ()):
        d.pop(k, None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def _check_stamp(out: Path, stamp: str) -> None:
    path = out / "episodes" / "config_sha256.txt"
    if path.is_file() and path.read_text().strip() != stamp:
        raise InputError(f"{out}: its episodes were run with a different nbv config (views, camera, scene, "
                         "metrics, options …); use another --out or delete that folder")


def _finished(out: Path, key: EpisodeKey, ckpt_sha: str | None) -> bool:
    rec = read_episode_json(episode_json_path(out, key.target.plant_id, key.planner.label, key.seed))
    if rec is None:
        return False
    if key.planner.completer == "model" and rec.get("ckpt_sha256") != ckpt_sha:
        raise InputError(f"{out}: episode {key.name} was run with another completion checkpoint; "
                         "use another --out or delete that episode's file")
    return True


def _unit(cfg_json: dict, target: TargetPlant, seed: int, planners: list[PlannerInfo], out: str,
          cache_dir: str | None, ckpt: str | None, ckpt_sha: str | None, k_max: int, timing: SystemTimeModel,
          on_done: Callable[[str], None] | None = None) -> list[str]:
    """Worker entry point (picklable): build the (plant, seed) scene, load or compute its visibility, run the
    given episodes, write their files. Returns the names of the unit's episodes (and, in-process, reports each
    one to `on_done` as soon as its files are written). Episodes whose record exists were written by an earlier
    attempt of this unit (the run only gives a unit unfinished episodes): a retry does not run them again."""
    cfg = NBVConfig.model_validate(cfg_json)
    out_dir = Path(out)
    done = [EpisodeKey(target, p, seed).name for p in planners
            if read_episode_json(episode_json_path(out_dir, target.plant_id, p.label, seed)) is not None]
    planners = [p for p in planners if EpisodeKey(target, p, seed).name not in done]
    if not planners:
        return done
    geom = build_target_geometry(target, seed, PlantCache(cache_dir), cfg.radius_m)
    camera = TargetCamera(geom.parts, geom.instance, episode_intrinsics(cfg), cfg.depth_trunc_m, cfg.threads,
                          disparity_fn=make_disparity_fn(cfg), noise_seed=seed)
    gt = ground_truth_samples(geom.target, cfg, target.plant_id, seed)
    vpath = visibility_path(out_dir, target.plant_id, seed)
    vis = load_visibility(vpath) if cfg.visibility else None
    arm = ArmModel(cfg.arm, geom.centre_world)
    if vis is None and cfg.visibility:
        reach = arm.is_reachable if cfg.arm.check_reachability else (lambda _T: True)
        vis = compute_visibility(camera, gt, geom.centre_world, cfg, reach, k_max)
        save_visibility(vpath, vis)
    if vis is not None and vis.counts[vis.top_index] == 0:
        raise InputError(f"plant {target.plant_id}: the top-down view {cfg.radius_m:.2f} m above the plant point "
                         "sees no point of the plant (occluded or outside the image)")
    if not any(p.needs_ground_truth for p in planners):
        camera.forget()
    completers = {m: make_completer(m, ckpt, cfg.device, cfg.threads, gt)
                  for m in sorted({p.completer for p in planners if p.needs_completer})}
    for p in planners:
        res = run_episode(cfg, target, geom, p.spec, seed, vis, camera, completers.get(p.completer),
                          gt=gt, arm=arm, timing=timing)
        ply = cloud_path(out_dir, target.plant_id, p.label, seed)
        write_points_ply(ply, res.fused, {"plant": target.plant_id, "planner": p.label, "seed": str(seed)})
        summary = dict(res.summary, cloud_ply=str(ply.relative_to(out_dir)))
        meta = {"plant": target.plant_id, "species": target.species, "planner": p.label, "seed": seed,
                "ckpt_sha256": ckpt_sha if p.completer == "model" else None,
                "poses": res.poses.tolist()}
        write_episode_json(episode_json_path(out_dir, target.plant_id, p.label, seed), res.rows, summary,
                           res.info, meta)
        done.append(EpisodeKey(target, p, seed).name)
        if on_done is not None:
            on_done(done[-1])
    return done


def run_nbv(cfg: NBVConfig, out: str | Path, workers: int | None = None, cache_dir: str | Path | None = None,
            progress: Progress | None = None) -> NBVRun:
    """Run (or resume) every episode of `cfg` into `out`; write steps.csv, episodes.csv, bounds.csv (over every
    episode record of the folder, this command's and earlier ones'), resolved_config.yaml and the manifest.
    workers: parallel processes (None: nbv.workers; 0: all cores; 1: in this process), or the size of the local
    Dask cluster with nbv.executor dask and no nbv.address. The folder is locked while the run lasts; a run that
    is refused (another config, another checkpoint, the folder in use) changes nothing in it. Episodes that still
    fail after nbv.retries re-runs raise UnitsFailed naming them, after the others have finished (their files
    are kept)."""
    n_workers = (cfg.workers if workers is None else workers) or (os.cpu_count() or 1)
    executor = ExecutorSpec(cfg.executor, cfg.address, n_workers, cfg.retries)
    check_depth_source(cfg)
    episode_intrinsics(cfg)
    planners = resolve_planners(cfg)
    ckpt = resolve_checkpoint(cfg, planners)
    ckpt_sha = sha256_file(ckpt) if ckpt is not None else None
    targets = resolve_targets(cfg.scene, cfg.plants, cfg.species, cfg.plant_pot)
    seeds = [cfg.seed + i for i in range(cfg.seeds)]
    out_dir = Path(out)
    with RunRecord(out_dir, "nbv", cfg, cfg.seed, lock=True) as record:
        stamp = config_stamp(cfg)
        _check_stamp(out_dir, stamp)
        keys = [EpisodeKey(t, p, s) for t in targets for p in planners for s in seeds]
        run = NBVRun(out_dir, out_dir / "steps.csv", out_dir / "episodes.csv", out_dir / "bounds.csv")
        todo: dict[tuple[int, int], list[PlannerInfo]] = {}
        finished = [_finished(out_dir, key, ckpt_sha) for key in keys]     # may refuse: another checkpoint
        _accept(record, out_dir, stamp)
        for p in [*cfg.plants, *([cfg.scene] if cfg.scene not in BUILTIN_SCENES and not cfg.plants else [])]:
            record.add_input(p)
        if ckpt is not None:
            record.add_input(ckpt)
        if progress is not None:
            progress("start", len(keys))
        for key, done in zip(keys, finished, strict=True):
            if done:
                run.skipped.append(key.name)
                if progress is not None:
                    progress("skipped", key.name)
            else:
                todo.setdefault((targets.index(key.target), key.seed), []).append(key.planner)
        common = _unit_common(out_dir, cache_dir, ckpt, ckpt_sha, max(p.views for p in planners), cfg)
        report = _run_todo(cfg, executor, targets, todo, common, run, progress)
        _write_tables(run, keys)
        for p in (run.steps_csv, run.episodes_csv, run.bounds_csv):
            record.add_output(p)
        record.finish(episodes=len(keys), computed=len(run.computed), skipped=len(run.skipped),
                      planners=[p.label for p in planners], plants=[t.plant_id for t in targets], seeds=seeds,
                      episodes_in_folder=len(run.summaries), checkpoint=None if ckpt is None else str(ckpt),
                      system_time="modelled", executor=executor.describe(),
                      retried_units={k: list(v) for k, v in report.retried.items()})
    return run


#: Sub-folders of a run folder whose files the runner writes (atomically; a killed run leaves temporaries).
RUN_SUBFOLDERS = ("episodes", "clouds", "visibility")


def _accept(record: RunRecord, out: Path, stamp: str) -> None:
    """The run passed its checks: write the config stamp and the resolved config, remove the temporaries that a
    killed run left in the folder (the lock says no other run writes there)."""
    record.accept()
    for folder in (out, *(out / d for d in RUN_SUBFOLDERS)):
        remove_stale_temps(folder)
    write_text(out / "episodes" / "config_sha256.txt", stamp + "\n")


def _unit_common(out: Path, cache_dir: str | Path | None, ckpt: Path | None, ckpt_sha: str | None, k_max: int,
                 cfg: NBVConfig) -> tuple:
    """The unit arguments shared by every episode; absolute paths: a worker may run on another machine, in
    another working directory."""
    return (str(out.absolute()), None if cache_dir is None else str(Path(cache_dir).absolute()),
            None if ckpt is None else str(ckpt.absolute()), ckpt_sha, k_max,
            SystemTimeModel.fit_to_paper(cfg.arm))  # the fit depends on cfg.arm only


def _run_todo(cfg: NBVConfig, executor: ExecutorSpec, targets: list[TargetPlant],
              todo: dict[tuple[int, int], list[PlannerInfo]], common: tuple, run: NBVRun,
              progress: Progress | None) -> UnitsReport:
    """Run the unfinished episodes on `executor`, recording each finished one in `run.computed`."""
    worker_cfg = cfg if cfg.stereo_ckpt is None else cfg.model_copy(
        update={"stereo_ckpt": str(Path(cfg.stereo_ckpt).absolute())})
    cfg_json = worker_cfg.model_dump(mode="json")

    def finished(names: list[str]) -> None:
        for name in names:
            run.computed.append(name)
            if progress is not None:
                progress("done", name)

    if executor.in_process(sum(len(v) for v in todo.values())):
        # one unit per (plant, seed), each episode reported as soon as its files are written
        units = [_episodes_unit(cfg_json, targets[ti], seed, plist, common, on_done=lambda name: finished([name]))
                 for (ti, seed), plist in todo.items()]
        return run_units(units, executor)
    units = _pool_units(cfg_json, targets, todo, common, run.out)
    return run_units(units, executor, lambda _u, names: finished(names))


def _episodes_unit(cfg_json: dict, target: TargetPlant, seed: int, planners: list[PlannerInfo], common: tuple,
                   then: tuple[Unit, ...] = (), on_done: Callable[[str], None] | None = None) -> Unit:
    """The unit running `planners` on (target, seed), named after its episode (or its plant, seed, planners)."""
    name = (EpisodeKey(target, planners[0], seed).name if len(planners) == 1
            else f"{target.plant_id} / seed {seed} ({', '.join(p.label for p in planners)})")
    fn = _unit if on_done is None else functools.partial(_unit, on_done=on_done)
    return Unit(name, fn, (cfg_json, target, seed, planners, *common), then)


def _pool_units(cfg_json: dict, targets: list[TargetPlant], todo: dict[tuple[int, int], list[PlannerInfo]],
                common: tuple, out_dir: Path) -> list[Unit]:
    """The units of a parallel run, one episode each where possible: a (plant, seed) without a visibility cache
    first runs one unit (visibility + its ground-truth planners); its other episodes follow once it finished."""
    units = []
    for (ti, seed), plist in todo.items():
        t = targets[ti]
        if not cfg_json["visibility"] or load_visibility(visibility_path(out_dir, t.plant_id, seed)) is not None:
            units += [_episodes_unit(cfg_json, t, seed, [p], common) for p in plist]
            continue
        first = [p for p in plist if p.needs_ground_truth] or plist[:1]
        then = tuple(_episodes_unit(cfg_json, t, seed, [p], common) for p in plist if p not in first)
        units.append(_episodes_unit(cfg_json, t, seed, first, common, then))
    return units


def _folder_records(run: NBVRun, keys: list[EpisodeKey]) -> list[dict]:
    """Every finished episode record of the folder: this command's episodes in run order, then those of earlier
    commands into the same folder (other planners, plants or seeds; the config stamp makes them comparable) in
    (plant, planner, seed) order. An unreadable record that is not this command's is an unfinished episode of
    an earlier, killed command: it is left out (re-running that command computes it)."""
    records, mine = [], set()
    for key in keys:
        path = episode_json_path(run.out, key.target.plant_id, key.planner.label, key.seed)
        rec = read_episode_json(path)
        if rec is None:
            raise InputError(f"{run.out}: episode {key.name} has no result file after the run")
        records.append(rec)
        mine.add(path.name)
    others = [read_episode_json(p) for p in sorted((run.out / "episodes").glob("*.json")) if p.name not in mine]
    return records + sorted((r for r in others if r is not None),
                            key=lambda r: (str(r.get("plant")), str(r.get("planner")), int(r.get("seed", 0))))


def _write_tables(run: NBVRun, keys: list[EpisodeKey]) -> None:
    """steps.csv / episodes.csv from every episode record of the folder, bounds.csv from the visibility caches of
    their (plant, seed) pairs."""
    records = _folder_records(run, keys)
    steps = [row for rec in records for row in rec["rows"]]
    summaries = [rec["summary"] for rec in records]
    write_csv(run.steps_csv, steps, step_columns(steps))
    ep_cols: list[str] = []
    for s in summaries:
        ep_cols += [k for k in s if k not in ep_cols]
    write_csv(run.episodes_csv, summaries, ep_cols)
    run.summaries = summaries
    pairs = {(k.target.plant_id, k.seed): k.target.species for k in keys}
    for rec in records:
        pairs.setdefault((rec["plant"], int(rec["seed"])), rec.get("species"))
    bounds, cols = [], list(BOUND_COLUMNS)
    for (plant_id, seed), species in pairs.items():
        vis = load_visibility(visibility_path(run.out, plant_id, seed))
        if vis is None:
            continue
        for k in range(max((len(a) for d in vis.curves.values() for a in d.values()), default=0)):
            row: dict[str, Any] = {"plant": plant_id, "species": species, "seed": seed, "k": k + 1}
            for suffix, d in vis.curves.items():
                for name, a in d.items():
                    col = f"{name}_coverage_{suffix}"
                    row[col] = float(a[k]) if k < len(a) else ""
                    if col not in cols:
                        cols.append(col)
            bounds.append(row)
    write_csv(run.bounds_csv, bounds, cols)

"""`sempnbv export-episode`: a simulated episode's captures in the files `sempnbv fuse` reads (docs/robot.md).

The episode's scene is rebuilt from the run's resolved config and each of its poses rendered again, exactly as
the episode sensed it: per view `captures/NNNN/` holds `depth.npy` (H,W) float32 m (ground-truth depth), or
`left.png` / `right.png` (the noisy rendered pair, for stereo-depth runs), `semantic.png` (uint8 organ ids),
`target_mask.png` and `obstacle_mask.png` (the target's and the neighbouring plants' pixels, 255) and
`pose.json` (`T_world_cam`, `K`, size, baseline). `robot.yaml` holds the `fuse` and `plan_view` sections that
make `fuse` + `plan-view` replay the episode: the camera, the plant point, the planner, the seed streams.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from sempnbv_cli.config.loader import load_stage_config
from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.episodes.capture import TargetCamera, episode_intrinsics
from sempnbv_cli.episodes.results import read_episode_json
from sempnbv_cli.episodes.runner import resolve_planners
from sempnbv_cli.episodes.targets import build_target_geometry, resolve_targets
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import write_json, write_text
from sempnbv_cli.io.images import write_image_png, write_npy
from sempnbv_cli.plants.library import PlantCache
from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M


@dataclass
class ExportedEpisode:
    """The export folder, its captures in view order and its robot.yaml."""

    out: Path
    captures: list[Path]
    config: Path
    planner: str
    seed: int


def _pick_record(run: Path, plant_id: str, planner: str | None, seed: int | None) -> dict:
    """The one finished episode record of `plant_id` (and planner label, seed) in the run folder."""
    records = [r for p in sorted((run / "episodes").glob("*.json")) if (r := read_episode_json(p)) is not None]
    mine = [r for r in records if r.get("plant") == plant_id and (planner is None or r.get("planner") == planner)
            and (seed is None or int(r.get("seed", -1)) == seed)]
    if len(mine) != 1:
        have = sorted({f"{r.get('plant')} / {r.get('planner')} / seed {r.get('seed')}" for r in records})
        what = "no episode" if not mine else f"{len(mine)} episodes (give --planner and --seed)"
        raise InputError(f"{run}: {what} for plant {plant_id!r}"
                         + (f" planner {planner!r}" if planner else "") + (f" seed {seed}" if seed is not None else "")
                         + f"; episodes: {', '.join(have) or 'none'}")
    return mine[0]


def export_episode(run: str | Path, plant_id: str, out: str | Path, planner: str | None = None,
                   seed: int | None = None, cache_dir: str | Path | None = None) -> ExportedEpisode:
    """Write the captures of the episode (plant_id, planner label, seed) of run folder `run` into `out`."""
    run, out = Path(run), Path(out)
    cfg_path = run / "resolved_config.yaml"
    if not cfg_path.is_file():
        raise InputError(f"{run}: not a run-nbv folder (no resolved_config.yaml)")
    cfg = load_stage_config(NBVConfig, "nbv", cfg_path)
    rec = _pick_record(run, plant_id, planner, seed)
    label, seed = str(rec["planner"]), int(rec["seed"])
    info = next((p for p in resolve_planners(cfg) if p.label == label), None)
    if info is None:
        raise InputError(f"{cfg_path}: planner {label!r} of the episode is not in nbv.planners")
    target = next((t for t in resolve_targets(cfg.scene, cfg.plants, cfg.species, cfg.plant_pot)
                   if t.plant_id == plant_id), None)
    if target is None:
        raise InputError(f"{cfg_path}: plant {plant_id!r} is not in the run's scene")
    geom = build_target_geometry(target, seed, PlantCache(cache_dir), cfg.radius_m)
    intr = episode_intrinsics(cfg)
    camera = TargetCamera(geom.parts, geom.instance, intr, cfg.depth_trunc_m, cfg.threads, noise_seed=seed)
    captures = []
    for k, T in enumerate(np.asarray(rec["poses"], np.float64)):
        folder = out / "captures" / f"{k:04d}"
        if cfg.depth_source == "gt":
            frame = camera.renderer.render(T, intr, rgb=False)
            write_npy(folder / "depth.npy", frame.depth.astype(np.float32))
        else:
            frame = camera.stereo_frame(T)
            write_image_png(folder / "left.png", frame.rgb_left)
            write_image_png(folder / "right.png", frame.rgb_right)
        write_image_png(folder / "semantic.png", frame.semantic.astype(np.uint8))
        write_image_png(folder / "target_mask.png", frame.instance == geom.instance)
        write_image_png(folder / "obstacle_mask.png", (frame.instance > 0) & (frame.instance != geom.instance))
        write_json(folder / "pose.json", {"T_world_cam": T.tolist(), "K": intr.K.tolist(), "width_px": intr.width_px,
                                          "height_px": intr.height_px, "baseline_m": STEREO_BASELINE_M})
        captures.append(folder)
    # the episode applied multi-view agreement to stereo depth only; a session applies it to every capture
    filters = cfg.stereo_filters.model_dump(mode="json") | ({"min_views": 1} if cfg.depth_source == "gt" else {})
    sections = {
        "fuse": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy, "baseline_m": STEREO_BASELINE_M,
                 "stereo": "sgbm" if cfg.depth_source == "gt" else cfg.depth_source,
                 "stereo_ckpt": cfg.stereo_ckpt, "stereo_filters": filters,
                 "sgbm": cfg.sgbm.model_dump(mode="json"), "depth_trunc_m": cfg.depth_trunc_m,
                 "fuse_voxel_m": cfg.fuse_voxel_m, "instance": geom.instance},
        "plan_view": {"planner": info.spec.text, "views": cfg.views, "radius_m": cfg.radius_m,
                      "centre_m": [float(x) for x in geom.centre_world], "seed": seed, "plant_id": plant_id,
                      "ckpt": None if cfg.ckpt is None else str(Path(cfg.ckpt).absolute()),
                      "options": cfg.options.model_dump(mode="json"), "arm": cfg.arm.model_dump(mode="json")},
    }
    config = write_text(out / "robot.yaml", yaml.safe_dump(sections, sort_keys=False))
    return ExportedEpisode(out, captures, config, label, seed)


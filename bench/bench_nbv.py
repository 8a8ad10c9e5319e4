"""Benchmark of NBV episodes: per-view planning time per planner and full episode time per plant.

For each plant of the built-in test scene (seed 0) it times the per-(plant, seed) set-up (scene build, ground-
truth samples, the 81 candidate renders of the visibility pass), then one episode per planner on `--threads`
threads (default 1: one core, as the runner's workers): planning time of every view after the first (median per
planner, over all plants), and the episode's wall time.
Planners that need the completion model run only with a checkpoint: --ckpt, the shipped model if present, or
--random-ckpt (a random-init tiny model, fine for timing, not for coverage). Writes bench/results/nbv.json.

    .venv/bin/python bench/bench_nbv.py [--config configs/quick.yaml] [--species B,T] [--planners even:11,whole]
"""

from __future__ import annotations

import os

# single-threaded BLAS, as in the runner's workers (its small products are faster so; set before numpy / torch
# are imported); --threads sets torch, rendering and the planners' ray casting
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from results_io import write_result  # noqa: E402

from sempnbv_cli.config.loader import load_stage_config  # noqa: E402
from sempnbv_cli.config.nbv import NBVConfig  # noqa: E402
from sempnbv_cli.episodes.capture import TargetCamera, episode_intrinsics  # noqa: E402
from sempnbv_cli.episodes.episode import run_episode  # noqa: E402
from sempnbv_cli.episodes.runner import DEFAULT_CKPT, resolve_planners  # noqa: E402
from sempnbv_cli.episodes.targets import build_target_geometry, resolve_targets  # noqa: E402
from sempnbv_cli.episodes.visibility import compute_visibility, ground_truth_samples  # noqa: E402
from sempnbv_cli.plants.library import PlantCache  # noqa: E402
from sempnbv_cli.robot.arm import ArmModel  # noqa: E402
from sempnbv_cli.robot.timing import SystemTimeModel  # noqa: E402


def random_tiny_checkpoint(folder: Path) -> Path:
    """A random-init tiny completion model in our checkpoint format (timing only)."""
    import torch

    from sempnbv_cli.models.completion import COMPLETION_CONFIGS, build_completion_model
    from sempnbv_cli.models.completion.checkpoint import save_checkpoint
    from sempnbv_cli.models.weights import plain

    torch.manual_seed(0)
    cfg = COMPLETION_CONFIGS["tiny"]
    net = build_completion_model(cfg)
    return save_checkpoint(folder / "tiny_random.pt", {"model_name": "tiny", "model_config": plain(cfg),
                                                       "model_state": net.state_dict()})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(Path(__file__).parents[1] / "configs" / "quick.yaml"))
    ap.add_argument("--species", default="", help="comma-separated species (default: all 12 test plants)")
    ap.add_argument("--planners", default="even:11,volumetric,whole,semp,sim")
    ap.add_argument("--ckpt", default=None, help="completion checkpoint (default: the shipped one, if present)")
    ap.add_argument("--random-ckpt", action="store_true", help="time pred/whole/semp with a random-init model")
    ap.add_argument("--no-visibility", action="store_true", help="skip the 81-render visibility pass (planning "
                    "times are unchanged; coverage_visible and the visibility time are then not measured)")
    ap.add_argument("--threads", type=int, default=1, help="CPU threads of each episode: the completion model, "
                    "rendering and the planners' ray casting (default 1, as the runner's workers)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "nbv.json"))
    args = ap.parse_args()

    tmp = tempfile.TemporaryDirectory()
    ckpt = Path(args.ckpt) if args.ckpt else DEFAULT_CKPT if DEFAULT_CKPT.is_file() else None
    if ckpt is None and args.random_ckpt:
        ckpt = random_tiny_checkpoint(Path(tmp.name))
    species = [s for s in args.species.split(",") if s]
    cfg = load_stage_config(NBVConfig, "nbv", Path(args.config), [], {
        "planners": args.planners.split(","), "species": species, "seeds": 1, "threads": args.threads,
        "ckpt": None if ckpt is None else str(ckpt)})
    planners = resolve_planners(cfg)
    skipped = [p.label for p in planners if p.needs_completer and ckpt is None]
    planners = [p for p in planners if p.label not in skipped]
    completer = None
    if any(p.needs_completer for p in planners):
        from sempnbv_cli.models.completion.inference import Completer

        completer = Completer.from_checkpoint(ckpt, cfg.device, cfg.threads)
    load_before = round(os.getloadavg()[0], 2)
    cache = PlantCache(Path(tmp.name) / "plants")
    timing = SystemTimeModel.fit_to_paper(cfg.arm)
    per_plant, plan_views = [], {p.label: [] for p in planners}
    for target in resolve_targets(cfg.scene, cfg.plants, cfg.species, cfg.plant_pot):
        t0 = time.perf_counter()
        geom = build_target_geometry(target, 0, cache, cfg.radius_m)
        camera = TargetCamera(geom.parts, geom.instance, episode_intrinsics(cfg), cfg.depth_trunc_m, cfg.threads)
        gt = ground_truth_samples(geom.target, cfg, target.plant_id, 0)
        arm = ArmModel(cfg.arm, geom.centre_world)
        t1 = time.perf_counter()
        vis = None if args.no_visibility else compute_visibility(camera, gt, geom.centre_world, cfg, arm.is_reachable,
                                                                   max(p.views for p in planners))
        t2 = time.perf_counter()
        row = {"plant": target.plant_id, "gt_points": len(gt), "setup_s": round(t1 - t0, 3),
               "visibility_s": round(t2 - t1, 3), "episodes": {}}
        for p in planners:
            t3 = time.perf_counter()
            res = run_episode(cfg, target, geom, p.spec, 0, vis, camera, completer if p.needs_completer else None,
                              gt=gt, arm=arm, timing=timing)
            plans = [r["plan_s"] for r in res.rows[1:]]
            plan_views[p.label] += plans
            row["episodes"][p.label] = {
                "views": len(res.rows), "episode_s": round(time.perf_counter() - t3, 3),
                "plan_s_median": round(float(np.median(plans)), 4) if plans else 0.0,
                "coverage_2mm": round(res.rows[-1]["coverage_2mm"], 4),
                "system_s_modelled": round(res.rows[-1]["system_s"], 2)}
        per_plant.append(row)
        print(json.dumps(row), flush=True)
    result = {
        "benchmark": f"nbv episodes ({cfg.threads} thread(s) per episode)",
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_1min_before": load_before,
                    "load_1min_after": round(os.getloadavg()[0], 2)},
        "config": {"file": args.config, "width_px": cfg.width_px, "height_px": cfg.height_px, "threads": cfg.threads,
                   "gt_points_per_m2": cfg.gt_points_per_m2, "radius_search": cfg.options.radius_search,
                   "checkpoint": None if ckpt is None else ("random-init tiny (timing only)" if args.random_ckpt
                                                            and not args.ckpt else str(ckpt))},
        "skipped_planners": skipped,
        "plan_s_per_view_median": {k: round(float(np.median(v)), 4) for k, v in plan_views.items() if v},
        "plan_s_per_view_p90": {k: round(float(np.percentile(v, 90)), 4) for k, v in plan_views.items() if v},
        "episode_s_mean": {p.label: round(float(np.mean([r["episodes"][p.label]["episode_s"] for r in per_plant])), 3)
                           for p in planners},
        "visibility_pass": not args.no_visibility,
        "setup_plus_visibility_s_mean": round(float(np.mean([r["setup_s"] + r["visibility_s"] for r in per_plant])),
                                              3),
        "plants": per_plant,
    }
    out = Path(args.out)
    write_result(out, result, echo=False)
    print(json.dumps({k: v for k, v in result.items() if k != "plants"}, indent=2))
    tmp.cleanup()


if __name__ == "__main__":
    main()

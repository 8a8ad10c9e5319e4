"""Benchmark of `sempnbv plan-view`: time per call inside the API (`Session.plan`, models loaded once) and from a
cold process (`python -m sempnbv_cli.cli.app plan-view`, interpreter start, imports and model load included).

The session holds the first views of a taro plant of the built-in test scene (ground-truth depth at the config's
resolution), fused through `Session.fuse`; each planner is then asked for the next view. Writes
bench/results/plan_view.json.

    .venv/bin/python bench/bench_plan_view.py [--config configs/ci.yaml] [--planners even:11,whole,semp] [--calls 5]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402
from results_io import write_result  # noqa: E402

from sempnbv_cli.config.loader import load_stage_config  # noqa: E402
from sempnbv_cli.config.nbv import NBVConfig  # noqa: E402
from sempnbv_cli.config.robot import PlanViewConfig  # noqa: E402
from sempnbv_cli.episodes.capture import TargetCamera, episode_intrinsics  # noqa: E402
from sempnbv_cli.episodes.targets import build_target_geometry, resolve_targets  # noqa: E402
from sempnbv_cli.planners import make_planner  # noqa: E402
from sempnbv_cli.plants.library import PlantCache  # noqa: E402
from sempnbv_cli.sensors.samplers import hemisphere_grid_poses, top_down_pose  # noqa: E402
from sempnbv_cli.sessions.session import Session, plan_completer  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _session(cfg: NBVConfig, folder: Path, views: int) -> tuple[Session, np.ndarray]:
    """A session of `views` captures of the test scene's taro: the top-down view, then grid views."""
    target = resolve_targets("test", [], ["T"])[0]
    geom = build_target_geometry(target, 0, PlantCache(folder.parent / "plants"), cfg.radius_m)
    intr = episode_intrinsics(cfg)
    camera = TargetCamera(geom.parts, geom.instance, intr, cfg.depth_trunc_m)
    poses = [top_down_pose(geom.centre_world, cfg.radius_m), *hemisphere_grid_poses(geom.centre_world)[17::23]]
    session = Session.open(folder)
    for T in poses[:views]:
        frame = camera.renderer.render(T, intr, rgb=False)
        session.fuse(T, intr.K, depth_m=frame.depth, semantic=frame.semantic,
                     target_mask=frame.instance == geom.instance)
    return session, geom.centre_world


def _stats_s(times: list[float]) -> dict:
    t = np.asarray(times)
    return {"n": len(t), "median_s": float(np.median(t)), "min_s": float(t.min()), "max_s": float(t.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "ci.yaml")
    ap.add_argument("--planners", default="even:11,whole,semp")
    ap.add_argument("--views", type=int, default=3, help="captures in the session before planning")
    ap.add_argument("--calls", type=int, default=5, help="in-API calls per planner")
    ap.add_argument("--cold", type=int, default=2, help="cold-process calls per planner")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "plan_view.json")
    args = ap.parse_args()
    cfg = load_stage_config(NBVConfig, "nbv", args.config)
    results: dict = {"machine": platform.processor() or platform.machine(), "config": args.config.name,
                     "width_px": cfg.width_px, "height_px": cfg.height_px, "views": args.views, "planners": {}}
    with tempfile.TemporaryDirectory() as tmp:
        session, centre = _session(cfg, Path(tmp) / "session", args.views)
        for spec in args.planners.split(","):
            plan_cfg = PlanViewConfig(planner=spec, centre_m=[float(x) for x in centre], views=max(8, args.views + 1))
            completer = plan_completer(make_planner(spec, plan_cfg.options), plan_cfg)
            api = []
            for _ in range(args.calls):
                t0 = time.perf_counter()
                view = session.plan(plan_cfg, completer=completer)
                api.append(time.perf_counter() - t0)
            config = Path(tmp) / "plan.yaml"
            config.write_text(yaml.safe_dump({"plan_view": plan_cfg.model_dump(mode="json")}))
            cold = []
            for _ in range(args.cold):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "sempnbv_cli.cli.app", "plan-view", str(session.root),
                                "--config", str(config), "--out", str(Path(tmp) / "next_view.json")],
                               check=True, capture_output=True, cwd=ROOT)
                cold.append(time.perf_counter() - t0)
            results["planners"][spec] = {"api": _stats_s(api), "cold_process": _stats_s(cold),
                                         "planner_plan_s": view.plan_s, "moved": view.moved}
            print(f"{spec:10s} in-API {np.median(api) * 1e3:8.1f} ms   cold process {np.median(cold):6.2f} s")
    write_result(args.out, results, echo=False)
    print(f"→ {args.out}")


if __name__ == "__main__":
    main()

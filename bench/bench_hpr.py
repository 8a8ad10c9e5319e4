"""Benchmark of hidden point removal and the predictive planners on CPU (one thread).

1. HPR on 16,384 points: `geometry.hpr.hidden_point_removal` (numpy flip + scipy Qhull) against Open3D's
   `PointCloud.hidden_point_removal`, numpy array in → sorted visible indices out (and Open3D on a prebuilt
   PointCloud), CPU seconds per call (min of --reps), with a check that both give the same set.
2. Planning time per view of WholeNBV / SemP-NBV / Pred-NBV-r1000 in a short NBV loop on procedural test plants
   (raycast depth capture, 1 mm fusion): the completer runs the real `tiny` model (untrained: its cost does not
   depend on the weights) and returns ground-truth surface samples (FPS to 16,384, per organ for SemP-NBV) as its
   prediction, so P_n has realistic sizes. Several radius-search settings show the cost/quality trade-off.
Writes bench/results/hpr.json.

    .venv/bin/python bench/bench_hpr.py [--reps 5] [--views 5] [--species gazania,indian-cress,boxwood]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402
import scipy  # noqa: E402
import torch  # noqa: E402
from results_io import write_result  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from sempnbv_cli.config.nbv import PlannerOptions  # noqa: E402
from sempnbv_cli.geometry import (  # noqa: E402
    backproject_depth,
    concatenate_points,
    count_unique_voxels,
    farthest_point_sampling,
    sample_surface,
    voxel_downsample,
)
from sempnbv_cli.geometry.hpr import hidden_point_removal  # noqa: E402
from sempnbv_cli.models.completion import build_completion_model  # noqa: E402
from sempnbv_cli.models.completion.inference import Completer  # noqa: E402
from sempnbv_cli.planners.base import PlanContext  # noqa: E402
from sempnbv_cli.planners.pred import PredNBVPlanner  # noqa: E402
from sempnbv_cli.planners.semp import SempNBVPlanner  # noqa: E402
from sempnbv_cli.planners.whole import WholeNBVPlanner  # noqa: E402
from sempnbv_cli.plants.library import generate_plant  # noqa: E402
from sempnbv_cli.plants.pot import PotGeometry, pot_mesh  # noqa: E402
from sempnbv_cli.render.raycast import RaycastRenderer  # noqa: E402
from sempnbv_cli.sensors.intrinsics import rpi_cam3_wide  # noqa: E402
from sempnbv_cli.sensors.samplers import top_down_pose  # noqa: E402


def leaves_cloud(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,3) plant-like points: 60 flat 10 × 4 cm patches in a 30 cm canopy."""
    pts = []
    per = n // 60 + 1
    for _ in range(60):
        c = rng.uniform(-0.15, 0.15, 3)
        c[2] = abs(c[2])
        u, v = np.linalg.qr(rng.normal(size=(3, 3)))[0][:, :2].T
        s = rng.uniform(-1, 1, (per, 2)) * [0.05, 0.02]
        pts.append(c + s[:, :1] * u + s[:, 1:] * v)
    return np.concatenate(pts)[:n]


def paired_cpu_times(fns: dict, reps: int) -> dict[str, list[float]]:
    """CPU seconds of each function over `reps` rounds, the functions interleaved within a round (so drifts
    of the shared machine's load hit them alike; CPU time so other processes do not count)."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t0 = time.process_time()
            fn()
            times[k].append(time.process_time() - t0)
    return times


def hpr_vs_open3d(reps: int) -> list[dict]:
    rng = np.random.default_rng(0)
    clouds = {"leaves": leaves_cloud(16384, rng), "uniform": rng.uniform(-0.2, 0.2, (16384, 3))}
    cam = np.array([0.05, -0.1, 0.55])
    rows = []
    for name, pts in clouds.items():
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        for radius in (10.0, 100.0, 1e3, 1e4):
            def ours(pts=pts, radius=radius):
                return hidden_point_removal(pts, cam, radius)

            def o3d_from_numpy(pts=pts, radius=radius):
                cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
                return np.sort(np.asarray(cloud.hidden_point_removal(cam, radius)[1], dtype=np.int64))

            def o3d_prebuilt(pcd=pcd, radius=radius):
                return pcd.hidden_point_removal(cam, radius)[1]

            same = bool(np.array_equal(ours(), o3d_from_numpy()))
            t = paired_cpu_times({"ours": ours, "open3d": o3d_from_numpy, "open3d_prebuilt": o3d_prebuilt}, reps)
            ratio = [b / a for a, b in zip(t["ours"], t["open3d"])]
            rows.append({"cloud": name, "n_points": len(pts), "radius_m": radius, "n_visible": len(ours()),
                         "same_set_as_open3d": same,
                         "ours_ms_median": round(1e3 * statistics.median(t["ours"]), 2),
                         "open3d_ms_median": round(1e3 * statistics.median(t["open3d"]), 2),
                         "open3d_prebuilt_cloud_ms_median": round(1e3 * statistics.median(t["open3d_prebuilt"]), 2),
                         "speedup_vs_open3d_median_of_pairs": round(statistics.median(ratio), 3)})
            print(rows[-1], flush=True)
    return rows


class BenchCompleter:
    """Runs the real tiny model on the input (for its cost) but answers with ground-truth samples: the organ
    whose ground-truth points are nearest to most input points (or the whole plant)."""

    def __init__(self, model: Completer, gt_xyz: np.ndarray, gt_sem: np.ndarray, per_organ: bool) -> None:
        self.model, self.tree, self.gt_sem, self.per_organ = model, cKDTree(gt_xyz), gt_sem, per_organ
        self.whole = gt_xyz[farthest_point_sampling(gt_xyz, 16384)].astype(np.float32)
        self.organs = {lab: gt_xyz[gt_sem == lab][farthest_point_sampling(gt_xyz[gt_sem == lab], 16384)]
                       .astype(np.float32) for lab in (1, 2, 3) if (gt_sem == lab).sum() > 500}
        self.model_s: list[float] = []

    def predict(self, points_xyz: np.ndarray, organ: int | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        self.model.predict(points_xyz)
        self.model_s.append(time.perf_counter() - t0)
        if not self.per_organ:
            return self.whole
        lab = int(np.bincount(self.gt_sem[self.tree.query(points_xyz)[1]]).argmax())
        return self.organs.get(lab, self.whole)


class PlantScene:
    """One procedural test plant (variant 0) in its pot, soil surface at the pot height; depth captures."""

    def __init__(self, species: str) -> None:
        pot = PotGeometry()
        T = np.eye(4)
        T[2, 3] = pot.height_m - pot.soil_drop_m
        self.plant = generate_plant(species, 0).transformed(T)
        self.renderer = RaycastRenderer([self.plant, pot_mesh(pot).transformed(T)], [1, 0], nthreads=1)
        self.K = rpi_cam3_wide()
        lo, hi = self.plant.bounds()
        self.centre = (lo + hi) / 2
        self.gt = sample_surface(self.plant, 200_000, np.random.default_rng(0), instance_id=1)

    def capture(self, T_world_cam: np.ndarray):
        f = self.renderer.render(T_world_cam, self.K, rgb=False)
        return backproject_depth(f.depth, f.K, f.T_world_cam, f.semantic, f.instance, mask=f.instance == 1)


def planner_loop(scene: PlantScene, planner, completer: BenchCompleter, views: int) -> dict:
    T0 = top_down_pose(scene.centre, 0.4)
    obs = voxel_downsample(scene.capture(T0), 0.001)
    captured = [T0]
    steps = []
    for step in range(1, views):
        ctx = PlanContext(step=step, n_views=views, centre_world=scene.centre, radius_m=0.4, observed=obs,
                          captured_T_world_cam=np.array(captured), is_reachable=lambda T: True,
                          rng=np.random.default_rng(step), completer=completer)
        t0 = time.perf_counter()
        c0 = time.process_time()
        res = planner.plan(ctx)
        steps.append({"wall_s": round(time.perf_counter() - t0, 4), "cpu_s": round(time.process_time() - c0, 4),
                      **{k: round(v, 4) for k, v in res.timings_s.items()},
                      "n_observed": len(obs), "n_new": res.info.get("n_new"), "n_hulls": res.info.get("n_hulls"),
                      "organ": res.info.get("organ"), "radius_m": res.info.get("radius_m")})
        if res.T_world_cam is not None:
            captured.append(res.T_world_cam)
            obs = voxel_downsample(concatenate_points([obs, scene.capture(res.T_world_cam)]), 0.001)
    return {"steps": steps, "median_wall_s": round(statistics.median(s["wall_s"] for s in steps), 3),
            "median_cpu_s": round(statistics.median(s["cpu_s"] for s in steps), 3),
            "observed_voxels_2mm": count_unique_voxels(obs.xyz, 0.002)}


#: (label, planner class, arg, PlannerOptions overrides)
CONFIGS = [
    ("whole log-grid 9+4 (default)", WholeNBVPlanner, None, {}),
    ("whole log-grid 5+2", WholeNBVPlanner, None, {"log_grid_points": 5, "log_grid_refine": 2}),
    ("whole log-grid 5+0", WholeNBVPlanner, None, {"log_grid_points": 5, "log_grid_refine": 0}),
    ("whole faithful", WholeNBVPlanner, "faithful", {}),
    ("whole log-grid 9+4, P_n 3 mm voxels", WholeNBVPlanner, None, {"pn_voxel_m": 0.003}),
    ("pred:r1000", PredNBVPlanner, "r1000", {}),
    ("semp log-grid 9+4 (default)", SempNBVPlanner, None, {}),
    ("semp log-grid 5+2", SempNBVPlanner, None, {"log_grid_points": 5, "log_grid_refine": 2}),
]


def planner_timings(species: list[str], views: int) -> list[dict]:
    torch.manual_seed(0)
    tiny = Completer(build_completion_model("tiny"), threads=1)
    rows = []
    for sp in species:
        scene = PlantScene(sp)
        for label, cls, arg, overrides in CONFIGS:
            opts = PlannerOptions(**overrides)
            comp = BenchCompleter(tiny, scene.gt.xyz.astype(np.float64), scene.gt.semantic, cls is SempNBVPlanner)
            out = planner_loop(scene, cls(arg, opts), comp, views)
            out.update({"species": sp, "config": label, "model_median_s": round(statistics.median(comp.model_s), 4)})
            rows.append(out)
            print({k: v for k, v in out.items() if k != "steps"}, flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=15, help="timed rounds per HPR case (medians are reported)")
    ap.add_argument("--views", type=int, default=5, help="views per planner loop (planning steps = views − 1)")
    ap.add_argument("--species", default="gazania,indian-cress,boxwood")
    ap.add_argument("--skip-planners", action="store_true")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "hpr.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    load_before = round(os.getloadavg()[0], 2)
    result: dict = {"benchmark": "HPR and predictive planners on CPU (one thread)",
                    "hpr_16k": hpr_vs_open3d(args.reps)}
    if not args.skip_planners:
        result["planners"] = planner_timings(args.species.split(","), args.views)
    result.update({
        "hpr_note": "CPU ms per call, median over interleaved rounds; speedup = median over rounds of "
                    "open3d / ours; 'open3d' includes the numpy → PointCloud conversion and the sort, as ours "
                    "does; camera 0.55 m from a 30 cm cloud",
        "planner_note": "per planning step (views − 1 steps after the top-down view); wall and CPU seconds of "
                        "plan(); timings_s keys as PlanResult; the completer runs the untrained tiny model for "
                        "its cost and returns ground-truth samples as P_p; reachability always true",
        "load_avg_1min_before": load_before, "load_avg_1min_after": round(os.getloadavg()[0], 2),
        "cpu_count": os.cpu_count(), "open3d": o3d.__version__, "scipy": scipy.__version__,
        "machine": platform.processor() or platform.machine(),
    })
    write_result(args.out, result, echo=False)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

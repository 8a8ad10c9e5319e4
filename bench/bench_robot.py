"""Benchmark of the arm model: IK / reachability cost per pose and the system-time fit, on one core.

Poses: the paper's 5 × 16 grid (r = 0.40 m, 64 reachable) and random hemisphere poses like the NBV
candidates (polar 0–90°, jittered look-at, random roll). Reports ms per call for a first (uncached)
`is_reachable` split by outcome, a cached call, `ik` with the nearest and the random branch policy, the
ArmModel build and `SystemTimeModel.fit_to_paper` for both policies. Writes bench/results/robot.json.

    .venv/bin/python bench/bench_robot.py [--poses N]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from results_io import write_result  # noqa: E402

from sempnbv_cli.config.nbv import ArmConfig  # noqa: E402
from sempnbv_cli.robot.arm import ArmModel  # noqa: E402
from sempnbv_cli.robot.timing import SystemTimeModel  # noqa: E402
from sempnbv_cli.sensors import hemisphere_grid_poses, look_at_batch, sample_hemisphere_points  # noqa: E402


def _stats_ms(times_s: list[float]) -> dict:
    t = np.asarray(times_s) * 1e3
    if len(t) == 0:
        return {"n": 0}
    return {"n": len(t), "mean_ms": float(t.mean()), "p50_ms": float(np.median(t)),
            "p95_ms": float(np.percentile(t, 95)), "max_ms": float(t.max())}


def _candidate_poses(rng: np.random.Generator, n: int, centre: np.ndarray) -> np.ndarray:
    eyes = sample_hemisphere_points(rng, n, centre)
    targets = centre + rng.uniform(-0.05, 0.05, (n, 3)) * [1, 1, 0] + rng.uniform(0, 0.1, (n, 1)) * [0, 0, 1]
    T = look_at_batch(eyes, targets)
    for Ti, a in zip(T, rng.uniform(-np.pi, np.pi, n), strict=True):
        c, s = np.cos(a), np.sin(a)
        Ti[:3, :3] = Ti[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=300, help="random candidate poses")
    args = ap.parse_args()
    centre = np.array([0.6, -0.6, 0.25])
    rng = np.random.default_rng(0)

    t0 = time.perf_counter()
    arm = ArmModel(ArmConfig(), centre)
    build_s = time.perf_counter() - t0
    arm.is_reachable(hemisphere_grid_poses(centre)[0] + 0.0)       # warm numpy/scipy paths

    poses = np.concatenate([hemisphere_grid_poses(centre), _candidate_poses(rng, args.poses, centre)])
    cold_ok, cold_no, warm = [], [], []
    for T in poses:
        t0 = time.perf_counter()
        ok = arm.is_reachable(T)
        (cold_ok if ok else cold_no).append(time.perf_counter() - t0)
    for T in poses:
        t0 = time.perf_counter()
        arm.is_reachable(T)
        warm.append(time.perf_counter() - t0)

    reachable = [T for T in poses if arm.is_reachable(T)]
    ik_times = {}
    for branch in ("nearest", "random"):
        a = ArmModel(ArmConfig(ik_branch=branch), centre)
        q_prev, times = np.zeros(6), []
        for T in reachable:
            t0 = time.perf_counter()
            q_prev = a.ik(T, q_start=q_prev, rng=rng).q_rad
            times.append(time.perf_counter() - t0)
        ik_times[branch] = _stats_ms(times)

    fits = {}
    for branch in ("nearest", "random"):
        t0 = time.perf_counter()
        m = SystemTimeModel.fit_to_paper(ArmConfig(ik_branch=branch))
        fits[branch] = {"fit_s": time.perf_counter() - t0, "per_plant_s": m.per_plant_s,
                        "per_view_s": m.per_view_s, **m.calibration}

    out = {
        "machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
                    "load_avg_1min": os.getloadavg()[0]},
        "poses": len(poses), "reachable": len(reachable),
        "arm_build_s": build_s,
        "is_reachable_first_call_reachable": _stats_ms(cold_ok),
        "is_reachable_first_call_unreachable": _stats_ms(cold_no),
        "is_reachable_cached": _stats_ms(warm),
        "ik_chained": ik_times,
        "fit_to_paper": fits,
    }
    path = Path(__file__).parent / "results" / "robot.json"
    write_result(path, out)


if __name__ == "__main__":
    main()

"""Benchmark of the raycast renderer and FPS on the built-in test scene (12 test plants, pots, ground).

Times, at 640 × 360 (rpi-cam3-wide) over the views of the paper's 5 × 16 hemisphere grid (r = 0.40 m)
around the first test plant (boxwood, the largest):
depth+labels frames/s, full stereo RGB pair frames/s, the ratio of a bare `cast_rays` on the same rays to
our depth+label frame time (target ≥ 0.7), and FPS 16,384 → 2,000 on one core. Writes
bench/results/render.json and prints it.

    .venv/bin/python bench/bench_render.py [--views N] [--rgb-views N]
"""

from __future__ import annotations

import os

# FPS is timed on one core: keep BLAS single-threaded (set before numpy is imported).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from results_io import write_result  # noqa: E402

from sempnbv_cli.geometry import farthest_point_sampling, sample_surface  # noqa: E402
from sempnbv_cli.render import RaycastRenderer  # noqa: E402
from sempnbv_cli.scenes.build import build_scene  # noqa: E402
from sempnbv_cli.scenes.generate import builtin_test_scene  # noqa: E402
from sempnbv_cli.sensors import hemisphere_grid_poses, rpi_cam3_wide  # noqa: E402


def _best_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(min(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=80, help="grid views for the depth+labels timing")
    ap.add_argument("--repeats", type=int, default=3, help="timings per view (the best is kept)")
    ap.add_argument("--rgb-views", type=int, default=16, help="grid views for the stereo RGB timing")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "render.json"))
    args = ap.parse_args()

    import open3d as o3d

    load_before = round(os.getloadavg()[0], 2)
    rng = np.random.default_rng(0)
    geom = build_scene(builtin_test_scene())
    plant = geom.plant(1)
    lo, hi = plant.bounds()
    centre = 0.5 * (lo + hi)
    intr = rpi_cam3_wide(640, 360)
    poses = hemisphere_grid_poses(centre)[: args.views]

    renderer = RaycastRenderer([p.mesh for p in geom.parts], [p.instance for p in geom.parts])
    renderer.render(poses[0], intr, rgb=True, rng=rng)          # warm-up (allocations, caches)

    # depth + labels, and a bare cast_rays on the identical (pre-built) ray bundle, interleaved per view;
    # best of `repeats` per view (the machine may be shared), summed over the views
    ours, bare, hit_frac = [], [], []
    for T in poses:
        rays = o3d.core.Tensor(renderer.cast(T, intr).rays.copy())
        t_ours, t_bare = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            f = renderer.render(T, intr, rgb=False)
            t_ours.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            renderer.scene.cast_rays(rays)
            t_bare.append(time.perf_counter() - t0)
        ours.append(min(t_ours))
        bare.append(min(t_bare))
        hit_frac.append(float((f.instance == 1).mean()))
    dl_s, bare_s = float(np.mean(ours)), float(np.mean(bare))

    # full stereo RGB pair (+ depth, labels, normals)
    rgb_poses = poses[:: max(1, len(poses) // args.rgb_views)][: args.rgb_views]
    t_rgb = []
    for T in rgb_poses:
        t0 = time.perf_counter()
        renderer.render(T, intr, rgb=True, normals=True, rng=rng)
        t_rgb.append(time.perf_counter() - t0)
    rgb_s = float(np.mean(t_rgb))

    # FPS 16,384 → 2,000 on plant surface samples
    pts = sample_surface(plant, 16384, np.random.default_rng(1)).xyz
    farthest_point_sampling(pts, 2000)
    fps_s = _best_time(lambda: farthest_point_sampling(pts, 2000), 9)

    result = {
        "scene": "built-in test scene, views around the boxwood",
        "resolution": [intr.width_px, intr.height_px],
        "triangles": renderer.n_faces,
        "plant_triangles": plant.n_faces,
        "views_depth_labels": len(poses),
        "views_rgb": len(rgb_poses),
        "mean_target_pixel_fraction": round(float(np.mean(hit_frac)), 3),
        "scene_build_s": round(renderer.build_s, 4),
        "depth_labels_ms": round(dl_s * 1e3, 2),
        "depth_labels_fps": round(1.0 / dl_s, 1),
        "bare_cast_rays_ms": round(bare_s * 1e3, 2),
        "cast_to_frame_ratio": round(bare_s / dl_s, 3),
        "depth_labels_fps_note": "best of --repeats per view, averaged over the views",
        "stereo_rgb_pair_ms": round(rgb_s * 1e3, 1),
        "stereo_rgb_pair_fps": round(1.0 / rgb_s, 2),
        "fps_16384_to_2000_ms": round(fps_s * 1e3, 2),
        "cpu_count": os.cpu_count(),
        "load_avg_1min_before": load_before,
        "load_avg_1min_after": round(os.getloadavg()[0], 2),
        "machine": platform.processor() or platform.machine(),
        "open3d": o3d.__version__,
        "numpy": np.__version__,
    }
    out = Path(args.out)
    write_result(out, result)


if __name__ == "__main__":
    main()

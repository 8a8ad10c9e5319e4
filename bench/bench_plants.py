"""Benchmark: plant generation time per species (one core) and triangle counts → JSON.

Target (issue: plant library): ≤ 2 s per plant on one core.
Usage: python bench/bench_plants.py [--out bench/results/plants.json] [--variants 0 1 2] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from results_io import write_result  # noqa: E402

from sempnbv_cli import __version__  # noqa: E402
from sempnbv_cli.plants.library import SPECIES, generate_plant  # noqa: E402

TARGET_S = 2.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("bench/results/plants.json"))
    ap.add_argument("--variants", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--repeat", type=int, default=2, help="timed runs per model; the best is kept")
    args = ap.parse_args()
    rows = []
    for sid in SPECIES:
        for v in args.variants:
            times = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                mesh = generate_plant(sid, v)
                times.append(time.perf_counter() - t)
            h, w = mesh.height_width_m()
            rows.append({"species": sid, "variant": v, "split": mesh.split, "seconds": round(min(times), 4),
                         "triangles": mesh.n_faces, "area_m2": round(mesh.surface_area(), 4),
                         "height_m": round(h, 3), "width_m": round(w, 3)})
            print(f"{sid:18s} #{v}: {min(times):6.3f} s  {mesh.n_faces:7d} triangles")
    worst = max(r["seconds"] for r in rows)
    result = {
        "benchmark": "plant generation", "version": __version__, "machine": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(), "threads": 1, "target_seconds_per_plant": TARGET_S,
        "max_seconds": worst, "mean_seconds": round(sum(r["seconds"] for r in rows) / len(rows), 4),
        "meets_target": worst <= TARGET_S, "rows": rows,
    }
    write_result(args.out, result, echo=False)
    print(f"max {worst:.3f} s per plant (target ≤ {TARGET_S} s) → {args.out}")


if __name__ == "__main__":
    main()

"""Benchmark of the data factory: completion pairs per minute and peak memory, one worker, one thread.

Builds the first two scenes of configs/quick.yaml (one whole-labelled, one organ-labelled 6 × 7 grid) and
extrapolates the whole quick build on 2 workers. Writes bench/results/datasets.json.

    .venv/bin/python bench/bench_datasets.py [--scenes 2] [--config configs/quick.yaml]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from results_io import write_result  # noqa: E402

from sempnbv_cli.config import DatasetConfig, ScenesConfig, load_stage_config  # noqa: E402
from sempnbv_cli.datasets.build import scene_shards  # noqa: E402
from sempnbv_cli.scenes.generate import generate_scene  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=Path("configs/quick.yaml"))
    ap.add_argument("--scenes", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "datasets.json")
    args = ap.parse_args()
    scfg = load_stage_config(ScenesConfig, "scenes", args.config)
    dcfg = load_stage_config(DatasetConfig, "dataset", args.config)
    load_before = round(os.getloadavg()[0], 2)
    rows = []
    for i in range(args.scenes):
        spec = generate_scene(scfg, i)
        t0 = time.perf_counter()
        out = scene_shards(spec, dcfg, None, nthreads=1)
        dt = time.perf_counter() - t0
        classes = out["completion"]["class"].astype(str).tolist()
        rows.append({"scene": spec.id, "labelling": spec.labelling, "plants": len(spec.pots), "seconds": round(dt, 1),
                     "completion_pairs": len(classes), "whole_pairs": classes.count("whole"),
                     "stereo_pairs": len(out.get("stereo", {}).get("split", []))})
        print(rows[-1])
    total_s = sum(r["seconds"] for r in rows)
    pairs = sum(r["completion_pairs"] for r in rows)
    per_scene_s = total_s / len(rows)
    result = {
        "benchmark": "dataset build (one worker, one thread)", "config": str(args.config),
        "scenes": rows, "completion_pairs_per_minute": round(60 * pairs / total_s, 1),
        "seconds_per_scene": round(per_scene_s, 1),
        "quick_build_estimate_min_2_workers": round(per_scene_s * scfg.n / 2 / 60, 1),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "load_avg_1min_before": load_before, "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    write_result(args.out, result)


if __name__ == "__main__":
    main()

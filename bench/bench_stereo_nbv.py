"""Benchmark of stereo depth per NBV view at 1280 × 720 on one core, rendering excluded: the capture's own
matcher (`episodes.capture.make_disparity_fn`) for SGBM and the shipped tiny network, with the trustworthy-depth
filters of `nbv.stereo_filters` off and at their defaults (left-right consistency runs the matcher twice), and
SGBM's fast setting (3-way mode, its own left-right check only).
Targets (issue: stereo at the NBV resolution): ≤ 1.0 s for SGBM, ≤ 8 s for the tiny network.
Writes bench/results/stereo_nbv.json.

    .venv/bin/python bench/bench_stereo_nbv.py [--calls 2]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from bench_stereo import textured_pair, timed  # noqa: E402
from results_io import machine_fields, write_result  # noqa: E402

from sempnbv_cli.config.nbv import NBVConfig  # noqa: E402
from sempnbv_cli.episodes.capture import episode_intrinsics, make_disparity_fn  # noqa: E402
from sempnbv_cli.models.stereo.sgbm import search_range_px  # noqa: E402
from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M  # noqa: E402

W, H = 1280, 720
TARGETS_S = {"sgbm": 1.0, "net": 8.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2, help="timed calls per row (after one warm-up call)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "stereo_nbv.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    left, right = textured_pair(np.random.default_rng(0), 40, H, W)
    base = NBVConfig(width_px=W, height_px=H, threads=1)
    fx = episode_intrinsics(base).fx
    result: dict = {"benchmark": f"stereo depth per NBV view on CPU, one thread, {W} × {H}, rendering excluded",
                    "sgbm_num_disparities": search_range_px(base.sgbm, fx, STEREO_BASELINE_M),
                    "rows": {}}
    load_before = round(os.getloadavg()[0], 2)
    variants = {"filters off": {"stereo_filters": {"enabled": False}}, "filters default": {},
                # SGBM's own left-right check (disp12_max_diff_px) instead of the mirrored second match
                "3way, filters without the explicit LR check": {"sgbm": base.sgbm.model_dump() | {"mode": "3way"},
                                                                "stereo_filters": {"lr_max_diff_px": 0.0}}}
    for source in ("sgbm", "net"):
        for name, update in variants.items():
            if source == "net" and "sgbm" in update:
                continue
            cfg = NBVConfig.model_validate(base.model_dump() | {"depth_source": source} | update)
            fn = make_disparity_fn(cfg)
            row = timed(lambda fn=fn: fn(left, right), args.calls)
            row.update(target_s=TARGETS_S[source], meets_target=row["median_s"] <= TARGETS_S[source])
            result["rows"][f"{source}, {name}"] = row
            print(source, name, row, flush=True)
    result.update({
        "note": "make_disparity_fn of the nbv config at 1280 × 720 (SGBM: nbv.sgbm, range from fx·B / "
                "0.15 m; net: data/models/stereo_tiny.pt, valid_iters); filters default: left-right check on the "
                "mirrored pair and the flying-pixel test (multi-view consistency is in the fusion, not per view); "
                "3way: nbv.sgbm.mode 3way and nbv.stereo_filters.lr_max_diff_px 0, the fast setting (its cost in "
                "reconstruction quality: docs/stereo.md)",
    } | machine_fields(load_before))
    write_result(args.out, result)


if __name__ == "__main__":
    main()

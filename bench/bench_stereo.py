"""Benchmark of the stereo stage on CPU: seconds per 640 × 360 pair for OpenCV SGBM (the default close-range
config, fx·B from the rpi-cam3-wide preset), the tiny learned model and the paper-shaped model (one torch
thread, untrained weights: the cost does not depend on them), and training steps/s of the tiny model through
the real training loop (quick-config crops and batch) on a synthetic stereo.h5.
Writes bench/results/stereo.json.

    .venv/bin/python bench/bench_stereo.py [--calls 3] [--train-steps 20]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from results_io import machine_fields, write_result  # noqa: E402

from sempnbv_cli.config.loader import load_stage_config  # noqa: E402
from sempnbv_cli.config.stereo import StereoTrainConfig  # noqa: E402
from sempnbv_cli.models.stereo.igev import build_stereo_model  # noqa: E402
from sempnbv_cli.models.stereo.inference import StereoPredictor  # noqa: E402
from sempnbv_cli.models.stereo.sgbm import SGBMConfig, sgbm_disparity  # noqa: E402
from sempnbv_cli.sensors.intrinsics import rpi_cam3_wide  # noqa: E402
from sempnbv_cli.sensors.stereo import STEREO_BASELINE_M  # noqa: E402
from sempnbv_cli.training.stereo import train_stereo  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "training"))
from synth_stereo import write_stereo  # noqa: E402

W, H = 640, 360


def textured_pair(rng: np.random.Generator, disparity_px: int = 20, h: int = H, w: int = W
                  ) -> tuple[np.ndarray, np.ndarray]:
    """A blurred random texture (h,w,3) uint8 and its copy shifted by `disparity_px` (right(x) = left(x + d))."""
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (h, w + disparity_px, 3)).astype(np.float32), (0, 0), 1.5)
    tex = np.clip(1.6 * tex - 76, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(tex[:, :w]), np.ascontiguousarray(tex[:, disparity_px:])


def timed(fn, calls: int) -> dict:
    fn()
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return {"calls": calls, "median_s": round(statistics.median(times), 4), "min_s": round(min(times), 4)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=3, help="timed calls per method")
    ap.add_argument("--train-steps", type=int, default=20, help="timed training steps of the tiny model")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "stereo.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    load_before = round(os.getloadavg()[0], 2)
    left, right = textured_pair(rng)
    fx = rpi_cam3_wide(W, H).fx
    result: dict = {"benchmark": f"stereo on CPU, one thread, {W} × {H} pair", "inference": {}}
    result["inference"]["sgbm"] = timed(lambda: sgbm_disparity(left, right, SGBMConfig(), fx, STEREO_BASELINE_M),
                                        args.calls)
    print("sgbm", result["inference"]["sgbm"], flush=True)
    for name in ("tiny", "paper"):
        torch.manual_seed(0)
        model = build_stereo_model(name)
        pred = StereoPredictor(model, "cpu", threads=1)
        row = timed(lambda pred=pred: pred.predict(left, right), 1 if name == "paper" else args.calls)
        row.update(parameters=sum(p.numel() for p in model.parameters()), iters=model.cfg.valid_iters)
        result["inference"][name] = row
        print(name, row, flush=True)
    quick = load_stage_config(StereoTrainConfig, "stereo_train", Path(__file__).resolve().parents[1]
                              / "configs" / "quick.yaml")
    with tempfile.TemporaryDirectory() as d:
        data = write_stereo(Path(d) / "stereo.h5", {"train": 8, "test": 0}, h=270, w=480)
        cfg = quick.model_copy(update={"steps": args.train_steps, "val_pairs": 0, "val_every": args.train_steps,
                                       "save_every": args.train_steps, "threads": 1})
        t0 = time.perf_counter()
        train_stereo(cfg, data, Path(d) / "run")
        wall = time.perf_counter() - t0
    result["training"] = {"model": "tiny", "steps": args.train_steps, "batch_size": cfg.batch_size,
                          "crop_hw": list(cfg.crop_hw), "steps_per_s": round(args.train_steps / wall, 3),
                          "s_per_step": round(wall / args.train_steps, 3)}
    print(result["training"], flush=True)
    result.update({
        "note": "SGBM: sgbm_disparity with the default SGBMConfig (mode hh, block 5, range from fx·B / 0.15 m); "
                "nets: StereoPredictor.predict (normalise, pad to ×32, valid_iters GRU iterations, unpad); "
                "training: train_stereo with the quick stereo_train config (crops, batch, augmentation), set-up "
                "included",
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    } | machine_fields(load_before))
    write_result(args.out, result)


if __name__ == "__main__":
    main()

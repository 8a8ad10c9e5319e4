"""Benchmark of the completion model on CPU: inference latency per `Completer.predict` call (tiny, paper; one
torch thread, 2,000-point input, untrained weights: cost does not depend on them) and training throughput of
the tiny model (pairs/s through the real training loop on a synthetic completion.h5 of real shapes, batch 8,
with and without the 8,192-point training-Chamfer subsample of configs/quick.yaml).
Writes bench/results/completion.json.

    .venv/bin/python bench/bench_completion.py [--calls 5] [--train-pairs 32]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from results_io import machine_fields, write_result  # noqa: E402

from sempnbv_cli.config import CompletionTrainConfig  # noqa: E402
from sempnbv_cli.io.hdf5 import COMPLETION, H5Writer  # noqa: E402
from sempnbv_cli.models.completion import build_completion_model  # noqa: E402
from sempnbv_cli.models.completion.inference import Completer  # noqa: E402
from sempnbv_cli.training.completion import train_completion  # noqa: E402


def plant_like(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,3) float32 points on an ellipsoid shell ≈ 8 × 6 × 12 cm, one metre from the origin (world frame)."""
    u = rng.normal(size=(n, 3))
    return (u / np.linalg.norm(u, axis=1, keepdims=True) * [0.04, 0.03, 0.06] + [1.0, 0.5, 0.2]).astype(np.float32)


def synthetic_h5(path: Path, pairs: int, rng: np.random.Generator) -> Path:
    """A completion.h5 with `pairs` train pairs (16,384-point GT, 8 partials of 2,000 points), no val/test."""
    complete = np.stack([plant_like(16384, rng) - [1.0, 0.5, 0.2] for _ in range(pairs)]).astype(np.float32)
    partial = np.zeros((pairs, 8, 2000, 3), np.float32)
    for i in range(pairs):
        for k in range(8):
            partial[i, k] = complete[i, rng.choice(16384, 2000, replace=False)]
    rows = {"complete": complete, "complete_semantic": np.full((pairs, 16384), 2, np.uint8), "partial": partial,
            "partial_semantic": np.full((pairs, 8, 2000), 2, np.uint8),
            "partial_count": np.full((pairs, 8), 2000, np.int32), "class": np.array(["whole"] * pairs, "S8"),
            "species": np.array(["bench"] * pairs, "S40"), "model_id": np.array(["bench"] * pairs, "S48"),
            "scene": np.array(["bench"] * pairs, "S40"), "instance": np.ones(pairs, np.uint16),
            "offset": np.zeros((pairs, 3), np.float32)}
    with H5Writer(path, COMPLETION, "bench") as w:
        w.append("train", rows)
    return path


def inference_latency(name: str, calls: int, rng: np.random.Generator) -> dict:
    """Seconds per Completer.predict call (median / min over `calls`, after one warm-up call)."""
    torch.manual_seed(0)
    comp = Completer(build_completion_model(name), threads=1)
    x = plant_like(2000, rng)
    comp.predict(x)
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        comp.predict(x)
        times.append(time.perf_counter() - t0)
    batch = [plant_like(2000, rng) for _ in range(4)]
    t0 = time.perf_counter()
    comp.predict_batch(batch, batch_size=4)
    per_pair_b4 = (time.perf_counter() - t0) / 4
    return {"parameters": sum(p.numel() for p in comp.model.parameters()), "calls": calls,
            "median_s": round(statistics.median(times), 4), "min_s": round(min(times), 4),
            "batch4_per_cloud_s": round(per_pair_b4, 4)}


def training_throughput(data: Path, subsample: int | None, tmp: Path) -> dict:
    """Pairs/s of one tiny-model epoch (batch 8, one thread) through train_completion."""
    cfg = CompletionTrainConfig(model="tiny", epochs=1, batch_size=8, chamfer_subsample=subsample, threads=1)
    out = tmp / f"run_{subsample}"
    t0 = time.perf_counter()
    res = train_completion(cfg, data, out)
    wall = time.perf_counter() - t0
    h = res.history[-1]
    return {"chamfer_subsample": subsample, "batch_size": 8, "steps": res.steps, "epoch_s": h["seconds"],
            "pairs_per_s": h["pairs_per_s"], "s_per_step": round(h["seconds"] / max(res.steps, 1), 3),
            "wall_incl_setup_s": round(wall, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=5, help="timed inference calls per model")
    ap.add_argument("--train-pairs", type=int, default=32, help="pairs of the synthetic training epoch")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "completion.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    load_before = round(os.getloadavg()[0], 2)
    result: dict = {"benchmark": "completion model on CPU (one torch thread)", "inference": {}, "training": []}
    for name in ("tiny", "paper"):
        result["inference"][name] = inference_latency(name, args.calls, rng)
        print(name, result["inference"][name])
    with tempfile.TemporaryDirectory() as d:
        data = synthetic_h5(Path(d) / "completion.h5", args.train_pairs, rng)
        for sub in (None, 8192):
            result["training"].append(training_throughput(data, sub, Path(d)))
            print(result["training"][-1])
    result.update({
        "inference_note": "Completer.predict: centring, PCN upsampling to 2,048, forward, de-centring; 2,000-point "
                          "input; median of the timed calls",
        "training_note": f"tiny, {args.train_pairs} synthetic pairs, batch 8, AdamW + clip, PoinTr loss; "
                         "pairs_per_s over the epoch loop (data loading included, no validation)",
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    } | machine_fields(load_before))
    write_result(args.out, result)


if __name__ == "__main__":
    main()

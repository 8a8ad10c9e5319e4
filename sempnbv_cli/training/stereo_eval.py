"""`sempnbv eval-stereo`: Table II of the paper (Bad 0.5 / 2.0 / 4.0 / 5.0 %, EPE px) on the plant test split.

Rows: OpenCV SGBM (`sgbm_disparity`, its search range from the file's fx and baseline) and each given network
checkpoint under its label (e.g. "tiny · generic → plants"). Per test pair the full-resolution prediction is
scored by `eval.stereo.stereo_metrics` (pixels with 0 < gt < 192 and valid; a missing prediction counts as an
error of |gt|), once on all such pixels and once on plant pixels only (semantic > 0); then the mean over pairs
(`mean_metrics`). The paper's Table II rows (Selective-IGEV by training set) are listed beside ours.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sempnbv_cli.config.stereo import StereoTrainConfig
from sempnbv_cli.datasets.torch_stereo import StereoH5Dataset
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import write_json, write_text
from sempnbv_cli.paper_values import PAPER_TABLE_II
from sempnbv_cli.training.evaluate import EvalOutputs

#: Columns of Table II: metric keys of `stereo_metrics` and their headings.
COLUMNS = (("bad_0.5", "Bad 0.5 (%)"), ("bad_2.0", "Bad 2.0 (%)"), ("bad_4.0", "Bad 4.0 (%)"),
           ("bad_5.0", "Bad 5.0 (%)"), ("epe_px", "EPE (px)"))
#: Pixel sets every row is scored on.
PIXEL_SETS = ("all", "plant")
SGBM_LABEL = "SGBM (OpenCV)"
Progress = Callable[..., None]


def _score(pred: np.ndarray, raw: dict) -> dict[str, dict]:
    from sempnbv_cli.eval.stereo import stereo_metrics

    return {"all": stereo_metrics(pred, raw["disparity"], valid=raw["valid"]),
            "plant": stereo_metrics(pred, raw["disparity"], valid=raw["valid"], mask=raw["semantic"] > 0)}


def _row(predict: Callable[[np.ndarray, np.ndarray], np.ndarray], ds: StereoH5Dataset,
         progress: Progress | None) -> tuple[dict, list[dict]]:
    """Per-pair metrics of `predict` on every pair of `ds` and their means per pixel set (+ s_per_pair)."""
    from sempnbv_cli.eval.stereo import mean_metrics

    per, seconds = [], 0.0
    for i in range(len(ds)):
        raw = ds.read(i)
        t0 = time.perf_counter()
        pred = predict(raw["left"], raw["right"])
        seconds += time.perf_counter() - t0
        per.append({"row": ds.rows[i]} | _score(pred, raw))
        if progress is not None:
            progress("pair")
    summary = {s: mean_metrics([p[s] for p in per]) for s in PIXEL_SETS}
    summary["s_per_pair"] = seconds / max(len(ds), 1)
    return summary, per


def evaluate_stereo(data: str | Path, checkpoints: dict[str, str | Path] | None = None, sgbm: bool = True,
                    sgbm_config=None, split: str = "test", max_pairs: int | None = None, device: str = "cpu",
                    threads: int = 1, iters: int | None = None, progress: Progress | None = None) -> dict:
    """Table II of `data`'s `split` for SGBM and the labelled checkpoints ({label: path}).

    Returns the JSON-ready result: {"split", "data", "pairs", "aggregation", "rows": {label: {"all", "plant":
    mean metrics, "s_per_pair", "kind", "checkpoint"?}}, "paper": PAPER_TABLE_II as dicts, "per_pair"}.
    `max_pairs`: the first k pairs. progress(event, **info): start(total), pair()."""
    from sempnbv_cli.config.sgbm import SGBMConfig
    from sempnbv_cli.models.stereo.inference import load_stereo_predictor
    from sempnbv_cli.models.stereo.sgbm import sgbm_disparity
    from sempnbv_cli.training.common import resolve_device
    from sempnbv_cli.workers import torch_threads

    checkpoints = dict(checkpoints or {})
    if not checkpoints and not sgbm:
        raise InputError("eval-stereo: nothing to evaluate (give --ckpt LABEL=PATH and/or drop --no-sgbm)")
    if SGBM_LABEL in checkpoints and sgbm:
        raise InputError(f"eval-stereo: the label {SGBM_LABEL!r} is taken by the SGBM row")
    resolve_device(device)
    ds = StereoH5Dataset(data, split)
    if max_pairs is not None:
        ds.rows = ds.rows[:max_pairs]
    if len(ds) == 0:
        raise InputError(f"{data}: the {split} split has no stereo pairs")
    if progress is not None:
        progress("start", total=len(ds) * (len(checkpoints) + int(sgbm)))
    result: dict = {
        "split": split, "data": str(data), "pairs": len(ds), "title": ds.title,
        "aggregation": "per image, then the mean over images; pixels with 0 < gt < 192 px and valid ('all'), "
                       "and of those the plant pixels (semantic > 0, 'plant'); a missing prediction counts as an "
                       "error of |gt|",
        "rows": {}, "per_pair": {},
        "paper": {k: dict(zip((c for c, _ in COLUMNS), v)) for k, v in PAPER_TABLE_II.items()},
    }
    # load every checkpoint before the first row runs: a bad file fails at once
    predictors = {label: load_stereo_predictor(path, device, iters) for label, path in checkpoints.items()}
    if sgbm:
        # a set that states its disparity search (real photographs) is searched over that range, others over
        # the depths beyond the config's min_depth_m for the file's fx and baseline
        sgbm_cfg, fx_px, baseline_m = sgbm_config, ds.fx_px, ds.baseline_m
        if ds.search_range_px:
            sgbm_cfg = (sgbm_config or SGBMConfig()).model_copy(update={"num_disparities": ds.search_range_px})
            fx_px = baseline_m = None

        def run_sgbm(left: np.ndarray, right: np.ndarray) -> np.ndarray:
            return sgbm_disparity(left, right, sgbm_cfg, fx_px=fx_px, baseline_m=baseline_m)

        summary, per = _row(run_sgbm, ds, progress)
        result["rows"][SGBM_LABEL] = summary | {"kind": "sgbm"}
        result["per_pair"][SGBM_LABEL] = per
    with torch_threads(threads):
        for label, predictor in predictors.items():
            path = checkpoints[label]
            summary, per = _row(predictor.predict, ds, progress)
            result["rows"][label] = summary | {
                "kind": "net", "checkpoint": str(path), "model": predictor.name, "iters": predictor.iters,
                "step": predictor.metadata.get("step"), "init_from": predictor.metadata.get("init_from")}
            result["per_pair"][label] = per
    return result


def _cells(row: dict) -> list[str]:
    return [f"{row[k]:.2f}" if row.get(k) is not None and np.isfinite(row[k]) else "—" for k, _ in COLUMNS]


def table_markdown(result: dict) -> str:
    """Table II as Markdown: our rows × pixel sets, then the paper's rows."""
    head = "| Method | Pixels | n | " + " | ".join(h for _, h in COLUMNS) + " | Density (%) | s / pair |\n"
    head += "|---|---|---|" + "---|" * (len(COLUMNS) + 2) + "\n"
    lines = []
    for s in PIXEL_SETS:
        for label, row in result["rows"].items():
            m = row[s]
            if m.get("n_images") == 0:
                continue                    # e.g. plant pixels of a set without organ labels
            dens = f"{m['density_pct']:.1f}" if np.isfinite(m.get("density_pct", np.nan)) else "—"
            lines.append(f"| {label} | {s} | {m['n_images']} | " + " | ".join(_cells(m)) +
                         f" | {dens} | {row['s_per_pair']:.2f} |")
    for label, row in (result["paper"] if not result.get("title") else {}).items():
        lines.append(f"| Paper: Selective-IGEV trained on {label} | all |  | " + " | ".join(_cells(row)) + " |  |  |")
    notes = [
        "",
        f"Split `{result['split']}` of `{result['data']}` ({result['pairs']} pairs). Aggregation: "
        f"{result['aggregation']}.",
        "Bad x: % of evaluated pixels with |pred − gt| > x px; EPE: mean |pred − gt| px. Density: % of evaluated "
        "pixels with a prediction (SGBM leaves holes).",
    ]
    if not result.get("title"):
        notes.append("Paper: SemP-NBV Table II, Selective-IGEV on the authors' synthetic test set (another renderer, "
                     "resolution and plant set: a reference, not a like-for-like comparison).")
    title = f"# Stereo: Table II, {result['title']}" if result.get("title") else "# Stereo: Table II"
    return title + "\n\n" + head + "\n".join(lines) + "\n" + "\n".join(notes) + "\n"


def write_table(result: dict, out_dir: str | Path) -> tuple[Path, Path]:
    """Write `table2.json` and `table2.md` into out_dir (atomically); returns their paths."""
    out = Path(out_dir)
    return write_json(out / "table2.json", result), write_text(out / "table2.md", table_markdown(result))


def run_eval_stereo(cfg: StereoTrainConfig, sgbm_cfg: Any, data: str | Path, out: str | Path,
                    checkpoints: dict[str, str | Path] | None = None, sgbm: bool = True, split: str = "test",
                    max_pairs: int | None = None, iters: int | None = None,
                    progress: Progress | None = None) -> EvalOutputs:
    """The eval-stereo stage: Table II (`evaluate_stereo` on `cfg.device` with `cfg.threads`; GRU iterations
    `iters`, else cfg.valid_iters, else the model's) written to `out` as table2.json / table2.md with the run
    record. Nothing is written before the evaluation has succeeded."""
    from sempnbv_cli.io.manifest import RunRecord

    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    checkpoints = dict(checkpoints or {})
    result = evaluate_stereo(data, checkpoints, sgbm=sgbm, sgbm_config=sgbm_cfg, split=split, max_pairs=max_pairs,
                             device=cfg.device, threads=cfg.threads, iters=iters or cfg.valid_iters,
                             progress=progress)
    record = RunRecord(out, "stereo_eval", {"stereo_train": cfg, "sgbm": sgbm_cfg}, cfg.seed)
    record.started = started
    for p in [data, *checkpoints.values()]:
        record.add_input(p)
    js, md = write_table(result, out)
    record.add_output(js)
    record.add_output(md)
    manifest = record.finish(split=split, max_pairs=max_pairs, iters=iters, pairs=result["pairs"],
                             rows={k: {s: v[s] for s in PIXEL_SETS} for k, v in result["rows"].items()})
    return EvalOutputs(Path(out), js, md, manifest)

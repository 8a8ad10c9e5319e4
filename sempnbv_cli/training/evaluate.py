"""`sempnbv eval-completion`: Table I of the paper (F-Score@1 cm / CD-l1 / CD-l2 per class) on a split.

Per test pair (batch-1 semantics, docs/completion.md): the model's dense output (16,384 points) for
partial 0 upsampled to 2,048 (as in training, metres, no centring) against all GT points; F-Score@0.01 m,
CD-l1 ×1000 and CD-l2 ×1000 (PoinTr scaling, `sempnbv_cli.geometry`). Per class: the mean over its pairs;
"overall": the unweighted mean over classes (upstream PoinTr).

Row sets: `combined` (one model evaluated on every class), `individual` (one model per class, each on its own
class), `baseline` (model-free: partial 0 upsampled to the GT's point count by the linear-interpolation
upsampler `interpolate_upsample_xyz`, the one that builds the complete clouds), `input` (partial 0 as it is,
shown in the table of CD-l1's two halves), and `paper` (Table I).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from sempnbv_cli.config.completion_train import CompletionTrainConfig
from sempnbv_cli.datasets.torch_completion import BASELINE_STREAM, N_INPUT, CompletionH5Dataset, sample_rng
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import write_json, write_text
from sempnbv_cli.paper_values import PAPER_TABLE_I

#: Table I row order.
CLASS_ORDER = ("whole", "leaf", "stem", "flower")
METRICS = ("f_score", "cd_l1", "cd_l2")
#: The two halves of CD-l1 (mm): accuracy (prediction → GT) and completeness (GT → prediction).
DIRECTED = ("accuracy_mm", "completeness_mm")
Progress = Callable[..., None]


@dataclass(frozen=True)
class EvalOutputs:
    """Where an evaluation stage wrote its table (JSON, Markdown), manifest and figure (None if not drawn)."""

    out_dir: Path
    json: Path
    markdown: Path
    manifest: Path
    figure: Path | None = None


def pair_metrics(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """F-Score@0.01, CD-l1 ×1000, CD-l2 ×1000 of pred (P,3) against gt (M,3), metres, and CD-l1's two halves
    (`DIRECTED`, mm); the Chamfer values with PoinTr's batch-1 `ignore_zeros` (points summing to exactly 0
    dropped), as upstream `Metrics`."""
    from sempnbv_cli.geometry.chamfer import chamfer_l2, directed_l1, f_score

    # CD-l1 is the mean of its two halves: one pair of nearest-neighbour searches serves both
    accuracy, completeness = directed_l1(pred, gt, ignore_zeros=True)
    return {"f_score": float(f_score(pred, gt)), "cd_l1": 0.5 * (accuracy + completeness),
            "cd_l2": float(chamfer_l2(pred, gt, ignore_zeros=True)),
            "accuracy_mm": accuracy, "completeness_mm": completeness}


def _mean_rows(per_pair: list[dict]) -> dict[str, dict]:
    """Per-class means (+ n) and, with several classes, 'overall' (unweighted mean over classes)."""
    rows: dict[str, dict] = {}
    keys = [m for m in METRICS + DIRECTED if per_pair and m in per_pair[0]]
    for cls in CLASS_ORDER:
        sel = [p for p in per_pair if p["class"] == cls]
        if sel:
            rows[cls] = {m: float(np.mean([p[m] for p in sel])) for m in keys} | {"n": len(sel)}
    if len(rows) > 1:
        rows["overall"] = {m: float(np.mean([r[m] for r in rows.values()])) for m in keys} | {
            "n": sum(r["n"] for r in rows.values())}
    return rows


def dense_layout(model: torch.nn.Module) -> dict[str, int]:
    """What the dense output of `model` is made of for a 2,048-point input: rebuilt points and input points."""
    c = model.config
    return {"rebuilt_points": int(c.num_points), "input_points": int(c.kept_input_points(N_INPUT))}


def evaluate_model(model: torch.nn.Module, ds: CompletionH5Dataset, device: torch.device,
                   progress: Progress | None = None) -> list[dict]:
    """Per-pair metrics of `model` (eval mode, batch 1, no grad) on every pair of `ds` (train=False)."""
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(len(ds)):
            item = ds[i]
            dense = model(item["partial"][None].to(device)).dense[0].float().cpu().numpy()
            out.append({"row": item["row"], "class": item["class"]} | pair_metrics(dense, item["complete"].numpy()))
            if progress is not None:
                progress("pair")
    return out


def evaluate_baseline(ds: CompletionH5Dataset, seed: int, progress: Progress | None = None,
                      upsample: bool = True) -> list[dict]:
    """Per-pair metrics of the trivial baseline: partial 0 grown to the GT's point count by
    `interpolate_upsample_xyz` (no model); `upsample=False`: partial 0 as it is (what repeating it gives)."""
    from sempnbv_cli.geometry import interpolate_upsample_xyz

    out = []
    for i in range(len(ds)):
        complete, _, _ = ds.read(i)
        partial = ds.raw_partial(i)
        pred = partial
        if upsample:
            rng = sample_rng(seed, BASELINE_STREAM, ds.rows[i])
            pred, _ = interpolate_upsample_xyz(partial, max(len(complete), len(partial)), rng)
        out.append({"row": ds.rows[i], "class": ds.classes[i]} | pair_metrics(pred, np.asarray(complete)))
        if progress is not None:
            progress("pair")
    return out


def evaluate_completion(data: str | Path, combined: str | Path | None = None,
                        individual: dict[str, str | Path] | None = None, split: str = "test",
                        classes: tuple[str, ...] | None = None, device: str = "cpu", threads: int = 1,
                        seed: int = 0, baseline: bool = True, max_pairs: int | None = None,
                        progress: Progress | None = None) -> dict:
    """Table I of `data`'s `split` for a combined checkpoint and/or per-class `individual` checkpoints.

    Returns the JSON-ready result: {"split", "data", "units", "rows": {"combined"|"individual"|"baseline":
    {class: {f_score, cd_l1, cd_l2, n}, "overall": ...}}, "paper": PAPER_TABLE_I, "checkpoints", "per_pair"}.
    `max_pairs` caps the pairs per class (first k). progress(event, **info): start(total), pair()."""
    from sempnbv_cli.models.completion.inference import Completer
    from sempnbv_cli.training.common import resolve_device
    from sempnbv_cli.workers import torch_threads

    if combined is None and not individual:
        raise InputError("eval-completion: give a combined checkpoint (--ckpt) and/or --individual CLASS=PATH")
    dev = resolve_device(device)
    individual = dict(individual or {})
    for cls in individual:
        if cls not in CLASS_ORDER:
            raise InputError(f"--individual {cls}=…: class must be one of {', '.join(CLASS_ORDER)}")
    wanted = tuple(classes) if classes else CLASS_ORDER

    def dataset(cls_filter: tuple[str, ...]) -> CompletionH5Dataset:
        ds = CompletionH5Dataset(data, split, cls_filter, train=False, seed=seed)
        if max_pairs is not None:
            keep, seen = [], {}
            for k, c in enumerate(ds.classes):
                if seen.get(c, 0) < max_pairs:
                    keep.append(k)
                    seen[c] = seen.get(c, 0) + 1
            ds.rows, ds.classes = [ds.rows[k] for k in keep], [ds.classes[k] for k in keep]
        return ds

    full = dataset(wanted)
    if len(full) == 0:
        raise InputError(f"{data}: the {split} split has no pairs of class(es) {', '.join(wanted)}")
    present = [c for c in CLASS_ORDER if c in set(full.classes)]
    per_class = {c: dataset((c,)) for c in individual if c in present}
    total = (len(full) if combined is not None else 0) + sum(len(d) for d in per_class.values()) + (
        2 * len(full) if baseline else 0)
    if progress is not None:
        progress("start", total=total)
    result: dict = {"split": split, "data": str(data), "classes": present,
                    "units": "F-Score@0.01 m (fraction); CD-l1 ×1000 (mean of the two directions' mean NN "
                             "distance, m); CD-l2 ×1000 (sum of the two directions' mean squared NN distance, m²)",
                    "rows": {}, "paper": {k: {c: dict(zip(METRICS, v)) for c, v in t.items()}
                                          for k, t in PAPER_TABLE_I.items()},
                    "checkpoints": {}, "per_pair": {}}
    with torch_threads(threads):
        if combined is not None:
            comp = Completer.from_checkpoint(combined, dev, threads=None)
            pairs = evaluate_model(comp.model, full, dev, progress)
            result["rows"]["combined"], result["per_pair"]["combined"] = _mean_rows(pairs), pairs
            result["checkpoints"]["combined"] = {"path": str(combined), "model": comp.name,
                                                 "epoch": comp.metadata.get("epoch")} | dense_layout(comp.model)
        if per_class:
            pairs = []
            for cls, ds in per_class.items():
                comp = Completer.from_checkpoint(individual[cls], dev, threads=None)
                pairs += evaluate_model(comp.model, ds, dev, progress)
                result["checkpoints"][cls] = {"path": str(individual[cls]), "model": comp.name,
                                              "epoch": comp.metadata.get("epoch")} | dense_layout(comp.model)
            result["rows"]["individual"], result["per_pair"]["individual"] = _mean_rows(pairs), pairs
        if baseline:
            pairs = evaluate_baseline(full, seed, progress)
            result["rows"]["baseline"], result["per_pair"]["baseline"] = _mean_rows(pairs), pairs
            pairs = evaluate_baseline(full, seed, progress, upsample=False)
            result["rows"]["input"], result["per_pair"]["input"] = _mean_rows(pairs), pairs
    return result


def _fmt(row: dict | None) -> list[str]:
    if row is None:
        return ["—", "—", "—"]
    return [f"{row['f_score']:.3f}", f"{row['cd_l1']:.3f}", f"{row['cd_l2']:.3f}"]


def table_markdown(result: dict) -> str:
    """Table I as Markdown: row sets Ours / Trivial baseline / Paper × classes; column groups Combined and
    Individual, each F-Score / CD-l1 / CD-l2."""
    rows = result["rows"]
    paper = result["paper"]
    classes = list(result["classes"])
    head = ("| Rows | Class | n | Combined F-Score ↑ | CD-l1 ↓ | CD-l2 ↓ | Individual F-Score ↑ | CD-l1 ↓ | CD-l2 ↓ |\n"
            "|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    show = classes + (["overall"] if len(classes) > 1 else [])
    for label, comb, ind in (("Ours", rows.get("combined"), rows.get("individual")),
                             ("Trivial baseline", rows.get("baseline"), rows.get("baseline"))):
        if comb is None and ind is None:
            continue
        for c in show:
            cr, ir = (comb or {}).get(c), (ind or {}).get(c)
            n = (cr or ir or {}).get("n", "")
            lines.append(f"| {label} | {c.capitalize()} | {n} | " + " | ".join(_fmt(cr) + _fmt(ir)) + " |")
    for c in classes:
        pc, pi = paper["combined"].get(c), paper["individual"].get(c)
        lines.append(f"| Paper (Table I) | {c.capitalize()} |  | " + " | ".join(_fmt(pc) + _fmt(pi)) + " |")
    layout = next(iter(result.get("checkpoints", {}).values()), {})
    made_of = ""
    if layout.get("input_points"):
        made_of = (f": {layout['rebuilt_points']:,} rebuilt points + the input repeated to "
                   f"{layout['input_points']:,} points")
    notes = [
        "",
        f"Split `{result['split']}` of `{result['data']}`. {result['units']}.",
        f"Ours: dense output (16,384 points{made_of}) for partial 0 upsampled to 2,048, against all GT points; "
        "per pair, then the mean per class; Overall = unweighted mean over classes.",
        "Trivial baseline: no model, partial 0 upsampled to the GT's point count by linear interpolation "
        "(the same in both column groups).",
        "Paper: SemP-NBV Table I (AdaPoinTr fine-tuned 600 epochs from PCN weights).",
    ]
    return ("# Completion: Table I\n\n" + head + "\n".join(lines) + "\n" + "\n".join(notes) + "\n"
            + _directed_markdown(rows, show))


def _directed_markdown(rows: dict, show: list[str]) -> str:
    """CD-l1's two halves per row set and class (absent from results written before they were recorded)."""
    lines = []
    for label, key in (("Ours (combined)", "combined"), ("Ours (individual)", "individual"),
                       ("Trivial baseline", "baseline"), ("Input alone", "input")):
        for c in show:
            r = rows.get(key, {}).get(c)
            if r is not None and all(m in r for m in DIRECTED):
                lines.append(f"| {label} | {c.capitalize()} | {r['accuracy_mm']:.3f} | {r['completeness_mm']:.3f} "
                             f"| {r['cd_l1']:.3f} |")
    if not lines:
        return ""
    return ("\n## The two halves of CD-l1\n\n"
            "| Rows | Class | Accuracy: prediction → GT, mm ↓ | Completeness: GT → prediction, mm ↓ | CD-l1 ↓ |\n"
            "|---|---|---|---|---|\n" + "\n".join(lines) + "\n\n"
            "CD-l1 is the mean of the two. Accuracy grows with misplaced points, completeness with holes: the "
            "baseline is accurate but incomplete (the unseen side is missing); a completion model trades some "
            "accuracy for completeness. Input alone: partial 0 as it is, neither upsampled nor completed (what a "
            "model whose output repeats the input starts from: the difference is what its rebuilt points add).\n")


def write_table(result: dict, out_dir: str | Path) -> tuple[Path, Path]:
    """Write `table1.json` and `table1.md` into out_dir; returns their paths."""
    out = Path(out_dir)
    return write_json(out / "table1.json", result), write_text(out / "table1.md", table_markdown(result))


def run_eval_completion(cfg: CompletionTrainConfig, data: str | Path, out: str | Path | None,
                        combined: str | Path | None = None, individual: dict[str, str | Path] | None = None,
                        split: str = "test", max_pairs: int | None = None, baseline: bool = True,
                        figure: bool = True, progress: Progress | None = None) -> EvalOutputs:
    """The eval-completion stage: Table I (`evaluate_completion` on `cfg.device` with `cfg.threads`, `cfg.seed`)
    written to `out` (default: eval/ beside the first checkpoint) as table1.json / table1.md, with
    predictions.png (`figure`, combined model only) and the run record. Nothing is written before the
    evaluation has succeeded: a refused or failed run leaves the folder as it was."""
    from sempnbv_cli.io.manifest import RunRecord

    first = combined if combined is not None else next(iter((individual or {}).values()), None)
    if first is None:
        raise InputError("give --ckpt (a combined model) and/or --individual CLASS=PATH")
    out_dir = Path(out) if out is not None else Path(first).parent / "eval"
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    result = evaluate_completion(data, combined, individual, split=split, device=cfg.device, threads=cfg.threads,
                                 seed=cfg.seed, baseline=baseline, max_pairs=max_pairs, progress=progress)
    record = RunRecord(out_dir, "completion_eval", {"completion_train": cfg}, cfg.seed)
    record.started = started
    for p in [data, *([combined] if combined is not None else []), *(individual or {}).values()]:
        record.add_input(p)
    js, md = write_table(result, out_dir)
    record.add_output(js)
    record.add_output(md)
    png = None
    if figure and combined is not None:
        from sempnbv_cli.models.completion.inference import Completer
        from sempnbv_cli.training.figures import prediction_figure

        png = prediction_figure(Completer.from_checkpoint(combined, cfg.device, cfg.threads), data,
                                out_dir / "predictions.png", split)
        if png is not None:
            record.add_output(png)
    manifest = record.finish(split=split, max_pairs=max_pairs, baseline=baseline,
                             rows={k: v.get("overall") for k, v in result["rows"].items()})
    return EvalOutputs(out_dir, js, md, manifest, png)

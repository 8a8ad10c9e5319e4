"""SimNBV's estimated gain against the true gain of every candidate, at a few steps of SimNBV episodes.

    .venv/bin/python tools/gain_audit.py [--scene tune]
        [--species indian-cress,amaryllis,taro,bigleaf-hydrangea,paddle-plant] [--steps 1,3,5]
        [--out docs/results/planning/gain_audit]

For each plant (seed 0, 1280 × 720, GT depth) it runs a SimNBV episode with the shipped completion model; at
each audit step it scores every admissible candidate with SimNBV's simulated gain under the model, the true
surface and no completion, and renders each candidate once with ground-truth depth for its true gain (new GT
voxels at 2 mm; `sempnbv_cli.eval.gain_audit`). Writes candidates.csv (one row per candidate and step) and
report.md (per step: rank correlation, the share of the best true gain that each estimate's pick gets, the
radii; then the same for the stems alone: the stem-labelled targets' gain against the new stem voxels). The
default plants include the two `tune` plants with the weakest stems (bigleaf hydrangea, paddle plant). The
`tune` scene by default: diagnostics, like tuning, stay off the reported plants.
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path

import numpy as np

from sempnbv_cli.config.loader import load_stage_config
from sempnbv_cli.config.nbv import NBVConfig
from sempnbv_cli.episodes.capture import TargetCamera, episode_intrinsics
from sempnbv_cli.episodes.episode import run_episode
from sempnbv_cli.episodes.runner import DEFAULT_CKPT
from sempnbv_cli.episodes.targets import build_target_geometry, resolve_targets
from sempnbv_cli.episodes.visibility import ground_truth_samples
from sempnbv_cli.eval.gain_audit import audit_step, summarise_step
from sempnbv_cli.geometry.types import STEM
from sempnbv_cli.geometry.voxels import unique_voxel_keys
from sempnbv_cli.io.atomic import atomic_path
from sempnbv_cli.planners import parse_planner_spec
from sempnbv_cli.planners.completers import make_completer
from sempnbv_cli.planners.sim import SimNBVPlanner
from sempnbv_cli.plants.library import PlantCache

ROOT = Path(__file__).resolve().parents[1]
MODES = ["model", "truth", "none"]


class AuditedSim(SimNBVPlanner):
    """SimNBV that, at the audit steps, first audits every candidate (the episode itself is unchanged)."""

    def __init__(self, cfg: NBVConfig, steps: set[int], completers: dict, camera: TargetCamera,
                 gt_keys: np.ndarray, gt_stem_keys: np.ndarray) -> None:
        super().__init__(None, cfg.options)
        self.steps, self.completers, self.camera = steps, completers, camera
        self.gt_keys, self.gt_stem_keys = gt_keys, gt_stem_keys
        self.rows: list[dict] = []

    def plan(self, ctx):
        if ctx.step in self.steps:
            rows = audit_step(ctx, self, self.completers, lambda T: self.camera.capture_gt(T).xyz, self.gt_keys,
                              gt_stem_keys=self.gt_stem_keys)
            self.rows += [{"step": ctx.step} | r for r in rows]
        return super().plan(ctx)


def _num(x: float, fmt: str) -> str:
    """`fmt` of x, or – where it is undefined (NaN)."""
    return "–" if np.isnan(x) else fmt.format(x)


def _table(summaries: list[dict], stems: bool = False) -> str:
    """The whole-plant table, or (`stems`) the stems' one with their missing voxels and stem-labelled targets."""
    head = ["plant", "step", "candidates"] + (["missing stem voxels"] if stems else [])
    head += ["best true gain", "best radius (m)"]
    for m in MODES:
        head += ([f"stem targets {m}"] if stems else []) + [f"ρ {m}", f"pick share {m}", f"pick radius {m}"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summaries:
        cells = [s["plant"], str(s["step"]), str(s["candidates"])] + ([f"{s['missing']:,}"] if stems else [])
        cells += [f"{s['best_true_gain']:,}", f"{s['best_radius_m']:.2f}"]
        for m in MODES:
            cells += ([f"{s[f'targets_{m}']:,}"] if stems else [])
            cells += [_num(s[f'rho_{m}'], "{:.2f}"), _num(100 * s[f'pick_share_{m}'], "{:.0f} %"),
                      _num(s[f'pick_radius_{m}'], "{:.2f}")]
        lines.append("| " + " | ".join(cells) + " |")
    means = ["**mean**", "", ""] + ([""] if stems else []) + ["", ""]
    for m in MODES:
        means += ([""] if stems else []) + [_num(np.nanmean([s[f'rho_{m}'] for s in summaries]), "{:.2f}"),
                                            _num(100 * np.nanmean([s[f'pick_share_{m}'] for s in summaries]),
                                                 "{:.0f} %"), ""]
    lines.append("| " + " | ".join(means) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "quick.yaml"))
    ap.add_argument("--scene", default="tune")
    ap.add_argument("--species", default="indian-cress,amaryllis,taro,bigleaf-hydrangea,paddle-plant")
    ap.add_argument("--steps", default="1,3,5", help="0-based views to audit (view 0 is the top-down one)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "planning" / "gain_audit"))
    args = ap.parse_args()
    steps = {int(s) for s in args.steps.split(",")}
    cfg = load_stage_config(NBVConfig, "nbv", Path(args.config), [], {
        "planners": ["sim"], "species": args.species.split(","), "scene": args.scene, "seeds": 1,
        "views": max(steps) + 1, "visibility": False})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, summaries, stem_summaries = [], [], []
    for target in resolve_targets(cfg.scene, cfg.plants, cfg.species, cfg.plant_pot):
        geom = build_target_geometry(target, 0, PlantCache(None), cfg.radius_m)
        camera = TargetCamera(geom.parts, geom.instance, episode_intrinsics(cfg), cfg.depth_trunc_m, cfg.threads)
        gt = ground_truth_samples(geom.target, cfg, target.plant_id, 0)
        completers = {m: make_completer(m, DEFAULT_CKPT, cfg.device, cfg.threads, gt) for m in MODES}
        planner = AuditedSim(cfg, steps, completers, camera, unique_voxel_keys(gt.xyz, 0.002),
                             unique_voxel_keys(gt.xyz[gt.semantic == STEM], 0.002))
        run_episode(cfg, target, geom, parse_planner_spec("sim"), 0, None, camera, completers["model"],
                    planner=planner, gt=gt)
        for step in sorted(steps):
            step_rows = [r for r in planner.rows if r["step"] == step]
            summaries.append({"plant": target.plant_id, "step": step} | summarise_step(step_rows, MODES))
            if step_rows and step_rows[0]["missing_stem_voxels"] and max(r["true_stem_gain"] for r in step_rows):
                stem_summaries.append(
                    {"plant": target.plant_id, "step": step, "missing": step_rows[0]["missing_stem_voxels"]}
                    | {f"targets_{m}": step_rows[0][f"stem_targets_{m}"] for m in MODES}
                    | summarise_step(step_rows, MODES, organ="stem"))
        rows += [{"plant": target.plant_id} | r for r in planner.rows]
        print(target.plant_id, "audited", flush=True)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    with atomic_path(out / "candidates.csv") as tmp:
        tmp.write_text(buf.getvalue())
    report = (f"# SimNBV: estimated vs true gain per candidate\n\n"
              f"`tools/gain_audit.py --scene {args.scene} --species {args.species} --steps {args.steps}`: seed 0, "
              f"{cfg.width_px} × {cfg.height_px}, GT depth, the shipped completion model drives the episode. "
              "At each audited step every admissible rich candidate is scored by SimNBV with the model, the true "
              "surface and no completion (every target), and rendered with ground-truth depth for its true gain "
              "(new GT voxels at 2 mm). ρ: Spearman's rank correlation of estimated and true gain; pick share: "
              "the true gain of the estimate's best candidate over the best true gain.\n\n"
              + _table(summaries)
              + "\n\n## Stems alone\n\nThe same candidates, the stems alone: the estimate counts only the targets "
              "labelled stem (each target takes the organ of its nearest observed voxel), the truth only the new "
              "stem voxels. Missing stem voxels: the stems' GT voxels (2 mm) not yet observed. Steps where no "
              "candidate would add a stem voxel are left out; – where no target carries the stem label, so the "
              "estimate picks nothing (the means leave those out).\n\n"
              + _table(stem_summaries, stems=True) + "\n\nPer candidate: `candidates.csv`.\n")
    with atomic_path(out / "report.md") as tmp:
        tmp.write_text(report)
    print(f"gain audit: {out / 'report.md'}")


if __name__ == "__main__":
    main()

"""Hand-made NBV run tables (steps.csv, episodes.csv, bounds.csv) with known final values, for report tests."""

from sempnbv_cli.episodes.results import write_csv

#: final observed 2 mm voxels per (planner, species); 5 mm = half; coverage = observed / 4000.
FINAL = {
    "even:11": {"boxwood": 1000, "taro": 500}, "even:4": {"boxwood": 1150, "taro": 575},
    "even:38": {"boxwood": 800, "taro": 400}, "even:27": {"boxwood": 880, "taro": 440},
    "whole": {"boxwood": 1100, "taro": 600},
    "semp": {"boxwood": 1200, "taro": 550}, "semp:stem": {"boxwood": 900, "taro": 560},
    "pred:r100": {"boxwood": 1010, "taro": 505}, "oracle": {"boxwood": 1300, "taro": 700},
    "whole@sgbm": {"boxwood": 880, "taro": 420},
    "even:16": {"boxwood": 900, "taro": 450}, "even:7": {"boxwood": 1100, "taro": 560},
    "oracle:rich": {"boxwood": 1500, "taro": 800}, "oracle:stem": {"boxwood": 1480, "taro": 790},
    "sim": {"boxwood": 1400, "taro": 750},
    "sim:whole": {"boxwood": 1380, "taro": 760}, "sim/truth": {"boxwood": 1450, "taro": 780},
    "whole/truth": {"boxwood": 1150, "taro": 620}, "whole/none": {"boxwood": 1050, "taro": 580},
}
VIEWS = {"even:4": 20, "even:38": 3, "even:27": 3, "even:16": 5, "even:7": 12, "oracle:rich": 12, "oracle:stem": 12,
         "sim": 12, "sim:whole": 12, "sim/truth": 12}
#: stem coverage = factor × whole-plant coverage (leaf 1.1 ×, flower 0.9 × on taro only, which has flowers).
STEM = {"sim": 0.7, "sim/truth": 0.75, "oracle:stem": 0.8}
#: the sim planners' stopping rule fires from this step (0-based) on, per species; seed 1 one view later.
STOP_STEP = {"boxwood": 5, "taro": 9}


def _quality(p: str, sp: str, k: int, n: int, seed: int, coverage_2mm: float, coverage_5mm: float) -> dict:
    """Precision, F-score, per-organ coverage and the stop flag of one view (known, distinct per episode)."""
    prec = {"2mm": 0.9 - 0.2 * (k + 1) / n - 0.01 * seed, "5mm": 0.95 - 0.1 * (k + 1) / n}
    row = {}
    for s, rec in (("2mm", coverage_2mm), ("5mm", coverage_5mm)):
        row[f"precision_{s}"] = prec[s]
        row[f"fscore_{s}"] = 2 * prec[s] * rec / (prec[s] + rec)
        row[f"coverage_stem_{s}"] = STEM.get(p, 0.5) * rec
        row[f"coverage_leaf_{s}"] = 1.1 * rec
        row[f"coverage_flower_{s}"] = 0.9 * rec if sp == "taro" else ""
    row["stop"] = (k >= STOP_STEP[sp] + seed) if p.startswith("sim") else ""
    return row


def write_run(folder, planners, seeds=(0, 1), quality=True):
    """A run folder with the episodes of `planners` on boxwood#0 and taro#0 for each seed; `quality`: with the
    precision, F-score, per-organ coverage and stop columns."""
    steps, episodes, bounds = [], [], []
    for p in planners:
        n = VIEWS.get(p, 8)
        plan = 0.001 if p.startswith("even") else 0.1 if p != "semp" else 0.3
        for sp, final in FINAL[p].items():
            for seed in seeds:
                for k in range(n):
                    obs = final * (k + 1) / n
                    steps.append({"plant": f"{sp}#0", "species": sp, "planner": p, "seed": seed, "step": k,
                                  "observed_2mm": obs, "observed_5mm": obs / 2, "coverage_2mm": obs / 4000,
                                  "coverage_5mm": obs / 8000, "efficiency_2mm": 0.5, "efficiency_5mm": 0.25,
                                  "plan_s": plan * (k > 0), "completion_s": 0.4 * plan * (k > 0),
                                  "candidates_s": 0.1 * plan * (k > 0), "hpr_s": 0.5 * plan * (k > 0),
                                  "other_s": 0.0, "motion_s": 1.0 * (k > 0)}
                                 | (_quality(p, sp, k, n, seed, obs / 4000, obs / 8000) if quality else {}))
                episodes.append({"plant": f"{sp}#0", "species": sp, "planner": p, "seed": seed, "views": n,
                                 "observed_2mm": final, "coverage_2mm": final / 4000, "observed_5mm": final / 2,
                                 "coverage_5mm": final / 8000, "plan_s_median": 0.1, "motion_s": n - 1.0,
                                 "system_s": 90.0 + n, "system_time": "modelled",
                                 "cloud_ply": f"clouds/{sp}-0__{p.replace(':', '-')}__s{seed}.ply"}
                                | ({k: v for k, v in steps[-1].items() if k.startswith(("precision", "fscore",
                                                                                      "coverage_"))}
                                   if quality else {}))
    for sp in ("boxwood", "taro"):
        for seed in seeds:
            for k in range(1, 9):
                bounds.append({"plant": f"{sp}#0", "species": sp, "seed": seed, "k": k,
                               "greedy_coverage_2mm": 0.05 * k, "bound_coverage_2mm": 0.07 * k,
                               "online_bound_coverage_2mm": 0.06 * k})
    write_csv(folder / "steps.csv", steps, list(dict.fromkeys(k for r in steps for k in r)))
    write_csv(folder / "episodes.csv", episodes, list(dict.fromkeys(k for r in episodes for k in r)))
    write_csv(folder / "bounds.csv", bounds, list(bounds[0]))
    return folder

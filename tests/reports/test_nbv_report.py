"""`compare` report from hand-made run tables: Table III arithmetic, equivalent even-space views, sections."""

import pytest

from sempnbv_cli.episodes.results import write_csv
from sempnbv_cli.errors import InputError
from sempnbv_cli.reports.nbv import load_runs, write_report

#: final observed 2 mm voxels per (planner, species); 5 mm = half; coverage = observed / 4000.
FINAL = {
    "even:11": {"boxwood": 1000, "taro": 500}, "even:4": {"boxwood": 1150, "taro": 575},
    "even:38": {"boxwood": 800, "taro": 400}, "whole": {"boxwood": 1100, "taro": 600},
    "semp": {"boxwood": 1200, "taro": 550}, "semp:stem": {"boxwood": 900, "taro": 560},
    "pred:r100": {"boxwood": 1010, "taro": 505}, "oracle": {"boxwood": 1300, "taro": 700},
    "whole@sgbm": {"boxwood": 880, "taro": 420},
}
VIEWS = {"even:4": 20, "even:38": 3}


def _write_run(folder, planners, seeds=(0, 1)):
    steps, episodes, bounds = [], [], []
    for p in planners:
        n = VIEWS.get(p, 8)
        for sp, final in FINAL[p].items():
            for seed in seeds:
                for k in range(n):
                    obs = final * (k + 1) / n
                    steps.append({"plant": f"{sp}#0", "species": sp, "planner": p, "seed": seed, "step": k,
                                  "observed_2mm": obs, "observed_5mm": obs / 2, "coverage_2mm": obs / 4000,
                                  "coverage_5mm": obs / 8000, "efficiency_2mm": 0.5, "efficiency_5mm": 0.25,
                                  "plan_s": 0.1 * (k > 0), "motion_s": 1.0 * (k > 0)})
                episodes.append({"plant": f"{sp}#0", "species": sp, "planner": p, "seed": seed, "views": n,
                                 "observed_2mm": final, "coverage_2mm": final / 4000, "observed_5mm": final / 2,
                                 "coverage_5mm": final / 8000, "plan_s_median": 0.1, "motion_s": n - 1.0,
                                 "system_s": 90.0 + n, "system_time": "modelled",
                                 "cloud_ply": f"clouds/{sp}-0__{p.replace(':', '-')}__s{seed}.ply"})
    for sp in ("boxwood", "taro"):
        for seed in seeds:
            for k in range(1, 9):
                bounds.append({"plant": f"{sp}#0", "species": sp, "seed": seed, "k": k,
                               "greedy_coverage_2mm": 0.05 * k, "bound_coverage_2mm": 0.07 * k,
                               "online_bound_coverage_2mm": 0.06 * k})
    write_csv(folder / "steps.csv", steps, list(steps[0]))
    write_csv(folder / "episodes.csv", episodes, list(episodes[0]))
    write_csv(folder / "bounds.csv", bounds, list(bounds[0]))
    return folder


def test_full_report_numbers(tmp_path):
    a = _write_run(tmp_path / "a", ["even:11", "even:4", "even:38", "whole", "semp"])
    b = _write_run(tmp_path / "b", ["even:11", "semp:stem", "pred:r100", "oracle", "whole@sgbm"])
    rep = write_report([a, b], tmp_path / "rep")
    md = rep.markdown.read_text()
    assert [p.name for p in rep.figures] == ["fig6_even_space.png", "fig7_radius.png", "fig8_organs.png",
                                             "oracle_bounds.png"]
    assert "Omitted" not in md
    # Table III: paired improvements over even-8: whole +10 % (B) and +20 % (T), mean +15 %; semp +20 %, +10 %
    t3 = md.split("## Table III")[1].split("## ")[0]
    boxwood = next(line for line in t3.splitlines() if line.startswith("| B |"))
    assert "+10.00 %" in boxwood and "+20.00 %" in boxwood and "26.31 %" in boxwood
    assert "1,000.0" in boxwood and "1,100.0" in boxwood and "25.0 %" in boxwood   # 1000 / 4000 coverage
    mean = next(line for line in t3.splitlines() if "mean (unweighted)" in line)
    assert mean.count("+15.00 %") == 2 and "+11.90 %" in mean
    # Fig. 6: even-space at 3 / 8 / 20 images = 80 / 100 / 115 % of even-8; whole-8 = 115 % ≈ 20 images,
    # semp-8 = 115 % too, pred 101 % ≈ 8 + 12 · 1/15 = 8.8 images
    assert "| 2mm | whole | 115.0 | 20.0 | 20 |" in md
    assert "| 2mm | pred:r100 | 101.0 | 8.8 | – |" in md
    assert "even-space with 3–20 images" in md
    # the four even-8 episodes repeated in run b are read once
    assert md.count("already read from an earlier run") == 4
    # system time beside the paper's figures
    st = md.split("## System time")[1].split("## ")[0]
    assert "| even:11 | 8 | 98.0 ± 0.0 | 0.10 | 7.0 | 100.2 |" in st and "234.2" in st and "145.7" in st
    assert "clouds/taro-0__oracle__s1.ply" in md
    # GT vs stereo depth: whole 27.5 / 15 % coverage at 2 mm, whole@sgbm 22 / 10.5 %: paired change −5.5, −4.5 pp
    sd = md.split("## Ground-truth vs stereo depth")[1].split("## ")[0]
    row = next(line for line in sd.splitlines() if line.startswith("| whole | sgbm |")).split("|")
    assert row[3].strip() == "4" and row[4].startswith(" 21.2") and row[5].startswith(" 16.2")
    assert row[6].startswith(" -5.0 ± ")


def test_sections_without_data_are_left_out_with_a_note(tmp_path):
    a = _write_run(tmp_path / "a", ["whole"])
    (a / "bounds.csv").unlink()
    rep = write_report([a], tmp_path / "rep")
    md = rep.markdown.read_text()
    assert rep.figures == []
    for note in ("Table III needs even:11", "Fig. 6 needs even:n runs", "Fig. 7 needs pred:r* runs",
                 "Fig. 8 needs organ-forced runs", "oracle section needs oracle runs"):
        assert note in md
    assert "## Planners" in md and "## System time" in md
    tables = load_runs([a])
    assert len(tables.episodes) == 4 and tables.bounds == []
    with pytest.raises(InputError, match="not an NBV run folder"):
        write_report([tmp_path / "missing"], tmp_path / "rep2")

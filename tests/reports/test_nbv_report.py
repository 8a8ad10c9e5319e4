"""`compare` report from hand-made run tables: Table III arithmetic, equivalent even-space views, sections."""

import pytest
from nbv_runs import write_run

from sempnbv_cli.errors import InputError
from sempnbv_cli.reports.nbv import load_runs, write_report


def test_full_report_numbers(tmp_path):
    a = write_run(tmp_path / "a", ["even:11", "even:4", "even:38", "even:27", "whole", "semp"])
    b = write_run(tmp_path / "b", ["even:11", "semp:stem", "pred:r100", "oracle", "whole@sgbm", "sim", "sim:whole",
                                   "whole/truth"])
    rep = write_report([a, b], tmp_path / "rep")
    md = rep.markdown.read_text()
    assert [p.name for p in rep.figures] == ["fig6_even_space.png", "fig7_radius.png", "fig8_organs.png",
                                             "oracle_bounds.png", "budgets.png", "planning_time.png"]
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
    # even:38 and even:27 both take 3 images (80 % and 88 % of even-8): pooled into one point at 84 %, so
    # pred:r100 (101 %) still interpolates between 8 and 20 images; stereo-depth runs are not in the table
    assert "pooled (3 images: even:27, even:38)" in md and "| 2mm | whole@sgbm |" not in md
    # the four even-8 episodes repeated in run b are read once
    assert md.count("already read from an earlier run") == 4
    # system time beside the paper's figures
    st = md.split("## System time")[1].split("## ")[0]
    assert "| even:11 | 8 | 98.0 ± 0.0 | 0.10 | 7.0 | 100.2 |" in st and "234.2" in st and "145.7" in st
    assert "clouds/taro-0__oracle__s1.ply" in md
    # planning time: views 2 … 8 of 4 episodes = 28 planned views; even-space (1 ms) is not a planner here
    pt = md.split("## Planning time")[1].split("## ")[0]
    assert "| semp | 28 | 0.30 | 0.30 ± 0.00 | 0.120 | 0.030 | 0.150 | 0.000 |" in pt
    assert "| whole | 28 | 0.10 |" in pt and "| even:11 |" not in pt
    # GT vs stereo depth: whole 27.5 / 15 % coverage at 2 mm, whole@sgbm 22 / 10.5 %: paired change −5.5, −4.5 pp
    sd = md.split("## Ground-truth vs stereo depth")[1].split("## ")[0]
    row = next(line for line in sd.splitlines() if line.startswith("| whole | sgbm |")).split("|")
    assert row[3].strip() == "4" and row[4].startswith(" 21.2") and row[5].startswith(" 16.2")
    assert row[6].startswith(" -5.0 ± ")
    # and beside it precision, F-score and observed voxels: at the final view (k = 7 of 8) precision 2 mm is
    # 0.9 − 0.2 − 0.01 · seed for both; F = 2PR / (P + R) with R = final / 4000; observed = final
    q = next(line for line in sd.split("On the same episodes")[1].splitlines() if line.startswith("| whole | sgbm |"))
    q = [c.strip() for c in q.strip("|").split("|")]

    def f_mean(finals):
        return 100 * sum(2 * (0.7 - 0.01 * seed) * (f / 4000) / (0.7 - 0.01 * seed + f / 4000)
                         for f in finals for seed in (0, 1)) / (2 * len(finals))
    assert q[2].startswith("69.5 ± ") and q[3].startswith("69.5 ± ")
    assert q[4].startswith(f"{f_mean([1100, 600]):.1f} ± ") and q[5].startswith(f"{f_mean([880, 420]):.1f} ± ")
    assert q[6].startswith("850 ± ") and q[7].startswith("650 ± ")


def test_sections_without_data_are_left_out_with_a_note(tmp_path):
    a = write_run(tmp_path / "a", ["whole"])
    (a / "bounds.csv").unlink()
    rep = write_report([a], tmp_path / "rep")
    md = rep.markdown.read_text()
    assert [p.name for p in rep.figures] == ["planning_time.png"]
    for note in ("Table III needs even:11", "Fig. 6 needs even:n runs", "Fig. 7 needs pred:r* runs",
                 "Fig. 8 needs organ-forced runs", "oracle section needs oracle runs", "budgets need even-space",
                 "views to reach even-8 need even:11", "organ-aware vs whole-plant needs", "completion ablation needs",
                 "stopping-rule section needs"):
        assert note in md
    assert "## Planners" in md and "## System time" in md
    tables = load_runs([a])
    assert len(tables.episodes) == 4 and tables.bounds == []
    with pytest.raises(InputError, match="missing: not found"):
        write_report([tmp_path / "missing"], tmp_path / "rep2")
    with pytest.raises(InputError, match="not an NBV run folder"):
        write_report([tmp_path], tmp_path / "rep2")
    assert not (tmp_path / "rep2").exists()                 # refused: no report folder, no run record


@pytest.mark.parametrize("command", ["compare", "report"])
def test_a_truncated_steps_csv_is_a_one_line_error_naming_the_file_and_line(tmp_path, command):
    from typer.testing import CliRunner

    from sempnbv_cli.cli.app import app

    run = write_run(tmp_path / "run", ["even:11"], quality=False)
    steps = run / "steps.csv"
    text = steps.read_text()
    n_lines = text.count("\n")
    steps.write_text(text[: text.rindex(",", 0, len(text) - 1)] + "\n")     # the last row lost its last field
    res = CliRunner().invoke(app, [command, str(run), "--out", str(tmp_path / "rep")])
    assert res.exit_code == 2, res.output
    assert f"steps.csv, line {n_lines}: 16 fields where the header has 17" in " ".join(res.output.split())
    assert "Traceback" not in res.output
    steps.write_text(text[:-2])                                            # cut within the last value
    with pytest.raises(InputError, match=rf"steps.csv, line {n_lines}: the last line ends without a newline"):
        load_runs([run])
    assert not (tmp_path / "rep" / "report.md").exists()

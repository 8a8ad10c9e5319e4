"""`sempnbv report`: the whole document from saved evaluations and NBV runs, its self-contained HTML, and (when
Chromium is installed) that every figure loads in a headless browser without network access."""

import base64
import json
import re
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from nbv_runs import write_run
from synth_completion import write_synthetic
from synth_stereo import write_stereo
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.reports.paper import classify, render_html

runner = CliRunner()
SHIPPED = Path(__file__).resolve().parents[2] / "data" / "models" / "completion_tiny.pt"
SECTIONS = ("Table I: point-cloud completion", "Table II: stereo matching", "Planners", "Table III analogue",
            "Fig. 6 analogue", "Fig. 7 analogue", "Fig. 8 analogue", "Ground-truth vs stereo depth",
            "Oracle and the greedy bound", "Budgets: coverage after 3, 5, 8 and 12 views",
            "Views to reach even-space-8's coverage", "Reconstruction quality: precision, recall, F-score and coverage "
            "per organ", "Organ-aware vs whole-plant planning", "Completion ablation", "Stopping rule",
            "Planning time per view", "System time per plant",
            "Configurations and provenance")


def _ok(result):
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    """Saved results from the real evaluation commands (baseline-only Table I, SGBM-only Table II on synthetic
    data) and hand-made NBV runs, then `sempnbv report` on all of them."""
    tmp = tmp_path_factory.mktemp("report")
    comp = write_synthetic(tmp / "completion.h5", {"train": ("whole",), "val": ("whole",),
                                                   "test": ("whole", "leaf")}, n_complete=2048, n_partial=512)
    _ok(runner.invoke(app, ["eval-completion", "--data", str(comp), "--ckpt", str(SHIPPED), "--max-pairs", "3",
                            "--out", str(tmp / "eval_completion")]))
    stereo = write_stereo(tmp / "stereo.h5", {"train": 2, "test": 2})
    _ok(runner.invoke(app, ["eval-stereo", "--data", str(stereo), "--out", str(tmp / "eval_stereo")]))
    gt = write_run(tmp / "nbv_gt", ["even:11", "even:4", "even:38", "whole", "semp", "semp:stem", "pred:r100",
                                    "oracle", "sim", "sim:whole", "whole/truth"])
    sgbm = write_run(tmp / "nbv_sgbm", ["whole@sgbm"])
    out = tmp / "report"
    _ok(runner.invoke(app, ["report", str(tmp / "eval_completion" / "table1.json"), str(tmp / "eval_stereo"),
                            str(gt), str(sgbm), "--out", str(out)]))
    return out


def test_report_has_every_section_and_the_evaluations_numbers(report_dir):
    md = (report_dir / "report.md").read_text()
    for title in SECTIONS:
        assert f"## {title}" in md, title
    assert "Omitted" not in md
    assert "table1_predictions.png" in md
    t1 = json.loads((report_dir.parent / "eval_completion" / "table1.json").read_text())
    whole = t1["rows"]["baseline"]["whole"]
    assert f"| Trivial baseline | Whole | {whole['n']} | {whole['f_score']:.3f} | {whole['cd_l1']:.3f} |" in md
    assert "| Paper (Table I) | Leaf |  | 0.975 | 2.243 | 0.033 |" in md
    t2 = json.loads((report_dir.parent / "eval_stereo" / "table2.json").read_text())
    sgbm = t2["rows"]["SGBM (OpenCV)"]["all"]
    assert f"| SGBM (OpenCV) | all | 2 | {sgbm['bad_0.5']:.2f} | {sgbm['bad_2.0']:.2f} |" in md
    assert "Synthetic (ours) | all |  | 17.47 | 6.84" in md
    # provenance: each input's manifest and its resolved configuration
    prov = md.split("## Configurations and provenance")[1]
    assert "stage `completion_eval`" in prov and "stage `stereo_eval`" in prov
    assert prov.count("```yaml") == 2 and prov.count("no manifest.json") == 2   # the hand-made NBV runs
    assert "earlier invocation" not in prov     # each evaluation ran once
    manifest = json.loads((report_dir / "manifest.json").read_text())
    assert manifest["machine"]["cpus"] >= 1 and "report.html" in " ".join(manifest["outputs"])


def test_html_is_self_contained_and_every_figure_is_a_valid_png(report_dir):
    page = (report_dir / "report.html").read_text()
    md = (report_dir / "report.md").read_text()
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(figures) >= 6 and all((report_dir / f).is_file() for f in figures)
    srcs = re.findall(r'<img src="([^"]+)"', page)
    assert len(srcs) == len(figures)
    for src in srcs:
        assert src.startswith("data:image/png;base64,")
        img = cv2.imdecode(np.frombuffer(base64.b64decode(src.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[0] > 50 and img.shape[1] > 50
    # nothing to fetch: no external references, no scripts; every contents link has its heading
    assert not re.search(r'(src|href)="(https?:)?//', page) and "<script" not in page and "<link" not in page
    ids = set(re.findall(r'<h[1-3] id="([^"]+)"', page))
    links = re.findall(r'<a href="#([^"]+)"', page)
    assert len(links) == len(SECTIONS) + 1 and set(links) <= ids   # + the fused-clouds list
    assert page.count("<table>") == md.count("\n|---") and page.count("<details>") == 2


def test_bad_inputs_name_the_file(tmp_path):
    (tmp_path / "empty").mkdir()
    res = runner.invoke(app, ["report", str(tmp_path / "empty"), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "empty: expected an NBV run folder" in res.output
    res = runner.invoke(app, ["report", str(tmp_path / "nope.json"), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "nope.json: not found" in res.output and "expected" not in res.output
    assert not (tmp_path / "r").exists()                    # a refused report leaves no folder behind
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "table2.json").write_text(json.dumps({"rows": {}}))
    res = runner.invoke(app, ["report", str(tmp_path / "bad"), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "table2.json: field 'paper' missing" in res.output
    assert classify(tmp_path / "bad").kind == "stereo"
    with pytest.raises(Exception, match="figure referenced by the report is missing"):
        render_html("![x](nope.png)\n", tmp_path)


def _chromium() -> str | None:
    return next((p for n in ("chromium", "chromium-browser", "google-chrome", "chromium-headless-shell")
                 if (p := shutil.which(n))), None)


@pytest.mark.skipif(_chromium() is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_every_figure_loads_in_headless_chromium(report_dir, tmp_path):
    """Open a copy of the page with a probe appended that counts the images the browser decoded, offline."""
    page = (report_dir / "report.html").read_text()
    probe = ("<script>window.addEventListener('load', () => { const imgs = [...document.images]; "
             "const ok = imgs.filter(i => i.complete && i.naturalWidth > 0).length; "
             "document.body.insertAdjacentHTML('beforeend', `<p id=probe>figures ${ok}/${imgs.length} tables "
             "${document.querySelectorAll('table').length}</p>`); });</script>")
    probed = tmp_path / "probed.html"
    probed.write_text(page.replace("</body>", probe + "</body>"))
    out = subprocess.run([_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                          "--no-first-run", "--user-data-dir=" + str(tmp_path / "profile"),
                          "--virtual-time-budget=10000", "--dump-dom", probed.as_uri()],
                         capture_output=True, text=True, timeout=120)
    m = re.search(r"figures (\d+)/(\d+) tables (\d+)", out.stdout)
    assert m, out.stderr[-2000:]
    n_img = len(re.findall(r"<img ", page))
    assert (int(m.group(1)), int(m.group(2))) == (n_img, n_img) and n_img >= 6
    assert int(m.group(3)) == page.count("<table>")


def test_provenance_lists_the_earlier_invocations_of_a_resumed_stage(report_dir, tmp_path):
    run = shutil.copytree(report_dir.parent / "eval_stereo", tmp_path / "eval_stereo")
    m = json.loads((run / "manifest.json").read_text())
    first = m | {"started": "2026-01-01T00:00:00+0000", "commit": "abc123", "computed": 3, "skipped": 0}
    (run / "manifest.json").write_text(json.dumps(m | {"earlier_runs": [first]}))
    _ok(runner.invoke(app, ["report", str(run), "--out", str(tmp_path / "r")]))
    prov = (tmp_path / "r" / "report.md").read_text().split("## Configurations and provenance")[1]
    assert "earlier invocation (resumed since): started 2026-01-01T00:00:00+0000" in prov
    assert "commit `abc123`; 3 computed, 0 done before" in prov

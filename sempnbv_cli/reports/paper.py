"""`sempnbv report`: one document from saved results only: Table I (completion), Table II (stereo) and every NBV
section of `compare` (Table III, Fig. 6–8 analogues, GT vs stereo depth, oracle, planning time, system time),
each beside the paper's values, followed by the configuration and manifest that produced each input.

Writes `report.md` with its PNG figures beside it, and `report.html`: the same content as one self-contained page
(figures inlined as data URIs, styles inline, no script, no network access needed).
"""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from sempnbv_cli import __version__
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import write_text
from sempnbv_cli.io.manifest import RunRecord, machine, source_commit
from sempnbv_cli.reports.nbv import RUN_TABLES, nbv_sections

KINDS = ("completion", "stereo", "nbv")
#: Metrics file of each evaluation kind.
METRICS_FILE = {"completion": "table1.json", "stereo": "table2.json"}


@dataclass(frozen=True)
class ReportInput:
    """One saved result: its kind, its folder (manifest and resolved config live there) and its metrics file."""

    kind: str
    folder: Path
    metrics: Path | None = None


@dataclass
class PaperReport:
    markdown: Path
    html: Path
    inputs: list[ReportInput] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    sections: list[str] = field(default_factory=list)


def classify(path: str | Path | ReportInput) -> ReportInput:
    """An NBV run folder (steps.csv + episodes.csv), a completion evaluation (table1.json or its folder) or a
    stereo evaluation (table2.json or its folder); an input classified before is returned as it is."""
    if isinstance(path, ReportInput):
        return path
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: not found")
    if p.is_file():
        for kind, name in METRICS_FILE.items():
            if p.name == name:
                return ReportInput(kind, p.parent, p)
    elif p.is_dir():
        if (p / "steps.csv").is_file() and (p / "episodes.csv").is_file():
            return ReportInput("nbv", p)
        for kind, name in METRICS_FILE.items():
            if (p / name).is_file():
                return ReportInput(kind, p, p / name)
    raise InputError(f"{p}: expected an NBV run folder (steps.csv + episodes.csv), a completion evaluation "
                     "(table1.json or its folder, from eval-completion) or a stereo evaluation (table2.json or its "
                     "folder, from eval-stereo)")


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: not readable as JSON ({e})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object")
    return data


def _demote(md: str) -> str:
    """A stage's own Markdown table file starts with `# Title`; in the report every heading goes one level down."""
    return re.sub(r"^(#+) ", r"#\1 ", md, flags=re.MULTILINE)


def _completion_section(inp: ReportInput, out: Path, figures: list[Path], index: int) -> str:
    from sempnbv_cli.training.evaluate import table_markdown

    result = _read_json(inp.metrics)
    for key in ("rows", "paper", "classes", "split", "data", "units"):
        if key not in result:
            raise InputError(f"{inp.metrics}: field {key!r} missing (expected the table1.json of eval-completion)")
    text = _demote(table_markdown(result)).replace("## Completion: Table I", "## Table I: point-cloud completion", 1)
    text += f"\nFrom `{inp.metrics}`."
    pred = inp.folder / "predictions.png"
    if pred.is_file():
        name = f"table1_predictions{'' if index == 0 else f'_{index}'}.png"
        figures.append(Path(shutil.copyfile(pred, out / name)))
        text += (f"\n\n![completion examples]({name})\n\nTest-split examples: partial input, our prediction and the "
                 "ground truth, coloured by organ (axes in metres).")
    return text


def _stereo_section(inp: ReportInput) -> str:
    from sempnbv_cli.training.stereo_eval import table_markdown

    result = _read_json(inp.metrics)
    for key in ("rows", "paper", "split", "data", "pairs", "aggregation"):
        if key not in result:
            raise InputError(f"{inp.metrics}: field {key!r} missing (expected the table2.json of eval-stereo)")
    text = _demote(table_markdown(result)).replace("## Stereo: Table II", "## Table II: stereo matching", 1)
    return text + f"\nFrom `{inp.metrics}`."


def _manifest(folder: Path) -> dict | None:
    for name in ("manifest.json", *sorted(p.name for p in folder.glob("*.manifest.json"))):
        if (folder / name).is_file():
            return _read_json(folder / name)
    return None


def _provenance(inputs: Sequence[ReportInput]) -> str:
    """Per input: the command, version, commit, machine, seed and times of its manifest, then its resolved
    configuration (a YAML block that can be passed back as `--config`)."""
    parts = ["## Configurations and provenance\n\nEach input's manifest (what ran, where and when) and its resolved "
             "configuration."]
    for inp in inputs:
        m = _manifest(inp.folder)
        if m is None:
            parts.append(f"### {inp.kind}: `{inp.folder}`\n\n- no manifest.json in this folder (not written by a "
                         "sempnbv stage, or copied without it)")
            continue
        mach = m.get("machine") or {}
        where = ", ".join(str(x) for x in (mach.get("cpu"), f"{mach['cpus']} CPUs" if mach.get("cpus") else None,
                                           f"{mach['memory_gib']} GiB" if mach.get("memory_gib") else None,
                                           mach.get("cuda_device")) if x) or "not recorded (an older manifest)"
        lines = [f"### {inp.kind}: `{inp.folder}`", "",
                 f"- stage `{m.get('stage', '–')}`, sempnbv {m.get('version', '–')}, commit "
                 f"`{m.get('commit') or 'not recorded'}`",
                 f"- machine: {where}; platform {m.get('platform', '–')}",
                 f"- seed {m.get('seed', '–')}; started {m.get('started', '–')}, finished {m.get('finished', '–')}"]
        if m.get("command"):
            lines.append("- command: `" + " ".join(str(c) for c in m["command"]).replace("`", "'") + "`")
        for r in m.get("earlier_runs") or []:
            done = f"; {r['computed']} computed, {r['skipped']} done before" if "computed" in r else ""
            lines.append(f"- earlier invocation (resumed since): started {r.get('started', '–')}, finished "
                         f"{r.get('finished', '–')}, commit `{r.get('commit') or 'not recorded'}`{done}")
        cfg = inp.folder / "resolved_config.yaml"
        text = cfg.read_text() if cfg.is_file() else (yaml.safe_dump(m["config"], sort_keys=False)
                                                      if isinstance(m.get("config"), dict) else None)
        if text:
            lines += ["", "```yaml", text.rstrip(), "```"]
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


def _slug(title: str) -> str:
    """GitHub-style heading anchor: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", title.lower()).strip().replace(" ", "-")


def build_markdown(items: Sequence[ReportInput], out: str | Path) -> tuple[str, list[Path], list[str]]:
    """The report's Markdown text for the classified inputs, the figures written into `out`, the section titles."""
    if not items:
        raise InputError("report: give at least one input (NBV run folders, table1.json, table2.json)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures: list[Path] = []
    sections: list[str] = []
    omitted: list[str] = []
    completion = [i for i in items if i.kind == "completion"]
    stereo = [i for i in items if i.kind == "stereo"]
    runs = [i for i in items if i.kind == "nbv"]
    sections += [_completion_section(i, out, figures, k) for k, i in enumerate(completion)]
    if not completion:
        omitted.append("Table I needs a completion evaluation (eval-completion's table1.json)")
    sections += [_stereo_section(i) for i in stereo]
    if not stereo:
        omitted.append("Table II needs a stereo evaluation (eval-stereo's table2.json)")
    notes: list[str] = []
    if runs:
        nbv = nbv_sections([i.folder for i in runs], out)
        sections += nbv.sections
        figures += nbv.figures
        omitted += nbv.omitted
        notes += nbv.notes
    else:
        omitted.append("Table III, Fig. 6–8, the oracle, budget, stereo-depth, planning-time and system-time "
                       "sections need NBV run folders (run-nbv)")
    sections.append(_provenance(items))
    mach = machine()
    titles = [s.splitlines()[0].removeprefix("## ").strip() for s in sections]
    head = [
        "# SemP-NBV reproduction report",
        f"Built {time.strftime('%Y-%m-%d %H:%M %Z')} by sempnbv {__version__} (commit "
        f"`{source_commit() or 'not recorded'}`) from saved results only; each input's own commit and machine are "
        f"in its provenance section. Report machine: {mach.get('cpu') or mach['platform']}, {mach['cpus']} CPUs.",
        "Inputs: " + ", ".join(f"`{i.metrics or i.folder}` ({i.kind})" for i in items) + ".",
        "Our numbers come from this project's procedural plants, renderer and CPU-scale training; the paper's (UE5 "
        "scenes, photogrammetry plants, GPU training) are shown beside them as references, not as like-for-like "
        "comparisons. NBV system times are modelled, not measured on a robot.",
        "Contents: " + " · ".join(f"[{t}](#{_slug(t)})" for t in titles),
    ]
    if omitted:
        head.append("Omitted (no data): " + "; ".join(omitted) + ".")
    head += [f"Note: {n}" for n in notes]
    return "\n\n".join(head + sections) + "\n", figures, titles


_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;max-width:1180px;margin:2em auto;padding:0 1em;
line-height:1.45;color:#1b1b1b}
h1{border-bottom:2px solid #4a7a3a}h2{border-bottom:1px solid #ccc;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:.85em;display:block;overflow-x:auto}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right}th{background:#eef3ea}
td:first-child,th:first-child,td:nth-child(2){text-align:left}
img{max-width:100%;height:auto;border:1px solid #eee}
code{background:#f4f4f4;padding:0 .2em;border-radius:3px;font-size:.9em}
pre{background:#f7f7f7;padding:.8em;overflow-x:auto;font-size:.8em}
details{margin:.5em 0}summary{cursor:pointer;color:#2f5d23}
"""


def render_html(markdown_text: str, folder: str | Path, title: str = "SemP-NBV reproduction report") -> str:
    """Markdown → one self-contained HTML page: images under `folder` inlined as base64 data URIs (a missing image
    is an InputError), heading ids for the contents links, YAML blocks folded into <details>."""
    from markdown_it import MarkdownIt

    folder = Path(folder)
    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse(markdown_text)
    for i, tok in enumerate(tokens):
        if tok.type == "heading_open" and i + 1 < len(tokens):
            tok.attrSet("id", _slug(tokens[i + 1].content))
        for child in tok.children or []:
            if child.type != "image":
                continue
            src = str(child.attrGet("src") or "")
            path = folder / src
            if not path.is_file():
                raise InputError(f"{path}: figure referenced by the report is missing")
            data = base64.b64encode(path.read_bytes()).decode("ascii")
            child.attrSet("src", f"data:image/png;base64,{data}")

    default_fence = md.renderer.rules["fence"]

    def fence(_renderer, tokens, idx, options, env):
        rendered = default_fence(tokens, idx, options, env)
        if tokens[idx].info.strip() == "yaml":
            return f"<details><summary>resolved configuration</summary>{rendered}</details>\n"
        return rendered

    md.add_render_rule("fence", fence)
    body = md.renderer.render(tokens, md.options, {})
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n{body}</body>\n</html>\n")


def write_paper_report(inputs: Sequence[str | Path | ReportInput], out: str | Path) -> PaperReport:
    """Write report.md (+ PNGs), the self-contained report.html and the run record into `out` (locked while it
    is written); a bad input fails before anything is written."""
    out = Path(out)
    items = [classify(p) for p in inputs]
    with RunRecord(out, "report", {"report": {"inputs": [str(p) for p in inputs]}}, lock=True) as record:
        text, figures, titles = build_markdown(items, out)
        record.accept()
        md_path = write_text(out / "report.md", text)
        html_path = write_text(out / "report.html", render_html(text, out))
        for item in items:
            files = [item.metrics] if item.metrics else [item.folder / n for n in RUN_TABLES]
            for f in files:
                if f.is_file():
                    record.add_input(f)
        for f in [html_path, md_path, *figures]:
            record.add_output(f)
        record.finish(sections=titles)
    return PaperReport(md_path, html_path, items, figures, titles)

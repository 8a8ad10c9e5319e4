"""`sempnbv report`: the HTML + Markdown report from saved results (evaluations and NBV runs)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sempnbv_cli.cli.common import out_console, user_errors


def report(
    ctx: typer.Context,
    inputs: Annotated[list[Path], typer.Argument(
        help="Saved results, any order: NBV run folders (run-nbv), completion evaluations (table1.json or its "
             "folder, from eval-completion), stereo evaluations (table2.json or its folder, from eval-stereo).")],
    out: Annotated[Path, typer.Option(help="Report folder: report.html (self-contained), report.md + PNG "
                                           "figures, manifest.")] = Path("runs/report"),
) -> None:
    """One report from saved results only (nothing is recomputed): Table I, Table II, Table III, the Fig. 6–8
    analogues, the oracle curve, GT vs stereo depth, planning time and modelled system time, each beside the
    paper's values, with the configuration that produced each input."""
    with user_errors(ctx):
        from sempnbv_cli.io.manifest import RunRecord
        from sempnbv_cli.reports.paper import classify, write_paper_report

        items = [classify(p) for p in inputs]      # a bad input fails here, before anything is written
        record = RunRecord(out, "report", {"report": {"inputs": [str(p) for p in inputs]}})
        rep = write_paper_report(items, out)
        for item in rep.inputs:
            files = [item.metrics] if item.metrics else [item.folder / n for n in ("steps.csv", "episodes.csv",
                                                                                    "bounds.csv")]
            for f in files:
                if f.is_file():
                    record.add_input(f)
        for p in [rep.html, rep.markdown, *rep.figures]:
            record.add_output(p)
        record.finish(sections=rep.sections)
        out_console.print(f"report: {rep.html} (self-contained; Markdown twin {rep.markdown}, "
                          f"{len(rep.figures)} figures beside it)")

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
        from sempnbv_cli.reports.paper import write_paper_report

        rep = write_paper_report(inputs, out)
        out_console.print(f"report: {rep.html} (self-contained; Markdown twin {rep.markdown}, "
                          f"{len(rep.figures)} figures beside it)")

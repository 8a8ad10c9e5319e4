"""The `sempnbv` command: one Typer app, one module per command group."""

from __future__ import annotations

from typing import Annotated

import typer

from sempnbv_cli import __version__
from sempnbv_cli.cli import completion, datasets, nbv, plants, report, robot, scenes, stereo, stereo_train

app = typer.Typer(
    name="sempnbv",
    help="sempnbv: autonomous 3D plant phenotyping — procedural plants, scenes, and next-best-view planning "
         "(SemP-NBV) on CPUs.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"sempnbv {__version__}")
        raise typer.Exit()


@app.callback()
def root(
    ctx: typer.Context,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks for errors.")] = False,
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    ctx.obj = {"debug": debug}


app.add_typer(plants.app, name="plants")
app.add_typer(scenes.app, name="scenes")
app.add_typer(datasets.app, name="dataset")
app.add_typer(stereo.app, name="stereo")
app.command("gen-scenes")(scenes.gen_scenes)
app.command("gen-dataset")(datasets.gen_dataset)
app.command("train-completion")(completion.train_completion)
app.command("eval-completion")(completion.eval_completion)
app.command("run-nbv")(nbv.run_nbv)
app.command("compare")(nbv.compare)
app.command("export-completion")(completion.export_completion)
app.command("train-stereo")(stereo_train.train_stereo)
app.command("eval-stereo")(stereo_train.eval_stereo)
app.command("export-stereo")(stereo_train.export_stereo)
app.command("report")(report.report)
app.command("fuse")(robot.fuse)
app.command("plan-view")(robot.plan_view)
app.command("import-bag")(robot.import_bag)
app.command("export-episode")(robot.export_episode)


def main() -> None:
    app()


if __name__ == "__main__":  # `python -m sempnbv_cli.cli.app …`, e.g. under torchrun
    main()

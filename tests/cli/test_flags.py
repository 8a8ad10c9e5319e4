"""Config flags: one Typer option per config field, with the field's help, type, choices and validation."""

from typing import Literal

import pytest
import typer
from pydantic import BaseModel, ConfigDict, Field
from typer.testing import CliRunner

from sempnbv_cli.cli.app import app
from sempnbv_cli.cli.common import user_errors
from sempnbv_cli.cli.flags import ConfigFlags, Flag, Overrides, config_command, field_help

runner = CliRunner()


class _Toy(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    count: int = Field(3, ge=1, description="how many things")
    mode: Literal["fast", "exact"] = Field("exact", description="how to count")
    names: list[str] = Field([], description="names to keep")
    loud: bool = Field(False, description="shout the result")
    path: str | None = Field(None, description="where to write")


FLAGS = ConfigFlags(_Toy, "toy", Flag("count", ("--count", "-c")), Flag("mode"), Flag("names", note="repeatable"),
                    Flag("loud"), Flag("path", metavar="PATH"))


def _toy_app() -> typer.Typer:
    toy = typer.Typer()

    def _cmd(ctx: typer.Context, label: str = "x", overrides: Overrides | None = None) -> None:
        """Print the resolved toy config."""
        with user_errors(ctx):
            typer.echo(f"{label} {FLAGS.load(None, None, overrides or {}).model_dump()}")

    toy.command()(config_command(_cmd, FLAGS))
    return toy


def _flat(text: str) -> str:
    return " ".join(text.replace("│", " ").split())


def test_flags_override_fields_and_leave_the_rest_to_the_config():
    toy = _toy_app()
    r = runner.invoke(toy, ["--label", "y", "-c", "5", "--names", "a,b", "--names", "c", "--loud"])
    assert r.exit_code == 0, r.output
    assert r.output.strip() == "y {'count': 5, 'mode': 'exact', 'names': ['a', 'b', 'c'], 'loud': True, 'path': None}"
    r = runner.invoke(toy, [])
    assert r.exit_code == 0 and "'count': 3" in r.output and "'loud': False" in r.output


def test_flag_values_are_checked_by_the_config_and_errors_name_the_flag():
    toy = _toy_app()
    r = runner.invoke(toy, ["--mode", "slow"])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "error: --mode 'slow': toy.mode = 'slow': Input should be 'fast' or 'exact'" in _flat(r.output)
    r = runner.invoke(toy, ["-c", "0"])
    assert r.exit_code == 2 and "--count 0: toy.count = 0: Input should be greater than or equal to 1" in r.output


def test_help_comes_from_the_field():
    assert field_help(_Toy, "count", section="toy") == "How many things (config: toy.count, default 3)."
    assert field_help(_Toy, "names", "repeatable") == "Names to keep; repeatable (config: names, default none)."
    r = runner.invoke(_toy_app(), ["--help"], env={"COLUMNS": "200"})
    text = _flat(r.output)
    assert "--mode [fast|exact] How to count (config: toy.mode, default exact)." in text
    assert "--loud --no-loud" in text and "--path PATH Where to write" in text


def test_a_flag_must_name_a_field():
    with pytest.raises(ValueError, match="no field 'colour'"):
        ConfigFlags(_Toy, "toy", Flag("colour"))


def test_run_nbv_help_shows_the_config_descriptions_and_choices():
    r = runner.invoke(app, ["run-nbv", "--help"], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    text = _flat(r.output)
    for fragment in ("--depth [gt|sgbm|net] Depth of the captures: the renderer's (gt)",
                     "(config: nbv.depth_source, default gt).",
                     "--executor [local|dask] Where the episodes run",
                     "Images per episode, the top-down view included; even:n runs have their own count",
                     "(config: nbv.views, default 8).",
                     "Re-runs of a failed unit before the run reports it (config: nbv.retries, default 2)."):
        assert fragment in text, (fragment, text)


def test_a_dotted_flag_sets_a_nested_config_field_and_is_blamed_by_its_name():
    from sempnbv_cli.cli.nbv import FLAGS
    from sempnbv_cli.errors import ConfigError

    cfg = FLAGS.load(None, ["nbv.options.clearance_m=0.05"], {"nbv__options__completer": "truth"})
    assert cfg.options.completer == "truth" and cfg.options.clearance_m == 0.05
    with pytest.raises(ConfigError, match="--completer"):
        FLAGS.load(None, [], {"nbv__options__completer": "perfect"})

"""Shared CLI plumbing: user-error handling, config options, tables, progress bars, cache location."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from sempnbv_cli.errors import SempnbvError

console = Console(stderr=True)
out_console = Console()

ConfigOpt = Annotated[Path | None, typer.Option("--config", help="YAML config file (e.g. configs/quick.yaml).")]
SetOpt = Annotated[list[str] | None, typer.Option(
    "--set", help="Override a config value, repeatable: --set scenes.rows=6.")]
CacheOpt = Annotated[Path | None, typer.Option(
    help="Folder caching generated plant meshes (default: $SEMPNBV_CACHE or ~/.cache/sempnbv).")]
NoCacheOpt = Annotated[bool, typer.Option("--no-cache", help="Regenerate plants instead of using the cache.")]


@contextlib.contextmanager
def user_errors(ctx: typer.Context) -> Iterator[None]:
    """Turn user-facing errors (bad input, and OS errors such as a missing permission, a file where a folder
    should be, a full disk) into one red line and exit code 2 (a traceback only with --debug)."""
    try:
        yield
    except (SempnbvError, OSError) as e:
        if ctx.obj and ctx.obj.get("debug"):
            raise
        message = os_error_message(e) if isinstance(e, OSError) else str(e)
        console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True, markup=True)
        raise typer.Exit(2) from None


def os_error_message(e: OSError) -> str:
    """`what (path)` of an OS error, e.g. `Permission denied (runs/x)`, `Not a directory (a/file/b)`."""
    what = e.strerror or str(e) or type(e).__name__
    paths = [str(p) for p in (e.filename, e.filename2) if p is not None]
    return f"{what} ({' → '.join(paths)})" if paths else what


def print_table(table: Table) -> None:
    """A table on stdout: fitted to a terminal; at its full width in a file or pipe, so that no cell is cut."""
    if out_console.is_terminal:
        out_console.print(table)
        return
    Console(file=out_console.file, width=100_000, color_system=None).print(table)


def cache_dir(cache: Path | None, no_cache: bool) -> Path | None:
    """Plant-mesh cache folder, or None when disabled."""
    if no_cache:
        return None
    if cache is not None:
        return cache
    env = os.environ.get("SEMPNBV_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sempnbv"


def progress_bar() -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=console, transient=False)


@contextlib.contextmanager
def training_progress() -> Iterator[Progress | None]:
    """A progress bar in the process that reports (the only one, or rank 0 under torchrun); None in the other
    ranks, which print nothing."""
    from sempnbv_cli.training.distributed import launch_env

    if not launch_env().is_main:
        yield None
        return
    with progress_bar() as bar:
        yield bar

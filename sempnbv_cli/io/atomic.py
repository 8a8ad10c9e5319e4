"""Atomic file writes: write to a temporary file in the target folder, then rename over the target,
so a crash never leaves a half-written output and never destroys the previous one."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it replaces `path`, on error it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)   # see temp_pattern
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual permissions
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def write_bytes(path: str | Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any) -> Path:
    return write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def write_png(path: str | Path, fig: Any, dpi: int = 100, **savefig_kwargs: Any) -> Path:
    """Save a matplotlib figure as PNG atomically (the caller closes pyplot figures)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, **savefig_kwargs)
    return Path(path)


def temp_pattern(name: str) -> str:
    """The glob of the temporary files that `atomic_path` makes for a target called `name`."""
    return f".{name}.*.tmp"


def remove_stale_temps(folder: str | Path, names: list[str] | None = None) -> list[Path]:
    """Remove the temporary files that a killed writer left in `folder` (kill -9 skips the clean-up of
    `atomic_path`): those of the targets `names`, or every `.*.tmp` of atomic_path's form when None. Only
    for folders that the caller alone writes (a stage holding the folder's lock). Returns what it removed."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    patterns = [temp_pattern(n) for n in names] if names is not None else [".?*.*.tmp"]
    removed = []
    for pattern in patterns:
        for p in sorted(folder.glob(pattern)):
            if p.is_file():
                p.unlink(missing_ok=True)
                removed.append(p)
    return removed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask

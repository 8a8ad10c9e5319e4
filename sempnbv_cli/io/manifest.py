"""Run folders: every stage writes `resolved_config.yaml` and `manifest.json` (inputs with hashes,
seed, package version, start/end time) next to its outputs, and may hold a lock on its folder while it runs
(docs/architecture.md, run folders)."""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from sempnbv_cli import __version__
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import write_json, write_text


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def _plain(obj: Any) -> Any:
    """Config objects → plain YAML/JSON-safe data (tuples become lists)."""
    if hasattr(obj, "model_dump"):
        obj = obj.model_dump(mode="json")
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


@functools.cache
def source_commit() -> str | None:
    """The git commit of the package's source tree (`+dirty` when tracked files differ from it), or None when
    it is not a git checkout (an installed wheel) or git is missing."""
    src = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "") if head else None


def machine() -> dict[str, Any]:
    """What ran the stage: platform, CPU model and count, memory (GiB), and a CUDA device if torch sees one."""
    info: dict[str, Any] = {"platform": platform.platform(), "cpus": os.cpu_count()}
    try:
        with open("/proc/cpuinfo") as f:
            info["cpu"] = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), None)
        with open("/proc/meminfo") as f:
            kb = next((int(ln.split()[1]) for ln in f if ln.startswith("MemTotal")), None)
        info["memory_gib"] = round(kb / 2**20, 1) if kb else None
    except OSError:
        pass
    torch = sys.modules.get("torch")   # only when the stage imported it: the manifest never imports torch itself
    if torch is not None and torch.cuda.is_available():
        info["cuda_device"] = torch.cuda.get_device_name(0)
    return info


class RunRecord:
    """Collects what a stage read and wrote. Nothing is written until the stage accepts the run (`accept()`,
    after its checks of the folder passed), so a refused run leaves the folder as it was; `finish()` writes
    the manifest atomically and releases the folder's lock. Use it as a context manager so that the lock is
    released when the stage raises."""

    def __init__(self, out_dir: str | Path, stage: str, config: Any = None, seed: int | None = None,
                 name: str | None = None, lock: bool = False):
        """Output folder `out_dir`. `config`: the stage's config model, or a dict {section: model} for a
        stage that reads several sections; the resolved config is written so that it can be passed back
        as `--config`. With `name` (a command writing one file, e.g. `sheet.png`) the manifest is
        `<name>.manifest.json` with the resolved config inside it, so that several such outputs can share a
        folder; otherwise `resolved_config.yaml` + `manifest.json`. `lock`: hold an exclusive lock on the
        folder until `finish()` (or the process ends), so that a second run into it refuses (InputError)."""
        self.out_dir = Path(out_dir)
        self.stage = stage
        self.name = name
        sections = config if isinstance(config, dict) else {stage: config} if config is not None else {}
        self.config = {k: _plain(v) for k, v in sections.items()}
        self.seed = seed
        self.inputs: dict[str, str] = {}
        self.outputs: list[str] = []
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self.accepted = False
        self._made_folder = lock and not self.out_dir.exists()
        self._lock_fd: int | None = lock_folder(self.out_dir) if lock else None

    def __enter__(self) -> RunRecord:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def release(self) -> None:
        """Release the folder's lock (idempotent); a folder that the lock created for a run that was never
        accepted is removed again when it is still empty."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)     # closing the descriptor drops the flock
            self._lock_fd = None
            if self._made_folder and not self.accepted:
                with contextlib.suppress(OSError):
                    self.out_dir.rmdir()

    def accept(self) -> None:
        """The run passed its checks: create the folder and write `resolved_config.yaml` (atomically, once)."""
        if self.accepted:
            return
        self.accepted = True
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if self.config and self.name is None:
            write_text(self.out_dir / "resolved_config.yaml", yaml.safe_dump(self.config, sort_keys=False))

    def add_input(self, path: str | Path) -> None:
        p = Path(path)
        self.inputs[str(p)] = sha256_file(p) if p.is_file() else "(not a file)"

    def add_output(self, path: str | Path) -> None:
        self.outputs.append(str(Path(path)))

    def finish(self, **extra: Any) -> Path:
        """Write the manifest (accepting the run first if the stage did not) and release the lock."""
        self.accept()
        manifest = {
            "stage": self.stage,
            "package": "sempnbv-cli",
            "version": __version__,
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "commit": source_commit(),
            "machine": machine(),
            "command": sys.argv,
            "seed": self.seed,
            "started": self.started,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "inputs": self.inputs,
            "outputs": self.outputs,
            **extra,
        }
        path = self.out_dir / ("manifest.json" if self.name is None else f"{self.name}.manifest.json")
        earlier = _earlier_runs(path)
        if earlier:
            manifest["earlier_runs"] = earlier
        if self.name is not None:
            manifest["config"] = self.config
        write_json(path, manifest)
        self.release()
        return path


def lock_folder(folder: str | Path) -> int:
    """Take an exclusive, non-blocking flock on `folder` (created if missing) and return its descriptor; the
    lock lasts until the descriptor is closed or the process ends, even by kill -9. A folder locked by
    another run raises InputError naming it. No lock file is left behind: the lock is on the folder itself."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as e:
        raise InputError(f"{folder}: cannot use as an output folder ({e.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise InputError(f"{folder}: another sempnbv run is writing into this folder; wait for it to finish "
                         "or use another --out") from None
    return fd


#: What a manifest keeps of each earlier invocation in the same folder (a resumed stage), newest last.
EARLIER_KEYS = ("started", "finished", "commit", "version", "command", "machine", "computed", "skipped")
#: At most this many earlier invocations are kept.
MAX_EARLIER_RUNS = 20


def _earlier_runs(path: Path) -> list[dict[str, Any]]:
    """The invocations recorded by the manifest at `path` (a stage resumed in the same folder), so that the new
    manifest still says when, where and by which commit the work was first done; [] if there is none (an
    unreadable file is not an error: it is replaced)."""
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    if not isinstance(old, dict):
        return []
    runs = [r for r in old.get("earlier_runs", []) if isinstance(r, dict)]
    runs.append({k: old[k] for k in EARLIER_KEYS if k in old})
    return runs[-MAX_EARLIER_RUNS:]

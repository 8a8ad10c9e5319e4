"""Run folders: every stage writes `resolved_config.yaml` and `manifest.json` (inputs with hashes,
seed, package version, start/end time) next to its outputs."""

from __future__ import annotations

import hashlib
import platform
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from sempnbv_cli import __version__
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


class RunRecord:
    """Collects what a stage read and wrote; `finish()` writes the manifest atomically."""

    def __init__(self, out_dir: str | Path, stage: str, config: Any = None, seed: int | None = None,
                 name: str | None = None):
        """Output folder `out_dir`. `config`: the stage's config model, or a dict {section: model} for a
        stage that reads several sections; the resolved config is written so that it can be passed back
        as `--config`. With `name` (a command writing one file, e.g. `sheet.png`) the manifest is
        `<name>.manifest.json` with the resolved config inside it, so that several such outputs can share a
        folder; otherwise `resolved_config.yaml` + `manifest.json`."""
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.stage = stage
        self.name = name
        sections = config if isinstance(config, dict) else {stage: config} if config is not None else {}
        self.config = {k: _plain(v) for k, v in sections.items()}
        self.seed = seed
        self.inputs: dict[str, str] = {}
        self.outputs: list[str] = []
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        if config is not None and name is None:
            write_text(self.out_dir / "resolved_config.yaml", yaml.safe_dump(self.config, sort_keys=False))

    def add_input(self, path: str | Path) -> None:
        p = Path(path)
        self.inputs[str(p)] = sha256_file(p) if p.is_file() else "(not a file)"

    def add_output(self, path: str | Path) -> None:
        self.outputs.append(str(Path(path)))

    def finish(self, **extra: Any) -> Path:
        manifest = {
            "stage": self.stage,
            "package": "sempnbv-cli",
            "version": __version__,
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "command": sys.argv,
            "seed": self.seed,
            "started": self.started,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "inputs": self.inputs,
            "outputs": self.outputs,
            **extra,
        }
        if self.name is not None:
            manifest["config"] = self.config
            return write_json(self.out_dir / f"{self.name}.manifest.json", manifest)
        return write_json(self.out_dir / "manifest.json", manifest)

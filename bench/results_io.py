"""What every benchmark writes beside its figures: the machine and its load, and the JSON file itself."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

from sempnbv_cli.io.atomic import write_json


def machine_fields(load_before: float) -> dict:
    """The 1-minute load average before (given) and after the run, the CPU count, torch and the processor."""
    import torch

    return {"load_avg_1min_before": load_before, "load_avg_1min_after": round(os.getloadavg()[0], 2),
            "cpu_count": os.cpu_count(), "torch": torch.__version__,
            "machine": platform.processor() or platform.machine()}


def write_result(path: Path, result: dict | list, echo: bool = True) -> None:
    """Write the result as indented JSON (temp file, then rename: a killed run never leaves half a file) and,
    with `echo`, print it."""
    write_json(path, result)
    if echo:
        print(json.dumps(result, indent=2))

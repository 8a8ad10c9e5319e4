"""Episode result files: one JSON per episode (the resume marker), the fused cloud as PLY, and the run's CSVs.

Layout of a run folder:
    episodes/<plant>__<planner>__s<seed>.json   rows, summary and planner info of one episode (written last)
    clouds/<plant>__<planner>__s<seed>.ply      fused target cloud, vertex colours by organ + `label`
    visibility/<plant>__s<seed>.npz             ground-truth visibility and greedy-bound cache
    steps.csv, episodes.csv, bounds.csv         tables over the episodes of the run
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import write_json, write_text

#: Format tag of the per-episode JSON files.
EPISODE_FORMAT = "sempnbv.nbv_episode/1"
#: steps.csv columns that always come first, in this order (metric columns follow, then the timings).
STEP_HEAD = ("plant", "species", "planner", "seed", "step", "cam_x", "cam_y", "cam_z", "dir_x", "dir_y", "dir_z",
             "reachable", "moved", "ik_ok", "n_points", "fused_points")
STEP_TAIL = ("plan_s", "completion_s", "candidates_s", "hpr_s", "other_s", "motion_s", "system_s", "organ",
             "radius_m", "n_tried", "wall_s")
#: CoverageTracker entries left out of steps.csv (`view` duplicates step, `n_pixels` duplicates n_points).
DROPPED_METRICS = ("view", "n_pixels")


def safe_name(text: str) -> str:
    """A file-name fragment: runs of characters other than letters, digits, '.', '_' become '-'."""
    return re.sub(r"[^A-Za-z0-9._]+", "-", text).strip("-") or "x"


def episode_stem(plant_id: str, planner: str, seed: int) -> str:
    return f"{safe_name(plant_id)}__{safe_name(planner)}__s{seed}"


def visibility_path(out: Path, plant_id: str, seed: int) -> Path:
    return Path(out) / "visibility" / f"{safe_name(plant_id)}__s{seed}.npz"


def episode_json_path(out: Path, plant_id: str, planner: str, seed: int) -> Path:
    return Path(out) / "episodes" / f"{episode_stem(plant_id, planner, seed)}.json"


def cloud_path(out: Path, plant_id: str, planner: str, seed: int) -> Path:
    return Path(out) / "clouds" / f"{episode_stem(plant_id, planner, seed)}.ply"


def _json_safe(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _json_safe(v.item())
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    return v


def write_episode_json(path: Path, rows: list[dict], summary: dict, info: list[dict], meta: dict) -> Path:
    """The episode's record; written after its PLY, so its presence marks the episode finished."""
    return write_json(path, _json_safe({"format": EPISODE_FORMAT, **meta, "summary": summary, "rows": rows,
                                        "info": info}))


def read_episode_json(path: Path) -> dict | None:
    """A finished episode's record, or None when missing, truncated or of another format."""
    try:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    if not isinstance(d, dict) or d.get("format") != EPISODE_FORMAT or not d.get("rows"):
        return None
    return d


def step_columns(rows: list[dict]) -> list[str]:
    """steps.csv header: the fixed head, every metric column (in first-seen order), the fixed tail."""
    fixed = set(STEP_HEAD) | set(STEP_TAIL) | set(DROPPED_METRICS)
    metrics: list[str] = []
    for r in rows:
        for k in r:
            if k not in fixed and k not in metrics:
                metrics.append(k)
    return [*STEP_HEAD, *metrics, *STEP_TAIL]


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    return v


def write_csv(path: Path, rows: list[dict], columns: list[str]) -> Path:
    """CSV with a header (atomically); missing entries are empty, booleans 0/1, floats at full precision."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return write_text(path, buf.getvalue())


def read_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a CSV file written by `write_csv`, as dicts of strings. A row with more or fewer fields than the
    header, or a last line without its newline (a file cut short by a kill, a full disk or a copy), is an
    InputError naming the file and the line."""
    path = Path(path)
    hint = ("the file was cut short or damaged; run the command that wrote it again with the same --out "
            "(run-nbv rebuilds its tables from episodes/)")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows = []
            for fields in reader:
                if not fields:
                    continue
                if len(fields) != len(header):
                    raise InputError(f"{path}, line {reader.line_num}: {len(fields)} fields where the header has "
                                     f"{len(header)}; {hint}")
                rows.append(dict(zip(header, fields, strict=True)))
        with open(path, "rb") as b:
            size = b.seek(0, io.SEEK_END)
            if size and (b.seek(size - 1), b.read(1))[1] != b"\n":
                raise InputError(f"{path}, line {reader.line_num}: the last line ends without a newline; {hint}")
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not a UTF-8 text file ({e.reason} at byte {e.start})") from None
    except csv.Error as e:
        raise InputError(f"{path}: not a CSV file ({e}); {hint}") from None
    return rows

"""HDF5 dataset files: schemas, an appending writer and a validating reader (data contracts: docs/architecture.md).

One file per dataset; root attributes `schema`, `schema_version`, `created_by`, `config_sha256`; one group
per split (`train`, `val`, `test`) holding equally long, chunked and compressed datasets.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sempnbv_cli import __version__
from sempnbv_cli.errors import InputError
from sempnbv_cli.io.atomic import atomic_path

SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class Schema:
    """name, version and the per-split datasets every file of this schema must hold."""

    name: str
    version: int
    required: tuple[str, ...]


COMPLETION = Schema("sempnbv.completion", 1, (
    "complete", "complete_semantic", "partial", "partial_semantic", "partial_count", "class", "species",
    "model_id", "scene", "instance", "offset"))
STEREO = Schema("sempnbv.stereo", 2, ("left", "right", "disparity", "valid", "semantic", "scene", "T_world_cam"))
SCHEMAS = {s.name: s for s in (COMPLETION, STEREO)}


def _chunks(shape: tuple[int, ...]) -> tuple[int, ...]:
    """One sample per chunk: random access to a pair reads one chunk."""
    return (1, *shape[1:])


class H5Writer:
    """Writes a dataset file atomically: rows are appended per split, the file appears on `close()`."""

    def __init__(self, path: str | Path, schema: Schema, config_sha256: str, attrs: dict | None = None):
        import h5py

        self.path = Path(path)
        self.schema = schema
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        self.f = h5py.File(self._tmp, "w")
        self.f.attrs.update(schema=schema.name, schema_version=schema.version, created_by=f"sempnbv {__version__}",
                            config_sha256=config_sha256, **(attrs or {}))
        for s in SPLITS:
            self.f.create_group(s)

    def append(self, split: str, rows: dict[str, np.ndarray]) -> None:
        """Append rows (each array's first axis = rows) to `split`; creates the datasets on first use."""
        g = self.f[split]
        n = {len(v) for v in rows.values()}
        if len(n) != 1:
            raise ValueError(f"append: arrays of different lengths {sorted(n)}")
        (k,) = n
        if k == 0:
            return
        for name, arr in rows.items():
            arr = np.asarray(arr)
            if name not in g:
                # per-sample chunks for arrays (random access to one pair), automatic ones for 1-D columns
                layout = ({"chunks": _chunks(arr.shape), "compression": "gzip", "compression_opts": 4, "shuffle": True}
                          if arr.ndim > 1 else {"chunks": True})
                g.create_dataset(name, data=arr, maxshape=(None, *arr.shape[1:]), **layout)
            else:
                d = g[name]
                d.resize(d.shape[0] + k, axis=0)
                d[-k:] = arr

    def __enter__(self) -> H5Writer:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.f.close()
        self._ctx.__exit__(exc_type, exc, tb)


def open_dataset(path: str | Path, schema: Schema | None = None):
    """Open an HDF5 dataset file read-only and validate it; InputError names what is wrong.

    With `schema=None` any known schema is accepted. Returns the open h5py.File (use it as a context)."""
    import h5py

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: dataset file not found")
    try:
        f = h5py.File(p, "r")
    except OSError as e:
        raise InputError(f"{p}: not a readable HDF5 file (corrupt or truncated?): {e}") from None
    try:
        name = f.attrs.get("schema")
        name = name.decode() if isinstance(name, bytes) else name
        expected = schema or SCHEMAS.get(name)
        if expected is None or name != expected.name:
            want = schema.name if schema else " or ".join(SCHEMAS)
            raise InputError(f"{p}: schema {name!r}, expected {want}")
        version = f.attrs.get("schema_version")
        if version != expected.version:
            raise InputError(f"{p}: {name} schema_version {version} is not supported (expected {expected.version}); "
                             "regenerate it with this version of sempnbv")
        for s in SPLITS:
            if s not in f:
                raise InputError(f"{p}: missing split group '{s}'")
            g = f[s]
            if len(g.keys()) == 0:
                continue
            missing = [k for k in expected.required if k not in g]
            if missing:
                raise InputError(f"{p}: split '{s}' lacks dataset(s) {', '.join(missing)}")
            lengths = {k: g[k].shape[0] for k in expected.required}
            if len(set(lengths.values())) != 1:
                raise InputError(f"{p}: split '{s}' datasets have different lengths {lengths}")
        return f
    except InputError:
        f.close()
        raise
    except (OSError, KeyError, RuntimeError) as e:
        f.close()
        raise InputError(f"{p}: damaged HDF5 file: {e}") from None


def split_length(f, split: str) -> int:
    """Number of rows in a split of an open dataset file (0 when empty)."""
    g = f[split]
    keys = list(g.keys())
    return int(g[keys[0]].shape[0]) if keys else 0


def decode(values: np.ndarray) -> list[str]:
    """Fixed-length byte strings from HDF5 → Python strings."""
    return [v.decode() if isinstance(v, bytes) else str(v) for v in np.asarray(values).tolist()]


def require_finite(values: np.ndarray, path: str | Path, split: str, field: str, row: int | None = None) -> None:
    """An InputError naming the file, split, field and row when the float array `values` holds NaN or inf (a
    schema-valid file can still carry them; training, evaluation and figures would fail far from the cause).
    `row`: the row `values` is; None: `values` stacks rows 0, 1, … and the first bad one is named."""
    a = np.asarray(values)
    if a.dtype.kind not in "fc" or np.isfinite(a).all():
        return
    if row is None:
        row = int(np.flatnonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1))[0])
        a = a[row]
    bad = int(a.size - np.count_nonzero(np.isfinite(a)))
    raise InputError(f"{path}: {split}/{field} row {row} holds {bad} non-finite value(s) (NaN or inf); "
                     "regenerate the dataset or drop that row")

"""The base of the torch Datasets over our HDF5 files (completion.h5, stereo.h5): one split, validated on
construction, and a file handle opened lazily once per process, so a Dataset can be handed to DataLoader
workers (h5py handles do not cross processes)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from torch.utils.data import Dataset

from sempnbv_cli.errors import InputError
from sempnbv_cli.io.hdf5 import SPLITS, require_finite


class H5SplitDataset(Dataset):
    """Rows `self.rows` of split `split` of the HDF5 file `path`; subclasses set `rows` and define
    `__getitem__`. `read_row` reads the named fields of one row and refuses non-finite floats (InputError
    naming the file, split, field and row)."""

    def __init__(self, path: str | Path, split: str):
        if split not in SPLITS:
            raise InputError(f"split {split!r}: expected one of {', '.join(SPLITS)}")
        self.path, self.split = Path(path), split
        self.rows: list[int] = []
        self.epoch = 0
        self._f = None
        self._pid = None

    def __len__(self) -> int:
        return len(self.rows)

    def set_epoch(self, epoch: int) -> None:
        """Select the random stream of training epoch `epoch`."""
        self.epoch = int(epoch)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_f"], state["_pid"] = None, None   # h5py handles do not cross processes: reopen in the worker
        return state

    def _group(self):
        if self._f is None or self._pid != os.getpid():
            import h5py

            try:
                self._f = h5py.File(self.path, "r")
            except OSError as e:
                raise InputError(f"{self.path}: not a readable HDF5 file (corrupt or truncated?): {e}") from None
            self._pid = os.getpid()
        return self._f[self.split]

    def close(self) -> None:
        """Close this process's file handle (it is reopened on the next access)."""
        if self._f is not None:
            self._f.close()
        self._f, self._pid = None, None

    def read_row(self, i: int, fields: Sequence[str]) -> dict[str, np.ndarray]:
        """The arrays of `fields` at item i (row `self.rows[i]` of the split), each checked to be finite."""
        g = self._group()
        row = self.rows[i]
        try:
            out = {k: g[k][row] for k in fields}
        except (OSError, KeyError) as e:
            raise InputError(f"{self.path}: cannot read {self.split} row {row} (damaged file?): {e}") from None
        for k, v in out.items():
            require_finite(v, self.path, self.split, k, row)
        return out

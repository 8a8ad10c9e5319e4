"""Process-pool plumbing shared by the stages that fan out over workers (datasets, NBV episodes)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

#: Native thread-pool variables that spawned workers read at start-up.
NATIVE_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_threaded_workers() -> Iterator[None]:
    """Pin OpenMP/BLAS to one thread for worker processes spawned inside the block (processes, not threads,
    share the cores), restoring the caller's environment afterwards."""
    saved = {k: os.environ.get(k) for k in NATIVE_THREAD_VARS}
    os.environ.update(dict.fromkeys(NATIVE_THREAD_VARS, "1"))
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

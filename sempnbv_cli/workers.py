"""Thread and process-pool plumbing shared by the stages: worker processes pinned to one native thread
(datasets, NBV episodes) and a scoped torch thread count (inference, evaluation)."""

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


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with `n` torch CPU threads (None: leave as is), then restore the previous count."""
    if n is None:
        yield
        return
    import torch

    old = torch.get_num_threads()
    if old != n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != old:
            torch.set_num_threads(old)

"""Thread and process-pool plumbing shared by the stages: worker processes pinned to one native thread
(datasets, NBV episodes) that exit with their parent, and a scoped torch thread count (inference,
evaluation)."""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator

#: Native thread-pool variables that spawned workers read at start-up.
NATIVE_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: How often (s) a pool worker checks that the process that started it is still alive.
PARENT_POLL_S = 0.5


def exit_with_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> None:
    """Pool-worker initializer: a daemon thread ends this worker (os._exit) once its parent `parent_pid` is
    gone (killed with -9, it cannot shut its pool down). Without it the orphans wait on their task queue
    forever, and keep the resource tracker alive with them. The parent's pid is passed in rather than read
    here, so a parent that died before the worker started is noticed too."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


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

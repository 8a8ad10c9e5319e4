"""single_threaded_workers pins the native thread pools inside the block and restores the caller's values; pool
workers exit when their parent dies."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sempnbv_cli.workers import NATIVE_THREAD_VARS, single_threaded_workers

ROOT = Path(__file__).resolve().parents[1]


def test_env_is_pinned_inside_and_restored_after(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    try:
        with single_threaded_workers():
            assert all(os.environ[k] == "1" for k in NATIVE_THREAD_VARS)
            raise RuntimeError("worker failed")
    except RuntimeError:
        pass
    assert os.environ["OMP_NUM_THREADS"] == "7"
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "MKL_NUM_THREADS" not in os.environ


def _gone(pid: int) -> bool:
    """Whether process `pid` has exited (a zombie that nobody reaps yet counts as exited)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


POOL_SCRIPT = """
import os, sys, time
from multiprocessing import resource_tracker
from sempnbv_cli.executors import ExecutorSpec, open_executor
with open_executor(ExecutorSpec(workers=2)) as pool:
    futures = [pool.submit(time.sleep, 0.2) for _ in range(2)]
    for f in futures:
        f.result()
    print(*pool._processes, resource_tracker._resource_tracker._pid, flush=True)
    time.sleep(600)
"""


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
def test_pool_workers_and_the_resource_tracker_exit_when_the_parent_is_killed(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    parent = subprocess.Popen([sys.executable, "-c", POOL_SCRIPT], stdout=subprocess.PIPE, text=True, env=env,
                              cwd=tmp_path)
    try:
        pids = [int(p) for p in parent.stdout.readline().split()]
        assert len(pids) == 3 and not any(_gone(p) for p in pids)
        parent.kill()                               # SIGKILL: the pool gets no chance to shut down
        parent.wait()
        deadline = time.monotonic() + 60            # a bound on the wait, not a claim on speed
        while not all(_gone(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = [p for p in pids if not _gone(p)]
        for p in left:
            os.kill(p, signal.SIGKILL)
        assert not left, f"orphans still running: {left}"
    finally:
        parent.kill()

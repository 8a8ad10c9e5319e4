"""single_threaded_workers pins the native thread pools inside the block and restores the caller's values."""

import os

from sempnbv_cli.workers import NATIVE_THREAD_VARS, single_threaded_workers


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

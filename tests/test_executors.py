"""The executor layer: spec validation, the retry wrapper, and run_units' reporting of units that keep failing
(in this process and in a local process pool)."""

import operator
import os
import socket
import sys

import pytest

from sempnbv_cli.errors import InputError, SempnbvError
from sempnbv_cli.executors import ExecutorSpec, Retrying, Unit, UnitsFailed, open_executor, run_units


class FailsFirst:
    """Raises OSError on its first `n` calls, then returns its argument doubled."""

    def __init__(self, n: int) -> None:
        self.n, self.calls = n, 0

    def __call__(self, x):
        self.calls += 1
        if self.calls <= self.n:
            raise OSError(f"flaky share, call {self.calls}")
        return 2 * x


def test_retrying_reruns_a_failing_call_until_it_succeeds():
    fn = FailsFirst(2)
    out = Retrying(fn, retries=2)(21)
    assert (out.value, out.failed, out.attempts, fn.calls) == (42, False, 3, 3)
    assert out.errors == ("OSError: flaky share, call 1", "OSError: flaky share, call 2")


def test_retrying_gives_up_after_its_retries_and_keeps_the_last_traceback():
    fn = FailsFirst(5)
    out = Retrying(fn, retries=2)(1)
    assert out.failed and out.value is None and fn.calls == 3 and out.attempts == 3
    assert out.errors[-1] == "OSError: flaky share, call 3" and "flaky share, call 3" in out.traceback


def test_user_errors_are_not_retried_and_interrupts_propagate():
    calls = []

    def bad_input():
        calls.append(1)
        raise InputError("scene.json: no pots")

    out = Retrying(bad_input, retries=3)()
    assert out.failed and calls == [1] and out.errors == ("scene.json: no pots",)

    def interrupted():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Retrying(interrupted, retries=3)()


def test_exhausted_retries_name_every_failed_unit_after_the_others_ran():
    lines, done = [], []
    flaky = FailsFirst(1)
    units = [Unit("a", flaky, (1,)),
             Unit("b", FailsFirst(10), (2,), then=(Unit("b-next", operator.neg, (3,)),)),
             Unit("c", operator.truediv, (1, 0)),
             Unit("d", operator.neg, (4,))]
    with pytest.raises(UnitsFailed) as e:
        run_units(units, ExecutorSpec(retries=1), lambda u, v: done.append((u.name, v)), log=lines.append)
    assert done == [("a", 2), ("d", -4)]               # units after the failed ones still ran
    err = e.value
    assert isinstance(err, SempnbvError) and list(err.failures) == ["b", "c"] and err.not_run == {"b-next": "b"}
    msg = str(err)
    assert msg.startswith("2 of 5 units failed: b (OSError: flaky share, call 2; 2 attempts); "
                          "c (ZeroDivisionError: division by zero; 2 attempts)")
    assert "not run, as they wait on a failed unit: b-next" in msg and "re-run" in msg
    assert any("ZeroDivisionError" in n for n in err.__notes__)
    assert lines[0] == "unit a: attempt 1 of 2 failed: OSError: flaky share, call 1; retrying"
    assert "unit c: failed after 2 attempts: ZeroDivisionError: division by zero" in lines


def test_follow_up_units_run_after_their_parent_and_the_report_lists_retries():
    order = []
    units = [Unit("first", FailsFirst(1), (1,), then=(Unit("second", operator.neg, (5,)),)),
             Unit("other", operator.neg, (7,))]
    report = run_units(units, ExecutorSpec(retries=2), lambda u, v: order.append(u.name), log=lambda _: None)
    assert order == ["first", "second", "other"] and report.finished == 3
    assert report.retried == {"first": ("OSError: flaky share, call 1",)}


def test_a_process_pool_reports_failures_from_its_workers():
    done = {}
    units = [Unit(f"div {a}/{b}", operator.truediv, (a, b)) for a, b in ((6, 3), (1, 0), (9, 3))]
    with pytest.raises(UnitsFailed, match=r"1 of 3 units failed: div 1/0 \(ZeroDivisionError"):
        run_units(units, ExecutorSpec("local", workers=2, retries=0), lambda u, v: done.update({u.name: v}),
                  log=lambda _: None)
    assert done == {"div 6/3": 2.0, "div 9/3": 3.0}


def test_a_worker_that_dies_is_reported_and_its_follow_ups_are_not_run():
    units = [Unit("dies", os._exit, (3,), then=(Unit("after", operator.neg, (1,)),))]
    with pytest.raises(UnitsFailed) as e:
        run_units(units, ExecutorSpec("local", workers=2, retries=2), log=lambda _: None)
    assert list(e.value.failures) == ["dies"] and e.value.not_run == {"after": "dies"}
    assert "BrokenProcessPool" in str(e.value) and "1 attempt)" in str(e.value)


def test_bad_specs_are_input_errors():
    cases = [(dict(kind="slurm"), "executor 'slurm': expected local or dask"),
             (dict(kind="local", address="tcp://127.0.0.1:8786"), "needs the dask executor"),
             (dict(kind="dask", address="tcp://host"), "expected tcp://HOST:PORT"),
             (dict(kind="dask", address="http://host:8786"), "expected tcp://HOST:PORT"),
             (dict(kind="dask", address="host:70000"), "expected tcp://HOST:PORT"),
             (dict(workers=0), "workers 0"),
             (dict(retries=-1), "retries -1")]
    for kw, message in cases:
        with pytest.raises(InputError, match=message):
            ExecutorSpec(**kw)
    assert ExecutorSpec("dask", "10.0.0.2:8786").address == "tcp://10.0.0.2:8786"
    assert ExecutorSpec("dask", "tcp://[::1]:8786").address == "tcp://[::1]:8786"
    assert ExecutorSpec("local", workers=1).in_process(5) and not ExecutorSpec("dask").in_process(1)


def test_an_unreachable_scheduler_is_an_input_error_naming_it():
    pytest.importorskip("distributed")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]          # nothing listens there once the socket is closed
    spec = ExecutorSpec("dask", f"127.0.0.1:{port}", connect_timeout_s=0.5)
    with pytest.raises(InputError, match=f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}"):
        with open_executor(spec):
            pass


def test_dask_missing_is_an_input_error_saying_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)     # `import distributed` raises ImportError
    with pytest.raises(InputError, match=r"pip install -e '\.\[dask\]'"):
        with open_executor(ExecutorSpec("dask")):
            pass

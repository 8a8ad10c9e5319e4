"""Where a stage's independent units run: in this process, in a local process pool, or on a Dask cluster.

One retry policy holds for all three: a unit that raises is re-run up to `retries` times, each failed attempt is
logged with the unit's name and error, and units that still fail make the stage raise `UnitsFailed` naming every
one of them once the other units have finished (their files are kept, so a re-run resumes). Units write their
own outputs (atomically, to storage the workers share) and return small values; the caller only merges.

Dask is imported only for `kind="dask"`: `distributed.Client(address)` for an existing scheduler, otherwise a
`LocalCluster` of `workers` single-threaded processes; both are driven through `client.get_executor()`, a
concurrent.futures.Executor, so the same code drives a process pool and a cluster.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

from sempnbv_cli.errors import InputError, SempnbvError
from sempnbv_cli.workers import exit_with_parent, single_threaded_workers

#: The executor kinds.
EXECUTORS = ("local", "dask")
#: A scheduler address: tcp:// or tls://, a host name, IPv4 or [IPv6] address, and a port.
_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def _one_line(e: BaseException) -> str:
    """'Type: message' on one line (user errors keep their own message only)."""
    text = " ".join(str(e).split()) or repr(e)
    return text if isinstance(e, SempnbvError) else f"{type(e).__name__}: {text}"


@dataclass(frozen=True)
class ExecutorSpec:
    """How to run a stage's units. kind: local (a spawn process pool of `workers`; in this process when
    workers ≤ 1) or dask (the scheduler at `address` tcp://HOST:PORT, or a local cluster of `workers`
    processes when none is given). retries: re-runs of a failing unit. Bad values raise InputError."""

    kind: str = "local"
    address: str | None = None
    workers: int = 1
    retries: int = 2
    connect_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise InputError(f"executor {self.kind!r}: expected {' or '.join(EXECUTORS)}")
        if self.address is not None:
            if self.kind != "dask":
                raise InputError(f"address {self.address!r} needs the dask executor (--executor dask)")
            addr = self.address if "://" in self.address else f"tcp://{self.address}"
            m = _ADDRESS.match(addr)
            if m is None or not 0 < int(m.group(3)) < 65536:
                raise InputError(f"address {self.address!r}: expected tcp://HOST:PORT of a Dask scheduler")
            object.__setattr__(self, "address", addr)
        if self.workers < 1:
            raise InputError(f"workers {self.workers}: expected at least 1")
        if self.retries < 0:
            raise InputError(f"retries {self.retries}: expected 0 or more")
        if self.connect_timeout_s <= 0:
            raise InputError(f"connect timeout {self.connect_timeout_s} s: expected more than 0")

    def in_process(self, n_units: int) -> bool:
        """Whether `n_units` units run one after the other in this process (local with one worker or unit)."""
        return self.kind == "local" and (self.workers <= 1 or n_units <= 1)

    def describe(self) -> dict[str, Any]:
        """The manifest entry: kind, address (dask), workers (none for an existing cluster: it has its own)."""
        d: dict[str, Any] = {"kind": self.kind, "retries": self.retries}
        if self.address is not None:
            d["address"] = self.address
        else:
            d["workers"] = self.workers
        return d

    def label(self) -> str:
        """Short text for progress bars, e.g. '4 workers' or 'dask tcp://10.0.0.2:8786'."""
        if self.address is not None:
            return f"dask {self.address}"
        return f"{'dask, ' if self.kind == 'dask' else ''}{self.workers} worker{'s' if self.workers != 1 else ''}"


@contextlib.contextmanager
def open_executor(spec: ExecutorSpec) -> Iterator[Executor]:
    """A concurrent.futures.Executor for `spec`; on an error or interrupt the units not yet started are
    cancelled. Local: spawn processes pinned to one native thread, which exit when this process dies. Dask: an
    InputError when dask is not installed or the scheduler at `spec.address` does not answer within
    `spec.connect_timeout_s`."""
    if spec.kind == "local":
        # one BLAS/Embree thread per worker: processes, not threads, share the cores; a worker whose parent
        # dies (kill -9) exits instead of waiting for work forever
        with single_threaded_workers(), ProcessPoolExecutor(
                max_workers=spec.workers, mp_context=get_context("spawn"), initializer=exit_with_parent,
                initargs=(os.getpid(),)) as pool:
            try:
                yield pool
            except BaseException:
                pool.shutdown(wait=True, cancel_futures=True)
                raise
        return
    with _dask_client(spec) as client:
        executor = client.get_executor(pure=False)     # pure=False: a retried or repeated unit runs again
        try:
            yield executor
        except BaseException:
            executor.shutdown(wait=False)               # cancels what has not finished
            raise
        executor.shutdown(wait=True)


@contextlib.contextmanager
def _dask_client(spec: ExecutorSpec) -> Iterator[Any]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("--executor dask needs dask.distributed; install it with: pip install -e '.[dask]'"
                         ) from None
    if spec.address is not None:
        try:
            client = Client(spec.address, timeout=spec.connect_timeout_s)
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(f"cannot reach the Dask scheduler at {spec.address} ({_one_line(e)}); start one "
                             "(`dask scheduler`, `dask worker ADDRESS`) or fix --address") from None
        with client:
            yield client
        return
    with single_threaded_workers(), LocalCluster(n_workers=spec.workers, threads_per_worker=1, processes=True,
                                                 host="127.0.0.1", dashboard_address=None) as cluster, \
            Client(cluster) as client:
        yield client


@dataclass(frozen=True)
class Outcome:
    """What a unit's attempts gave: its return value, one line per failed attempt, and whether it failed in
    the end (then `traceback` is the last error's)."""

    value: Any
    errors: tuple[str, ...]
    failed: bool
    traceback: str = ""

    @property
    def attempts(self) -> int:
        return len(self.errors) + (0 if self.failed else 1)


class Retrying:
    """Picklable callable: fn(*args), re-run up to `retries` times while it raises an Exception; returns an
    Outcome instead of raising, so an error reaches the caller as text even when it does not pickle. A user
    error (SempnbvError: bad input) is not retried, as every attempt would give it again; interrupts
    (KeyboardInterrupt, SystemExit) propagate at once."""

    def __init__(self, fn: Callable[..., Any], retries: int) -> None:
        self.fn = fn
        self.retries = retries

    def __call__(self, *args: Any) -> Outcome:
        errors: list[str] = []
        tb = ""
        for _ in range(self.retries + 1):
            try:
                return Outcome(self.fn(*args), tuple(errors), False)
            except Exception as e:
                errors.append(_one_line(e))
                tb = traceback.format_exc()
                if isinstance(e, SempnbvError):
                    break
        return Outcome(None, tuple(errors), True, tb)


@dataclass(frozen=True, eq=False)
class Unit:
    """One independent piece of a stage: fn(*args) (picklable, paths absolute: it may run on another machine);
    `then`: units that need this one finished first (submitted when it succeeds)."""

    name: str
    fn: Callable[..., Any]
    args: tuple = ()
    then: tuple[Unit, ...] = ()


@dataclass
class UnitsReport:
    """What run_units did: units finished, and the failed attempts of units that succeeded on a retry."""

    finished: int = 0
    retried: dict[str, tuple[str, ...]] = field(default_factory=dict)


class UnitsFailed(SempnbvError):
    """Units that still failed after their retries (`failures`: name → Outcome) and units that could not run
    because one they wait on failed (`not_run`: name → that unit's name)."""

    def __init__(self, failures: dict[str, Outcome], not_run: dict[str, str], total: int) -> None:
        self.failures, self.not_run, self.total = failures, not_run, total
        parts = [f"{name} ({out.errors[-1]}; {out.attempts} attempt{'s' if out.attempts != 1 else ''})"
                 for name, out in failures.items()]
        msg = f"{len(failures)} of {total} units failed: {'; '.join(parts)}"
        if not_run:
            msg += f"; not run, as they wait on a failed unit: {', '.join(not_run)}"
        super().__init__(msg + ". Finished units are kept: re-run the same command to resume")
        for name, out in failures.items():
            self.add_note(f"--- {name}, last attempt ---\n{out.traceback.rstrip()}")


def _lost(e: Exception) -> Outcome:
    """The outcome of a unit that the executor could not run or lost (no attempt of it returned)."""
    return Outcome(None, (_one_line(e),), True, "".join(traceback.format_exception(e)))


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _count(units: Sequence[Unit]) -> int:
    return sum(1 + _count(u.then) for u in units)


def _descendants(u: Unit) -> Iterator[Unit]:
    for t in u.then:
        yield t
        yield from _descendants(t)


def run_units(units: Sequence[Unit], spec: ExecutorSpec, on_done: Callable[[Unit, Any], None] | None = None,
              log: Callable[[str], None] | None = None) -> UnitsReport:
    """Run `units` (and their follow-ups) on `spec`'s executor, calling on_done(unit, value) in this process
    as each one finishes (an exception there stops the run and cancels what has not started). Every failed
    attempt is logged (default: one line on stderr); units that failed after their retries raise UnitsFailed
    after all the others have finished."""
    log = log or _stderr
    report = UnitsReport()
    if not units:
        return report
    failures: dict[str, Outcome] = {}
    not_run: dict[str, str] = {}
    total = _count(units)

    def settle(u: Unit, out: Outcome) -> bool:
        tries = spec.retries + 1
        for k, err in enumerate(out.errors[:-1] if out.failed else out.errors):
            log(f"unit {u.name}: attempt {k + 1} of {tries} failed: {err}; retrying")
        if out.failed:
            log(f"unit {u.name}: failed after {out.attempts} attempt{'s' if out.attempts != 1 else ''}: "
                f"{out.errors[-1]}")
            failures[u.name] = out
            for d in _descendants(u):
                not_run[d.name] = u.name
            return False
        if out.errors:
            report.retried[u.name] = out.errors
        report.finished += 1
        if on_done is not None:
            on_done(u, out.value)
        return True

    if spec.in_process(total):
        queue = list(units)
        while queue:
            u = queue.pop(0)
            if settle(u, Retrying(u.fn, spec.retries)(*u.args)):
                queue[:0] = u.then
    else:
        with open_executor(spec) as pool:
            pending: dict[Future, Unit] = {}

            def submit(u: Unit) -> None:
                try:
                    pending[pool.submit(Retrying(u.fn, spec.retries), *u.args)] = u
                except Exception as e:      # the executor cannot take it: a broken process pool, a lost cluster …
                    settle(u, _lost(e))

            for u in units:
                submit(u)
            while pending:
                done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                for fut in done:
                    u = pending.pop(fut)
                    try:
                        out = fut.result()
                    except Exception as e:      # the executor lost the unit: a worker died, it did not pickle …
                        out = _lost(e)
                    if settle(u, out):
                        for t in u.then:
                            submit(t)
    if failures:
        raise UnitsFailed(failures, not_run, total)
    return report

"""Running a study's tasks: a local process pool or a Dask distributed cluster, the same rows
either way.

A study (the mismatch study, the workspace study) is a list of tasks, each with an ``index``,
and a module-level function ``fn(task, shared) -> rows`` that runs one (``shared``: what every
task needs, sent to each worker once). :func:`execute` yields each task's rows as it finishes;
the caller appends them to its table (:mod:`flexsim.experiments.study_table`) and sorts it at
the end, so the finished table does not depend on the order or on the executor.

A local worker that dies (killed, out of memory) fails the tasks it held, each recorded with
why (``failed(task, why)``), and the pool is started again for the rest; on Dask a lost worker
fails its task the same way. Pool workers ignore Ctrl-C: the parent handles it in one line,
drops the queued tasks and ends the workers at once; they die with the parent on Linux.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from typing import Any, Protocol

from flexsim.infra.errors import InputError
from flexsim.infra.exports import require

__all__ = ["CONNECT_TIMEOUT_S", "Task", "check_connect_timeout", "check_scheduler", "execute"]

Rows = list[dict[str, Any]]


class Task(Protocol):
    @property
    def index(self) -> int: ...


#: in a pool worker process only: the queue it reports each task it starts on (set by
#: _worker_init), so the parent knows which tasks a dead worker held
_STARTED: Any = None


def _worker_init(started: Any, parent: int) -> None:
    """In each pool worker: Ctrl-C is the parent's to handle (one line, not a traceback per
    worker), on Linux the worker dies with the parent (no orphans after a SIGKILL), and it
    reports the tasks it starts on ``started``."""
    import sys

    global _STARTED
    _STARTED = started
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        except OSError:
            pass
    if os.getppid() != parent:  # the parent died while this worker was starting
        os._exit(1)


def _run_reported(fn: Callable[[Any, Any], Rows], task: Task, shared: Any) -> Rows:
    if _STARTED is not None:
        _STARTED.put(task.index)
    return fn(task, shared)


def _pool(workers: int) -> tuple[cf.ProcessPoolExecutor, Any]:
    """A pool of ``workers`` processes and the queue its workers report started tasks on."""
    # spawn, not fork: the parent holds CasADi / MuJoCo / BLAS state that fork would copy
    ctx = multiprocessing.get_context("spawn")
    started = ctx.SimpleQueue()
    ex = cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_worker_init,
        initargs=(started, os.getpid()),
    )
    return ex, started


@contextmanager
def _stopped_on_interrupt(ex: cf.ProcessPoolExecutor) -> Iterator[None]:
    """``with ex:`` that, on Ctrl-C, SIGTERM or a consumer that stops early, drops the queued
    tasks and ends the workers at once: the executor's own exit would wait for every queued
    task, so the whole study would run before the interrupt took effect (and its rows, which
    reach the table only through this process, would be lost)."""
    try:
        yield
    except BaseException:
        # the executor has no public way to end a running task (its workers ignore SIGINT),
        # and shutdown() forgets its processes, so they are ended first
        for pid in list(getattr(ex, "_processes", None) or {}):
            with suppress(OSError):
                os.kill(pid, signal.SIGTERM)
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        ex.shutdown(wait=True)


#: how long a study waits for its Dask scheduler to answer [s] (``--connect-timeout``)
CONNECT_TIMEOUT_S = 10.0


def check_scheduler(address: str, security: Any, say: Callable[[str], None]) -> None:
    """Check a scheduler address before any work: ``tcp://host:port`` or ``tls://host:port``
    with a port in 1-65535, ``tls://`` with ``security``; warn about every plain ``tcp://``
    scheduler: whoever reaches its port runs code on every worker (and in this process's
    results), and where it listens cannot be told from the address (a scheduler reached as
    127.0.0.1 but started the default way listens on every interface)."""
    import urllib.parse

    u = urllib.parse.urlparse(address)
    if u.scheme not in ("tcp", "tls"):
        raise InputError(
            f"scheduler address {address!r} must be tcp://host:port or tls://host:port"
        )
    try:
        port = u.port
    except ValueError:
        port = -1
    if not u.hostname or port is None or not 0 < port < 65536:
        raise InputError(
            f"scheduler address {address!r} must be {u.scheme}://host:port with a "
            "host and a port in 1-65535"
        )
    if u.scheme == "tls" and security is None:
        raise InputError(
            f"a tls:// scheduler needs --tls-ca-file, --tls-cert and --tls-key ({address})"
        )
    if u.scheme == "tcp":
        say(
            f"warning: the scheduler {address} is plain tcp://: anyone who can reach its port "
            "(on every interface it listens on, which the address does not tell) can run code "
            "on its workers; use tls:// with certificates (--tls-ca-file, --tls-cert, --tls-key)"
        )


def check_connect_timeout(seconds: float) -> float:
    """``seconds`` if it is a finite time > 0, else ValueError naming it."""
    if not (math.isfinite(seconds) and seconds > 0):
        raise InputError(f"--connect-timeout must be a time > 0 s, got {seconds}")
    return seconds


def execute(
    tasks: Sequence[Task],
    fn: Callable[[Any, Any], Rows],
    shared: Any,
    failed: Callable[[Any, str], Rows],
    *,
    workers: int,
    scheduler: str | None = None,
    security: Any = None,
    connect_timeout: float = CONNECT_TIMEOUT_S,
) -> Iterator[Rows]:
    """Yield each task's rows as it finishes (module doc). ``fn`` and ``failed`` must be
    module-level functions (they are sent to the workers by name). A scheduler that does not
    answer within ``connect_timeout`` seconds is an OSError naming it."""
    if scheduler is not None:
        distributed = require("distributed", "dask", "a Dask cluster (--scheduler)")
        Client, as_completed = distributed.Client, distributed.as_completed
        try:
            client = Client(scheduler, security=security, timeout=connect_timeout)
        except (OSError, TimeoutError) as e:
            raise OSError(
                f"no Dask scheduler answered at {scheduler} within "
                f"{connect_timeout:g} s ({type(e).__name__}: {e})"
            ) from None
        with client:
            scattered = client.scatter(shared, broadcast=True)
            futures = {client.submit(fn, t, scattered, pure=False): t for t in tasks}
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except Exception as e:  # a lost worker: the task fails, the study goes on
                    yield failed(futures[fut], f"worker failed: {type(e).__name__}: {e}")
        return
    if workers <= 1:
        for t in tasks:
            yield fn(t, shared)
        return
    pending = {t.index: t for t in tasks}
    while pending:
        ex, started = _pool(workers)
        with _stopped_on_interrupt(ex):
            futs = {ex.submit(_run_reported, fn, t, shared): t for t in pending.values()}
            broken = False
            for f in cf.as_completed(futs):
                try:
                    rows = f.result()
                except cf.process.BrokenProcessPool:
                    broken = True
                    continue
                del pending[futs[f].index]
                yield rows
        if broken:
            # the pool is gone with every task it had started: each of those runs again alone,
            # so a task that kills its worker again is the one recorded as failed
            held = set()
            while not started.empty():
                held.add(started.get())
            for i in sorted(held & set(pending)) or sorted(pending)[:1]:
                yield _run_alone(pending.pop(i), fn, shared, failed)


def _run_alone(
    task: Task, fn: Callable[[Any, Any], Rows], shared: Any, failed: Callable[[Any, str], Rows]
) -> Rows:
    """One task in a pool of its own: its rows, or failed rows if its worker dies."""
    ex, _ = _pool(1)
    with _stopped_on_interrupt(ex):
        fut = ex.submit(_run_reported, fn, task, shared)
        try:
            return fut.result()
        except cf.process.BrokenProcessPool:
            return failed(task, "worker died (killed or out of memory) while running this task")

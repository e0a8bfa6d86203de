"""What the command line shows while it works: messages, step bars with an ETA, compile notices.

One :class:`Reporter` per command, on stderr (stdout carries the result). On a terminal a
counted job (:func:`flexsim.infra.progress.steps`) is a rich progress bar with the current message
and the time left; elsewhere (a log file, CI) each step is one line with elapsed time and ETA.
``-q`` shows nothing but errors, ``-v`` every message and the library's log.

The compiled-code cache (:mod:`flexsim.codegen.library`) logs a compile with ``extra={"eta_s": ...,
"job": name}`` and its end with ``extra={"job_done": name}``; the reporter turns the pair into
a bar of the estimated time (a line off a terminal), and shows the one-line notice of a
background compile.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from flexsim.infra.progress import Advance

__all__ = ["Reporter"]


class Reporter(logging.Handler):
    """A :class:`flexsim.infra.progress.StepProgress` and a logging handler for the flexsim loggers.

    Args:
        verbosity: -1 quiet, 0 default, 1 verbose.
        interactive: draw bars (default: whether stderr is a terminal).
    """

    def __init__(self, verbosity: int = 0, *, interactive: bool | None = None) -> None:
        super().__init__(level=logging.INFO)
        self.verbosity = verbosity
        self.interactive = sys.stderr.isatty() if interactive is None else interactive
        self._bar: Any = None  # rich.progress.Progress while a bar is shown
        self._tasks: list[Any] = []
        self._jobs: dict[str, tuple[Any, threading.Event, Any]] = {}
        self._starts: dict[Any, float] = {}
        self._lock = threading.Lock()

    # -- messages -------------------------------------------------------------------------
    def __call__(self, message: str) -> None:
        if self.verbosity < 0:
            return
        if self._bar is not None and self._tasks:
            self._bar.update(self._tasks[-1], status=message.strip())
            if self.verbosity > 0:
                self._bar.console.print(message, highlight=False)
            return
        print(message, file=sys.stderr, flush=True)

    def warn(self, message: str) -> None:
        """A warning: shown unless quiet."""
        if self.verbosity >= 0:
            self._line(f"warning: {message}")

    def _line(self, text: str) -> None:
        if self._bar is not None:
            self._bar.console.print(text, highlight=False)
        else:
            print(text, file=sys.stderr, flush=True)

    # -- counted steps ----------------------------------------------------------------------
    @contextmanager
    def steps(self, label: str, total: int) -> Iterator[Advance]:
        if self.verbosity < 0:
            yield lambda message: None
            return
        if not self.interactive:
            yield self._plain_steps(label, total)
            return
        with self._live():
            task = self._bar.add_task(label, total=total, status="")
            self._starts[task] = time.monotonic()
            self._tasks.append(task)
            try:
                yield lambda message: self._bar.update(task, advance=1, status=message)
            finally:
                self._tasks.remove(task)
                self._bar.remove_task(task)
                self._line(f"{label}: done in {_clock(time.monotonic() - self._start(task))}")

    def _start(self, task: Any) -> float:
        return float(self._starts.pop(task, time.monotonic()))

    def _plain_steps(self, label: str, total: int) -> Advance:
        t0, count = time.monotonic(), 0

        def advance(message: str) -> None:
            nonlocal count
            count += 1
            elapsed = time.monotonic() - t0
            eta = elapsed / count * (total - count)
            left = f", about {_clock(eta)} left" if count < total else ""
            self._line(f"[{count}/{total}] {label}: {message} ({_clock(elapsed)}{left})")

        return advance

    @contextmanager
    def _live(self) -> Iterator[None]:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        outer = self._bar is None
        if outer:
            self._bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("eta"),
                TimeRemainingColumn(),
                TextColumn("{task.fields[status]}", style="dim"),
                console=Console(stderr=True),
                transient=True,
            )
            self._bar.start()
        try:
            yield
        finally:
            if outer:
                self._bar.stop()
                self._bar = None

    # -- the library's log ------------------------------------------------------------------
    def emit(self, record: logging.LogRecord) -> None:
        job_done = getattr(record, "job_done", None)
        if job_done is not None:
            self._end_job(str(job_done))
            return
        notice = getattr(record, "notice", False) or hasattr(record, "eta_s")
        if record.levelno < logging.WARNING and not notice and self.verbosity < 1:
            return
        if self.verbosity < 0 and record.levelno < logging.ERROR:
            return
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            text = f"{record.levelname.lower()}: {text}"
        eta = getattr(record, "eta_s", None)
        if eta is not None and self.interactive and self.verbosity >= 0:
            self._start_job(str(getattr(record, "job", text)), text, float(eta))
            return
        if eta is not None:
            text += f" (about {_clock(float(eta))})"
        self._line(text)

    def _start_job(self, job: str, text: str, eta: float) -> None:
        """A bar over the estimated time, moved by a timer thread until the job ends."""
        cm = self._live()
        cm.__enter__()
        task = self._bar.add_task(text, total=max(eta, 1e-3), status="")
        self._starts[task] = time.monotonic()
        stop = threading.Event()

        def tick() -> None:
            while not stop.wait(0.25):
                done = time.monotonic() - self._starts.get(task, time.monotonic())
                self._bar.update(task, completed=min(done, 0.99 * eta))

        threading.Thread(target=tick, daemon=True).start()
        with self._lock:
            self._jobs[job] = (task, stop, cm)

    def _end_job(self, job: str) -> None:
        with self._lock:
            entry = self._jobs.pop(job, None)
        if entry is None:
            return
        task, stop, cm = entry
        stop.set()
        took = time.monotonic() - self._start(task)
        self._bar.remove_task(task)
        self._line(f"compiled {job} in {_clock(took)}")
        cm.__exit__(None, None, None)


def _clock(seconds: float) -> str:
    s = round(max(seconds, 0.0))
    return f"{s // 60} min {s % 60:02d} s" if s >= 60 else f"{s} s"

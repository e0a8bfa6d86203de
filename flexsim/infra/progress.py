"""Progress of long jobs, for any front end: messages, and counted steps with an end in sight.

A job takes ``progress``, a callable of one message (``print`` will do). A job made of a known
number of steps (the experiments of ``reproduce``, the points of ``pareto``, the runs of a
study) announces them with :func:`steps`; a front end that can draw a bar (the command line's,
:mod:`flexsim.cli.report`) gives its ``progress`` a ``steps`` method, any other callable gets
one line per step, ``[k/n] label: message``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from typing import Protocol, runtime_checkable

__all__ = ["Advance", "Progress", "StepProgress", "steps"]

#: a message sink
Progress = Callable[[str], None]
#: marks one step done, with what it was
Advance = Callable[[str], None]


@runtime_checkable
class StepProgress(Protocol):
    """A progress sink that shows counted steps itself (a bar with an ETA)."""

    def __call__(self, message: str) -> None: ...

    def steps(self, label: str, total: int) -> AbstractContextManager[Advance]: ...


@contextmanager
def steps(progress: Progress | None, label: str, total: int) -> Iterator[Advance]:
    """``with steps(progress, "reproduce", n) as done: ... done("fig07")`` after each of the n
    steps. Without a sink nothing is shown; a plain callable gets ``[k/n] label: message``."""
    if progress is None:
        yield lambda message: None
        return
    if isinstance(progress, StepProgress):
        with progress.steps(label, total) as advance:
            yield advance
        return
    count = 0

    def line(message: str) -> None:
        nonlocal count
        count += 1
        progress(f"[{count}/{total}] {label}: {message}")

    yield line

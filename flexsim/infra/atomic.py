"""Atomic file writes: write to a temporary file in the target folder, then rename; and the one
conversion of results to JSON types.

An interrupted run leaves either the old file or the new one, never half of one. A command that
writes many files into one folder keeps a :class:`WriteJournal` of them (:func:`journal`), so a
write that fails half-way can remove what the command wrote.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from flexsim.infra.errors import InputError

__all__ = [
    "WriteJournal",
    "atomic_save_npz",
    "atomic_write",
    "atomic_write_text",
    "clean_stale",
    "journal",
    "jsonable",
    "note_written",
    "pid_alive",
    "temp_prefix",
    "undone_on_write_failure",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> Path:
    """Call ``write(f)`` on a temporary binary file beside ``path``, flush it to the disk, then
    rename it to ``path`` (a power loss leaves the old file or the new one, never an empty one).

    The temporary file is ``.<name>.flexsim-<pid>-<random>.tmp`` (:func:`temp_prefix`):
    :func:`clean_stale` removes the ones a killed process left behind."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=temp_prefix(p.name), suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; results are for sharing
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
        note_written(p)
        _fsync_dir(p.parent)
    except OSError as e:  # a full disk, a read-only folder: say which file
        Path(tmp).unlink(missing_ok=True)
        raise OSError(e.errno, f"cannot write {p}: {e.strerror or e}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


@dataclass
class WriteJournal:
    """The files a command wrote below ``root``, in the order written (each once)."""

    root: Path
    paths: list[Path] = field(default_factory=list)

    def note(self, path: Path) -> None:
        p = Path(os.path.abspath(path))
        if p.is_relative_to(self.root) and p not in self.paths:
            self.paths.append(p)

    def remove(self) -> list[Path]:
        """Remove every file written (those still there); returns them."""
        gone = [p for p in self.paths if p.is_file()]
        for p in gone:
            p.unlink(missing_ok=True)
        return gone


#: the journals open in this context (innermost last): the writers are many leaf functions
#: (figures, recordings, tables, run logs), and a context keeps a folder argument out of each
_JOURNALS: ContextVar[tuple[WriteJournal, ...]] = ContextVar("flexsim_journals", default=())


@contextmanager
def journal(root: str | os.PathLike[str]) -> Iterator[WriteJournal]:
    """Within the block, every file this process writes below ``root`` through
    :func:`atomic_write` or a recording (:func:`note_written`) is noted in the journal yielded.
    Files written in other processes (a worker pool's) are not."""
    j = WriteJournal(Path(os.path.abspath(root)))
    token = _JOURNALS.set((*_JOURNALS.get(), j))
    try:
        yield j
    finally:
        _JOURNALS.reset(token)


@contextmanager
def undone_on_write_failure(
    root: str | os.PathLike[str],
    *,
    also: tuple[Path, ...] = (),
    say: Callable[[str], object] = lambda _: None,
) -> Iterator[WriteJournal]:
    """A :func:`journal` of ``root`` whose files are removed, with ``also`` (a summary that
    would describe them), when the block ends in an :class:`OSError` (a full disk); the error
    goes on. Other exceptions (Ctrl-C) leave the files, each of them whole."""
    with journal(root) as written:
        try:
            yield written
        except OSError:
            gone = written.remove()
            for f in also:
                f.unlink(missing_ok=True)
            say(f"removed the {len(gone)} files this run had written in {root}")
            raise


def note_written(path: str | os.PathLike[str]) -> None:
    """Note ``path`` (just written) in every open :func:`journal` it lies below."""
    for j in _JOURNALS.get():
        j.note(Path(path))


def _fsync_dir(folder: Path) -> None:
    """Make a rename durable (best effort: not every file system opens a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


#: the names of the temporary files and folders this package writes (:func:`temp_prefix`, then
#: tempfile's random letters or none, then one of these suffixes); nothing else is ever removed
_TEMP = re.compile(r"^\..+\.flexsim-(\d+)-[a-z0-9_]*\.(?:tmp|part|build)$")


def temp_prefix(name: str) -> str:
    """The start of the name of a temporary file (or folder) this process writes for ``name``:
    hidden, with a marker and this process's id, so :func:`clean_stale` can tell it from any
    file of the user's (a ``thesis.2024.part`` is not one) and from a running process's."""
    return f".{name}.flexsim-{os.getpid()}-"


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by another user
        return True
    return True


def clean_stale(folder: str | os.PathLike[str]) -> list[Path]:
    """Remove, below ``folder``, the temporary files (and compile folders) of flexsim processes
    that no longer run (killed mid-write); returns what was removed. Those of running processes
    are kept."""
    removed: list[Path] = []
    root = Path(folder)
    if not root.is_dir():
        return removed
    for f in list(root.rglob(".*.flexsim-*")):
        m = _TEMP.match(f.name)
        if m is None or not f.exists():
            continue
        pid = int(m.group(1))
        if pid == os.getpid() or pid_alive(pid):
            continue
        if f.is_dir():  # a compile's build folder
            shutil.rmtree(f, ignore_errors=True)
        else:
            f.unlink(missing_ok=True)
        removed.append(f)
    return removed


def atomic_save_npz(path: str | os.PathLike[str], arrays: dict[str, Any]) -> Path:
    """Save ``arrays`` to ``path`` (.npz) through a temporary file in the same folder."""
    p = Path(path)
    if p.suffix != ".npz":
        raise InputError(f"output file must end in .npz, got {p}")
    return atomic_write(p, lambda f: np.savez(f, **arrays))


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda f: f.write(text.encode()))


def jsonable(x: Any) -> Any:
    """``x`` with numpy arrays and scalars, tuples and paths turned into JSON types (mapping
    keys into strings), recursively."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, os.PathLike):
        return str(x)
    return x

"""The user cache (compiled code, planned trajectories): where it is, that only its owner can
write it, and entries that are checked before they are used.

A compiled library is native code every run loads into its process, so whoever can write the
cache can run code as the user: the cache folders are created private (0700), and a folder or
file that another user can write (or that another user owns) is not used: the run warns once
and works in a private temporary folder instead. Every library is written with a checksum
beside it (``<file>.sha256``: SHA-256 and size); a library whose checksum is missing or does
not match (cut short, emptied, replaced) is deleted and built again, in one warning line, so a
damaged cache never crashes a run. A cache folder that cannot be written (read-only) also falls
back to a private temporary folder.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import logging
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path

from flexsim.infra.atomic import atomic_write_text

__all__ = [
    "CACHE_ENV",
    "cache_dir",
    "cache_root",
    "discard",
    "unsafe_reason",
    "verify",
    "write_checksum",
]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

#: the environment variable that moves the cache
CACHE_ENV = "FLEXSIM_CACHE"
_ELF = b"\x7fELF"


def cache_root() -> Path:
    """``$FLEXSIM_CACHE``, else ``$XDG_CACHE_HOME/flexsim`` (default ``~/.cache/flexsim``)."""
    root = os.environ.get(CACHE_ENV)
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flexsim"


def _unsafe(path: Path) -> str | None:
    """Why another user could change ``path`` (a folder or file), or None."""
    try:
        st = path.stat()
    except OSError:
        return None
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return f"{path} is owned by another user (uid {st.st_uid})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"{path} can be written by other users (mode {stat.filemode(st.st_mode)})"
    return None


def unsafe_reason(sub: str = "") -> str | None:
    """Why the cache folder ``sub`` (and the root above it) could be changed by another user,
    or None (:func:`cache_dir` uses a private temporary folder instead of an unsafe one)."""
    root = cache_root()
    for p in (root, root / sub if sub else root):
        why = _unsafe(p)
        if why is not None:
            return why
    return None


@functools.cache
def _private(sub: str, why: str) -> Path:
    """A private temporary folder for this process, used instead of a cache folder that is
    unsafe or read-only (warned once per folder and reason), removed when the process exits."""
    folder = Path(tempfile.mkdtemp(prefix=f"flexsim-{sub or 'cache'}-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    log.warning(
        "%s: using the private folder %s for this run instead (removed when it ends)", why, folder
    )
    return folder


def cache_dir(sub: str = "") -> Path:
    """The cache folder ``sub`` (``codegen``, ``plans``), created private (0700).

    Falls back to a private temporary folder, with one warning, when the folder or the cache
    root can be written by another user, or cannot be written at all."""
    root = cache_root()
    path = root / sub if sub else root
    why = unsafe_reason(sub)  # before anything is created in it
    if why is None:
        try:
            for p in (root, path):
                if not p.exists():
                    p.mkdir(parents=True, mode=0o700, exist_ok=True)
                    os.chmod(p, 0o700)
        except OSError as e:
            return _private(sub, f"the cache folder {path} cannot be created ({e.strerror or e})")
        why = unsafe_reason(sub)  # and after
    if why is not None:
        return _private(sub, f"unsafe cache: {why}, so its files could be code anyone wrote")
    if not os.access(path, os.W_OK | os.X_OK):
        return _private(sub, f"the cache folder {path} cannot be written")
    return path


def _checksum_file(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_checksum(path: Path, *, content: Path | None = None) -> None:
    """Record the SHA-256 and size of ``content`` (default ``path``) beside ``path``: write it
    for the finished temporary file before renaming that to ``path``, so that no reader ever
    finds the library without its checksum."""
    src = content or path
    atomic_write_text(_checksum_file(path), f"{_digest(src)} {src.stat().st_size}\n")


def verify(path: Path) -> str | None:
    """Why the cached file ``path`` must not be used, or None: no checksum, another size or
    content, not a shared library (for ``.so``), or writable by another user."""
    sums = _checksum_file(path)
    for p in (path, sums):
        why = _unsafe(p)
        if why is not None:
            return why
    try:
        recorded = sums.read_text().split()
        size = path.stat().st_size
    except (OSError, UnicodeDecodeError):
        return f"{path.name} has no checksum"
    if len(recorded) != 2 or not recorded[1].isdigit():
        return f"{sums.name} is malformed"
    if int(recorded[1]) != size:
        return f"{path.name} is {size} bytes, {recorded[1]} when written (cut short or replaced)"
    if path.suffix == ".so" and sys.platform.startswith("linux"):
        with path.open("rb") as f:
            if f.read(4) != _ELF:
                return f"{path.name} is not a shared library"
    if _digest(path) != recorded[0]:
        return f"{path.name} does not match its checksum (damaged or replaced)"
    return None


def discard(path: Path, why: str) -> None:
    """Delete a cached file that failed :func:`verify` (and its checksum), in one warning."""
    log.warning("cached %s is not used: %s; it is built again", path, why)
    path.unlink(missing_ok=True)
    _checksum_file(path).unlink(missing_ok=True)

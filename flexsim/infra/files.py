"""Reading input files: any malformed content becomes one error naming the file and the key.

Every input kind reads through here: parameter files and mismatch specs (TOML), trajectories
and run logs (``.npz``), study configs (JSON). Nothing is unpickled: ``.npz`` files are read with
``allow_pickle=False`` and object arrays are refused.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tomllib
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flexsim.infra.errors import InputError

__all__ = ["check_output_file", "read_json", "read_npz", "read_toml"]

#: .npz members that hold text (a JSON string, a name); all others must be numeric
TEXT_KEYS = ("meta", "chain_variable")


#: the largest input file of each kind read [bytes]: a parameter file, spec or config is a few
#: kB; a trajectory or run log at the sample limit (1e6 samples) a few hundred MB
MAX_TEXT_BYTES = 16 * 2**20
MAX_NPZ_BYTES = 4 * 2**30


def _raw(p: Path, what: str, error: type[ValueError], limit: int = MAX_TEXT_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes: a FIFO or a device (which could
    block or never end, ``/dev/zero``) is refused before anything is read."""
    try:
        st = p.stat()
    except FileNotFoundError:
        raise error(f"{what} file {p} does not exist") from None
    except OSError as e:
        raise error(f"{what} file {p} cannot be read: {e.strerror or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{what} file {p} is a directory")
    if not stat.S_ISREG(st.st_mode):
        raise error(
            f"{what} file {p} is not a regular file (a pipe, a socket or a device); give a file"
        )
    if st.st_size > limit:
        raise error(
            f"{what} file {p} has {st.st_size:,} bytes, more than the {limit:,} a "
            f"{what} file may have"
        )
    try:
        return p.read_bytes()
    except OSError as e:
        raise error(f"{what} file {p} cannot be read: {e.strerror or e}") from None


def _check_members(p: Path, what: str, error: type[ValueError], max_rows: int | None) -> None:
    """Each ``.npz`` member's array header against its size in the archive and ``max_rows``,
    before any array is allocated: a header that claims more data than its member holds (which
    would allocate gigabytes), more rows than the kind allows, or members that inflate beyond
    :data:`MAX_NPZ_BYTES` are refused."""
    with zipfile.ZipFile(p) as z:
        infos = z.infolist()
        total = sum(i.file_size for i in infos)
        if total > MAX_NPZ_BYTES:
            raise error(
                f"{what} file {p} inflates to {total:,} bytes, more than the "
                f"{MAX_NPZ_BYTES:,} a {what} file may hold"
            )
        for info in infos:
            with z.open(info) as f:
                fmt = np.lib.format
                version = fmt.read_magic(f)
                read = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
                shape, _, dtype = read(f)
                need = f.tell() + math.prod(shape) * dtype.itemsize
            if dtype.hasobject:
                continue  # refused by the reader, with its own message
            name = info.filename.removesuffix(".npy")
            if need > info.file_size:
                raise error(
                    f"{what} file {p}: member '{name}' claims shape {shape} of {dtype} "
                    f"({need:,} bytes) but holds {info.file_size:,}"
                )
            if max_rows is not None and shape and shape[0] > max_rows:
                raise error(
                    f"{what} file {p}: member '{name}' has {shape[0]:,} rows, more than "
                    f"the {max_rows:,} a {what} may have"
                )


def read_npz(
    p: Path, what: str, error: type[ValueError], *, max_rows: int | None = None
) -> dict[str, Any]:
    """Every array of an ``.npz`` file, text members as numpy strings, all others numeric; with
    ``max_rows`` no member may have more rows (checked before any array is read).

    Raises:
        error: the file is missing, empty, not an ``.npz`` archive (a ``.npy`` array, text),
            cut short or damaged, or a member holds objects, strings or a bad array."""
    data = _raw(p, what, error, MAX_NPZ_BYTES)
    if not data:
        raise error(f"{what} file {p} is empty")
    if data[:6] == b"\x93NUMPY":
        raise error(f"{what} file {p} is a single .npy array, not an .npz archive of named arrays")
    if data[:2] != b"PK":
        raise error(f"{what} file {p} is not an .npz archive (it does not start like a zip file)")
    out: dict[str, Any] = {}
    key = "?"
    try:
        _check_members(p, what, error, max_rows)
        with np.load(p, allow_pickle=False) as npz:
            for key in npz.files:
                out[key] = npz[key]
    except (zipfile.BadZipFile, EOFError, zlib.error, OSError, KeyError) as e:
        raise error(f"{what} file {p} is damaged or cut short (member '{key}'): {e}") from None
    except ValueError as e:
        why = "holds Python objects, which are never unpickled" if "pickle" in str(e) else str(e)
        raise error(f"{what} file {p}: member '{key}' {why}") from None
    for k, v in out.items():
        if k in TEXT_KEYS:
            if v.dtype.kind != "U" or v.ndim != 0:
                raise error(
                    f"{what} file {p}: '{k}' must be a text string, got {v.dtype} {v.shape}"
                )
        elif v.dtype.kind not in "fiub":
            raise error(f"{what} file {p}: '{k}' must be numbers, got dtype {v.dtype}")
    return out


def read_toml(p: Path, what: str, error: type[ValueError]) -> dict[str, Any]:
    """A TOML file as a dict.

    Raises:
        error: missing, unreadable, not UTF-8, or not TOML (with the line TOML points to)."""
    data = _raw(p, what, error)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise error(f"{what} file {p} is not UTF-8 text (byte {e.start}, line {line})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{what} file {p} is not valid TOML: {e}") from None
    except RecursionError:
        raise error(f"{what} file {p} nests its arrays or tables too deeply to read") from None


def read_json(p: Path, what: str, error: type[ValueError]) -> Any:
    """A JSON file's content.

    Raises:
        error: missing, empty, unreadable, not UTF-8 or not JSON (with the position)."""
    data = _raw(p, what, error)
    if not data.strip():
        raise error(f"{what} file {p} is empty")
    try:
        return json.loads(data.decode("utf-8"))
    except RecursionError:
        raise error(f"{what} file {p} nests its arrays or objects too deeply to read") from None
    except UnicodeDecodeError as e:
        raise error(f"{what} file {p} is not UTF-8 text (byte {e.start})") from None
    except json.JSONDecodeError as e:
        raise error(
            f"{what} file {p} is not valid JSON: {e.msg} (line {e.lineno}, column {e.colno})"
        ) from None


def check_output_file(
    path: str | Path, suffix: str, what: str, *, inputs: Sequence[str | Path] = ()
) -> Path:
    """Check, before any work, that ``path`` can receive a ``suffix`` file: the suffix, not a
    folder, not one of the command's ``inputs``, not inside flexsim's cache (where it would
    replace a cached plan or library for every later run), its folder creatable and writable.

    Raises:
        ValueError: naming the path and what is wrong."""
    from flexsim.infra.cache import cache_root

    p = Path(path)
    if p.suffix != suffix:
        raise InputError(f"{what} {p} must end in {suffix}")
    if p.is_dir():
        raise InputError(f"{what} {p} is a folder; give a file name ending in {suffix}")
    target = p.resolve()
    for src in inputs:
        if Path(src).resolve() == target:
            raise InputError(
                f"{what} {p} is the command's input {src}: writing it would "
                "replace the input; give another file name"
            )
    cache = cache_root().resolve()
    if target.is_relative_to(cache):
        raise InputError(
            f"{what} {p} is inside flexsim's cache ({cache}), whose files only "
            "flexsim writes; give a file outside it"
        )
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{what} {p}: cannot write in {parent}")
    return p

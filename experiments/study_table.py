"""The study table: one CSV row per (sample, case), appended as samples finish.

Appending is crash-safe the simple way: the parent process is the only writer, each sample's
rows go out in one ``write`` followed by ``fsync``, and a reader ignores a last line that has no
newline (the only thing an interruption can leave). When the study completes the table is
rewritten sorted by sample and case (atomically), so the same study gives a byte-identical file
whatever order the workers finished in. Floats are written with ``repr`` (round-trip exact).
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from flexsim.infra.atomic import atomic_write_text
from flexsim.infra.errors import InputError

__all__ = ["StudyTableError", "append_rows", "finalize", "finalize_by", "read_rows"]


def _format(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _lines(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for r in rows:
        w.writerow([_format(r.get(c, "")) for c in columns])
    return buf.getvalue()


class StudyTableError(InputError):
    """A study table that is not this study's: another header, a row that does not parse."""


def read_rows(
    path: Path,
    columns: Sequence[str] | None = None,
    cases: Sequence[str] | None = None,
    samples: int | None = None,
) -> list[dict[str, str]]:
    """Complete rows of the table (a trailing partial line is ignored); [] if there is none.

    With ``columns`` the header must be those columns, and with ``cases`` and ``samples`` each
    row's case must be one of them and its sample an integer in [0, samples).

    Raises:
        StudyTableError: naming the file, the line and what is wrong."""
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise StudyTableError(f"study table {path} is not UTF-8 text (byte {e.start})") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text))
    if columns is not None and text and list(reader.fieldnames or []) != list(columns):
        raise StudyTableError(
            f"study table {path}: the header {reader.fieldnames} is not this study's "
            f"{list(columns)}; remove the folder or use another --out"
        )
    rows = []
    for line, r in enumerate(reader, start=2):
        if None in r.values() or None in r:
            raise StudyTableError(
                f"study table {path}, line {line}: {len(r)} fields, the header "
                f"has {len(reader.fieldnames or [])}"
            )
        if cases is not None and r.get("case") not in cases:
            raise StudyTableError(
                f"study table {path}, line {line}: case {r.get('case')!r} is not "
                f"one of {list(cases)}"
            )
        if samples is not None:
            s = r.get("sample", "")
            if not s.isdigit() or int(s) >= samples:
                raise StudyTableError(
                    f"study table {path}, line {line}: sample {s!r} is not an "
                    f"integer in [0, {samples})"
                )
        rows.append(r)
    return rows


def _drop_partial_line(path: Path) -> None:
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def append_rows(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    """Append ``rows`` (with the header when the file is new) in one durable write; a torn
    last line left by an interrupted run is cut off first."""
    _drop_partial_line(path)
    new = not path.exists() or path.stat().st_size == 0
    text = _lines([dict(zip(columns, columns, strict=True))], columns) if new else ""
    text += _lines(rows, columns)
    with open(path, "a", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def finalize(path: Path, columns: Sequence[str], case_order: Sequence[str]) -> Path:
    """Rewrite the table sorted by (sample, case in ``case_order``), one row per key."""
    return finalize_by(path, columns, lambda r: (int(r["sample"]), case_order.index(r["case"])))


def finalize_by(
    path: Path, columns: Sequence[str], key: Callable[[Mapping[str, str]], tuple[int, ...]]
) -> Path:
    """Rewrite the table sorted by ``key`` of each row, the first row of each key kept (a
    resumed study may have appended a task twice)."""
    seen: dict[tuple[int, ...], dict[str, str]] = {}
    for r in read_rows(path):
        seen.setdefault(key(r), r)
    header = _lines([dict(zip(columns, columns, strict=True))], columns)
    body = _lines([seen[k] for k in sorted(seen)], columns)
    return atomic_write_text(path, header + body)

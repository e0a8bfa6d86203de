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
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from flexsim.atomic import atomic_write_text

__all__ = ["append_rows", "finalize", "read_rows"]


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


def read_rows(path: Path) -> list[dict[str, str]]:
    """Complete rows of the table (a trailing partial line is ignored); [] if there is none."""
    if not path.exists():
        return []
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.DictReader(io.StringIO(text)))
    return [r for r in rows if None not in r.values() and None not in r]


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
    seen: dict[tuple[int, int], dict[str, str]] = {}
    for r in read_rows(path):
        key = (int(r["sample"]), case_order.index(r["case"]))
        seen.setdefault(key, r)
    header = _lines([dict(zip(columns, columns, strict=True))], columns)
    body = _lines([seen[k] for k in sorted(seen)], columns)
    return atomic_write_text(path, header + body)

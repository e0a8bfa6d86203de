"""Whether two result folders hold the same numbers: every numeric leaf of every ``summary.json``
below them, timings (keys ending in ``_s``, wall and real-time figures) and provenance left out.

A refactor that must change no result is checked by running ``flexsim reproduce --quick --out A``
on the code before and ``--out B`` after, then ``python benchmarks/compare_results.py A B``.
Prints JSON: how many numbers were compared, the largest relative difference and where, the
values that differ beyond ``--rtol`` (default 0: bit for bit) and the files only one side has;
exits 1 if any differ.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: keys whose values are not results (times, machine, code version)
NOT_RESULTS = ("wall", "realtime", "elapsed", "provenance", "commit", "dirty", "version", "host")


def _leaves(x: Any, at: str = "") -> Iterator[tuple[str, Any]]:
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, f"{at}/{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, f"{at}[{i}]")
    else:
        yield at, x


def _is_result(key: str) -> bool:
    leaf = key.rsplit("/", 1)[-1].split("[")[0]
    return not leaf.endswith("_s") and not any(s in key.lower() for s in NOT_RESULTS)


def compare(a: Path, b: Path, rtol: float = 0.0) -> dict[str, Any]:
    """The comparison of the result folders ``a`` and ``b`` (see the module doc)."""
    files_a = {p.relative_to(a) for p in a.rglob("summary.json")}
    files_b = {p.relative_to(b) for p in b.rglob("summary.json")}
    n, worst, where, differ = 0, 0.0, "", []
    for rel in sorted(files_a & files_b):
        la = dict(_leaves(json.loads((a / rel).read_text())))
        lb = dict(_leaves(json.loads((b / rel).read_text())))
        for key in sorted(set(la) | set(lb)):
            if not _is_result(key):
                continue
            va, vb = la.get(key), lb.get(key)
            numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (va, vb))
            if not numeric:
                if va != vb and not (isinstance(va, str) and isinstance(vb, str)):
                    differ.append({"file": str(rel), "key": key, "a": va, "b": vb})
                continue
            assert isinstance(va, int | float) and isinstance(vb, int | float)
            n += 1
            if math.isnan(va) and math.isnan(vb):
                continue
            rel_diff = abs(va - vb) / max(abs(va), abs(vb), 1e-300)
            if rel_diff > worst:
                worst, where = rel_diff, f"{rel}{key}"
            if rel_diff > rtol:
                differ.append({"file": str(rel), "key": key, "a": va, "b": vb})
    return {
        "numbers": n,
        "largest_relative_difference": worst,
        "where": where,
        "differ": differ,
        "only_in_a": sorted(map(str, files_a - files_b)),
        "only_in_b": sorted(map(str, files_b - files_a)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--rtol", type=float, default=0.0, help="relative tolerance (default 0)")
    args = ap.parse_args(argv)
    out = compare(args.a, args.b, args.rtol)
    print(json.dumps(out, indent=1))
    return 1 if out["differ"] or out["only_in_a"] or out["only_in_b"] else 0


if __name__ == "__main__":
    sys.exit(main())

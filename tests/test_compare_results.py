"""benchmarks/compare_results.py, the check that a refactor changed no result: it finds a number
that moved, ignores timings and provenance, and names a summary only one side has."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "compare_results.py"


def _folder(root: Path, t_e: float, wall: float) -> Path:
    (root / "fig05").mkdir(parents=True)
    row = {"t_e": t_e, "solve_s": wall, "provenance": {"commit": str(wall)}, "case": "pctom"}
    (root / "summary.json").write_text(json.dumps({"cases": [row], "wall_s": wall}))
    (root / "fig05" / "summary.json").write_text(json.dumps({"rms": [0.1, 0.2]}))
    return root


def _run(a: Path, b: Path) -> tuple[int, dict]:  # type: ignore[type-arg]
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(a), str(b)], capture_output=True, text=True, check=False
    )
    return out.returncode, json.loads(out.stdout)


def test_the_same_numbers_pass_whatever_the_timings(tmp_path: Path) -> None:
    rc, out = _run(_folder(tmp_path / "a", 0.75, 1.0), _folder(tmp_path / "b", 0.75, 9.0))
    assert rc == 0 and out["numbers"] == 3 and out["differ"] == []


def test_a_moved_number_and_a_missing_summary_fail(tmp_path: Path) -> None:
    a = _folder(tmp_path / "a", 0.75, 1.0)
    b = _folder(tmp_path / "b", 0.75 + 1e-12, 1.0)
    (a / "fig06").mkdir()
    (a / "fig06" / "summary.json").write_text("{}")
    rc, out = _run(a, b)
    assert rc == 1
    assert [d["key"] for d in out["differ"]] == ["/cases[0]/t_e"]
    assert out["largest_relative_difference"] > 0 and out["only_in_a"] == ["fig06/summary.json"]

"""The study table: crash-safe appends, resumable reads, order-independent final bytes."""

from __future__ import annotations

from pathlib import Path

from flexsim.experiments.study_table import append_rows, finalize, read_rows

COLS = ["sample", "case", "x", "error"]
CASES = ["a", "b"]


def _rows(i: int) -> list[dict[str, object]]:
    return [{"sample": i, "case": c, "x": 0.1 * i + (c == "b"), "error": ""} for c in CASES]


def test_partial_last_line_is_ignored(tmp_path: Path) -> None:
    t = tmp_path / "t.csv"
    append_rows(t, _rows(0), COLS)
    with open(t, "a") as f:
        f.write("1,a,0.1")  # an interrupted write
    assert [(r["sample"], r["case"]) for r in read_rows(t)] == [("0", "a"), ("0", "b")]
    assert read_rows(t)[0]["x"] == repr(0.0)


def test_final_table_is_the_same_bytes_in_any_finishing_order(tmp_path: Path) -> None:
    one, two = tmp_path / "1.csv", tmp_path / "2.csv"
    for i in (0, 1, 2):
        append_rows(one, _rows(i), COLS)
    for i in (2, 0, 1, 0):  # other order and a duplicate from a resumed run
        append_rows(two, _rows(i), COLS)
    finalize(one, COLS, CASES)
    finalize(two, COLS, CASES)
    assert one.read_bytes() == two.read_bytes()
    assert float(read_rows(one)[3]["x"]) == 0.1 * 1 + 1  # repr round-trips exactly


def test_append_after_a_torn_line_cuts_it_off(tmp_path: Path) -> None:
    t = tmp_path / "t.csv"
    append_rows(t, _rows(0), COLS)
    with open(t, "a") as f:
        f.write("1,a,0.")
    append_rows(t, _rows(1), COLS)
    assert [(r["sample"], r["case"]) for r in read_rows(t)] == [
        ("0", "a"),
        ("0", "b"),
        ("1", "a"),
        ("1", "b"),
    ]

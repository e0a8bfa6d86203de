"""The documentation stays true: links resolve, the command reference is what ``--help`` prints,
the README's Python example runs, and nothing in the tree dates a fact by a work period."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_links_resolve(doc: Path) -> None:
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", doc.read_text()):
        if target.startswith(("http://", "https://")):
            continue
        assert (doc.parent / target).exists(), f"{doc.name}: broken link {target}"


def _help(cmd: list[str]) -> str:
    env = {**os.environ, "COLUMNS": "100"}
    r = subprocess.run(
        [sys.executable, "-m", "flexsim", *cmd, "--help"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    return r.stdout.rstrip()


def test_command_reference_is_the_help() -> None:
    text = (ROOT / "docs" / "commands.md").read_text()
    blocks = re.findall(r"## `flexsim([^`]*)`\n\n```text\n(.*?)\n```", text, flags=re.S)
    sys.path.insert(0, str(ROOT / "docs"))
    from make_commands import commands

    from flexsim.cli.parser import build_parser

    listed = [tuple(cmd.split()) for cmd, _ in blocks]
    assert listed == commands(build_parser()), "docs/commands.md: run python docs/make_commands.py"
    for cmd, body in blocks:
        assert _help(cmd.split()) == body, f"docs/commands.md: `flexsim{cmd}` differs from --help"


def test_readme_python_example_runs(tmp_path: Path) -> None:
    code = re.search(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    assert code is not None
    src = code.group(1).replace("PlannerOptions(N=200)", "PlannerOptions(N=30)")
    src = src.replace("SimOptions()", "SimOptions(settle=0.05, hold=0.55)")
    r = subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    t_e, residual = (float(v) for v in r.stdout.split())
    # measured 0.752 s and 1.40 m/s^2 (N = 30, 2026-12-18): the elastic plan still rings at
    # the stop, within the band of the paper's line (1.32 m/s^2 at N = 200, README table)
    assert 0.3 < t_e < 2.0 and 0.5 < residual < 3.0, (t_e, residual)


def test_planners_python_example_runs(tmp_path: Path) -> None:
    """docs/planners.md's example: both ways of giving PTPTOM's ends plan the same motion."""
    code = re.search(
        r"```python\n(.*?)```", (ROOT / "docs" / "planners.md").read_text(), flags=re.S
    )
    assert code is not None
    src = code.group(1).replace("PlannerOptions(N=200)", "PlannerOptions(N=30)")
    r = subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    ptp, same, line = (float(v) for v in r.stdout.split())
    assert ptp == same and 0.3 < ptp < line < 2.0  # the straight line is slower than free motion


def test_no_work_period_in_the_tree() -> None:
    pattern = re.compile(r"\bsession \d|\bsessions? [0-9]+-[0-9]+|\bin session\b", re.I)
    bad = []
    for p in ROOT.rglob("*"):
        if (
            any(
                part in {".git", ".venv", "results", "__pycache__", ".mypy_cache", ".ruff_cache"}
                for part in p.parts
            )
            or not p.is_file()
            or p.suffix not in {".py", ".md", ".toml"}
        ):
            continue
        bad += [
            f"{p.relative_to(ROOT)}:{i}"
            for i, line in enumerate(p.read_text().split("\n"), 1)
            if pattern.search(line)
        ]
    assert not bad, bad

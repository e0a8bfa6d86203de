"""What made a result: the package version, the git commit of a source checkout and the versions
of the dependencies, recorded in every ``summary.json`` and printed by ``flexsim --version``."""

from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["DEPENDENCIES", "provenance"]

#: the distributions whose versions a result depends on
DEPENDENCIES = ("mujoco", "casadi", "numpy", "scipy", "matplotlib", "rerun-sdk", "toppra", "ruckig")


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


@functools.cache
def _git(root: Path) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the checkout ``root`` is in, (None, None) outside one (a wheel)."""
    if not (root / ".git").exists():
        return None, None
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    return head or None, bool(status.strip())


def provenance() -> dict[str, Any]:
    """``{"flexsim", "git_commit", "git_dirty", "python", "dependencies"}``; a git field is None
    when flexsim is not run from a git checkout, a dependency None when it is not installed."""
    commit, dirty = _git(Path(__file__).resolve().parents[2])
    return {
        "flexsim": _version("flexsim") or "0+unknown",
        "git_commit": commit,
        "git_dirty": dirty,
        "python": platform.python_version(),
        "dependencies": {d: _version(d) for d in DEPENDENCIES},
    }

"""mypy (strict) and the import contracts (import-linter) on the flexsim package as the wheel lays
it out.

The repository's planners/, controllers/, experiments/ and models/ are the packages
flexsim.planners, ... through ``[tool.setuptools.package-dir]``; neither tool follows that
mapping (both find modules by walking the ``flexsim`` folder), so both run on a copy of the
packages laid out as in the wheel, in ``build/static_checks`` (file times kept, so mypy's cache
and import-linter's serve the next run), and their messages name the repository's files.

Usage: ``python .ci/static_checks.py`` (both), ``... mypy`` or ``... lint-imports`` (one).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGE = ROOT / "build" / "static_checks"
SUFFIXES = (".py", ".pyi", ".typed")


def package_folders() -> dict[str, Path]:
    """Package name -> its folder in the repository, from ``[tool.setuptools]``."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    mapped: dict[str, str] = cfg.get("package-dir", {})
    return {pkg: ROOT / mapped.get(pkg, pkg.replace(".", "/")) for pkg in cfg["packages"]}


def stage() -> dict[str, str]:
    """Copy every package's source files into :data:`STAGE`; the staged path -> the repository's
    path of each package folder (to name the repository's files in the tools' messages)."""
    shutil.rmtree(STAGE, ignore_errors=True)
    back = {}
    for pkg, src in package_folders().items():
        dst = STAGE / pkg.replace(".", "/")
        dst.mkdir(parents=True, exist_ok=True)
        for f in src.iterdir():
            if f.is_file() and f.suffix in SUFFIXES:
                shutil.copy2(f, dst / f.name)
        back[dst.relative_to(STAGE).as_posix() + "/"] = src.relative_to(ROOT).as_posix() + "/"
    return back


def run(tool: list[str], back: dict[str, str]) -> int:
    """Run ``tool`` in the staged tree; its output with the repository's paths."""
    env = {**os.environ, "PYTHONPATH": str(STAGE)}
    out = subprocess.run(tool, cwd=STAGE, env=env, capture_output=True, text=True, check=False)
    # the longest staged folder first: flexsim/planners/ before flexsim/
    prefixes = sorted(back, key=len, reverse=True)
    pattern = re.compile("|".join(re.escape(p) for p in prefixes))
    for stream, text in ((sys.stdout, out.stdout), (sys.stderr, out.stderr)):
        stream.write(pattern.sub(lambda m: back[m.group(0)], text))
    return out.returncode


def main(argv: list[str]) -> int:
    tools = {
        "mypy": [
            sys.executable,
            "-m",
            "mypy",
            "--config-file",
            str(ROOT / "pyproject.toml"),
            "--cache-dir",
            str(ROOT / ".mypy_cache"),
        ],
        "lint-imports": [
            # the script of this interpreter's environment (import-linter has no __main__)
            shutil.which("lint-imports", path=sysconfig.get_path("scripts")) or "lint-imports",
            str(ROOT / "pyproject.toml"),
            "--cache-dir",
            str(ROOT / ".import_linter_cache"),
        ],
    }
    chosen = argv or list(tools)
    unknown = [t for t in chosen if t not in tools]
    if unknown:
        print(f"unknown tool {unknown[0]!r}; choose from {', '.join(tools)}", file=sys.stderr)
        return 2
    back = stage()
    status = 0
    for name in chosen:
        print(f"== {name}", flush=True)
        status = max(status, run(tools[name], back))
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

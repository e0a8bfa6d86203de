"""``flexsim cache info|clear``: the compiled-code and plan caches (:mod:`flexsim.codegen.library`,
:mod:`flexsim.planners.cases`) and the background compile, if one runs.

Both act on the cache folder itself (``$FLEXSIM_CACHE`` or the default), also when it is unsafe
(another user can write it, so runs use a private temporary folder instead): ``info`` says why,
``clear`` empties it; links are removed, never followed."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

from flexsim.cli.output import print_json
from flexsim.cli.report import Reporter
from flexsim.infra.atomic import pid_alive
from flexsim.infra.cache import cache_root, unsafe_reason

__all__ = ["background_job", "clear", "info"]

#: the cache's folders: what each holds
PARTS = {"codegen": "compiled CasADi functions and control loops", "plans": "planned trajectories"}


def _size(folder: Path) -> tuple[int, int]:
    """(files, bytes) of the regular files under ``folder``; links are not followed."""
    files = [Path(here) / f for here, _, names in os.walk(folder, followlinks=False) for f in names]
    files = [p for p in files if p.is_file() and not p.is_symlink()]
    return len(files), sum(p.stat().st_size for p in files)


def background_job(codegen: Path) -> dict[str, Any] | None:
    """The background compile holding ``codegen/background.lock``: pid, whether it runs, age,
    the libraries still waiting for one; None without a lock."""
    lock = codegen / "background.lock"
    if not lock.exists():
        return None
    text = lock.read_text().strip()
    pid = int(text) if text.isdigit() else None
    return {
        "pid": pid,
        "running": bool(pid is not None and pid_alive(pid)),
        "age_s": time.time() - lock.stat().st_mtime,
        "pending": sorted(p.name for p in codegen.glob("*-O1.c")),
    }


def _unsafe_note(root: Path) -> str | None:
    why = unsafe_reason()
    for name in PARTS:
        why = why or unsafe_reason(name)
    return None if why is None else f"unsafe: {why}; runs use a private temporary folder instead"


def info(args: argparse.Namespace, report: Reporter) -> int:
    root = cache_root()
    unsafe = _unsafe_note(root)
    parts: dict[str, dict[str, Any]] = {}
    for name, what in PARTS.items():
        n, size = _size(root / name)
        parts[name] = {"path": str(root / name), "files": n, "bytes": size, "holds": what}
    job = background_job(root / "codegen")
    failed = sorted(p.name for p in (root / "codegen").glob("*.failed"))
    data = {
        "root": str(root),
        "unsafe": unsafe,
        "parts": parts,
        "background_compile": job,
        "failed": failed,
    }
    if args.json:
        print_json(data, units={"bytes": "B", "age_s": "s"})
        return 0
    print(f"cache: {root} (FLEXSIM_CACHE sets it)" + (f"; {unsafe}" if unsafe else ""))
    for name, p in parts.items():
        print(f"  {name:<8} {p['files']:>5} files {p['bytes'] / 1e6:9.1f} MB  {p['holds']}")
    if job is None:
        print("no background compile")
    else:
        state = "running" if job["running"] else "not running (a stale lock)"
        print(
            f"background compile: pid {job['pid']}, {state}, started {job['age_s']:.0f} s ago; "
            f"waiting: {', '.join(job['pending']) or 'none'}"
        )
    if failed:
        print(f"failed compiles (not retried): {', '.join(failed)}")
    return 0


def clear(args: argparse.Namespace, report: Reporter) -> int:
    root = cache_root()
    unsafe = _unsafe_note(root)
    if unsafe:
        report(f"{root}: {unsafe}; clearing it")
    names = ["plans"] if args.plans else ["codegen"] if args.codegen else list(PARTS)
    job = background_job(root / "codegen")
    keep: set[Path] = set()
    if job is not None and job["running"] and "codegen" in names:
        # the job compiles from its pending source and releases the lock when done
        keep = {root / "codegen" / "background.lock"}
        keep |= {root / "codegen" / p for p in job["pending"]}
        report(
            f"a background compile (pid {job['pid']}) is running: its source and lock are "
            "kept until it ends"
        )
    freed = 0
    for name in names:
        folder = root / name
        if folder.is_symlink() or not folder.is_dir():
            continue
        # bottom up, links never followed: a link is removed, not what it points to
        for here, dirs, files in os.walk(folder, topdown=False, followlinks=False):
            base = Path(here)
            for f in files:
                p = base / f
                if p in keep:
                    continue
                if not p.is_symlink():
                    freed += p.stat().st_size
                p.unlink()
            for d in dirs:
                p = base / d
                if p.is_symlink():
                    p.unlink()
                elif not any(p == k or p in k.parents for k in keep):
                    p.rmdir()
    print(f"cleared {', '.join(names)} in {root}: {freed / 1e6:.1f} MB")
    return 0

"""A damaged, unsafe or unwritable cache never crashes a run or runs code another user wrote:
entries are checked before use and rebuilt."""

from __future__ import annotations

import logging
import os
import stat
import subprocess
import sys
import uuid
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from flexsim.codegen import library as codegen
from flexsim.infra import cache
from flexsim.infra.atomic import clean_stale
from flexsim.infra.cache import cache_dir, verify

SCRIPT = """
import logging
import casadi as ca, numpy as np
from flexsim.codegen.library import compile_function
logging.basicConfig(level=logging.WARNING)  # a library user's script sees the warnings
x = ca.SX.sym("x", 2)
f = compile_function(ca.Function("{name}", [x], [ca.cos(x) * 2.0]))
print(float(np.asarray(f([0.5, 0.1]))[0, 0]))
"""


def _run(
    tmp: Path, name: str, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    full = {**os.environ, "FLEXSIM_CACHE": str(tmp), **(env or {})}
    return subprocess.run(
        [sys.executable, "-c", SCRIPT.format(name=name)],
        capture_output=True,
        text=True,
        timeout=120,
        env=full,
    )


def _lib(tmp: Path, name: str) -> Path:
    (lib,) = (tmp / "codegen").glob(f"{name}_*.so")
    return lib


@pytest.mark.parametrize("damage", ["half", "empty", "other bytes", "open to all"])
def test_a_damaged_library_is_rebuilt_not_loaded(tmp_path: Path, damage: str) -> None:
    name = f"f{uuid.uuid4().hex[:8]}"
    first = _run(tmp_path, name)
    assert first.returncode == 0, first.stderr
    lib = _lib(tmp_path, name)
    data = lib.read_bytes()
    if damage == "half":
        lib.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        lib.write_bytes(b"")
    elif damage == "other bytes":  # same size, other content
        lib.write_bytes(data[:-16] + bytes(16))
    else:
        os.chmod(lib, 0o666)
    again = _run(tmp_path, name)
    assert again.returncode == 0, again.stderr  # no bus error, no CasADi dump
    assert float(again.stdout) == pytest.approx(2 * np.cos(0.5))
    assert "is not used" in again.stderr and "built again" in again.stderr
    assert verify(_lib(tmp_path, name)) is None  # the rebuilt one is whole and checked


def test_without_a_working_compiler_the_vm_runs(tmp_path: Path) -> None:
    res = _run(tmp_path, f"f{uuid.uuid4().hex[:8]}", env={"CC": "/nonexistent/cc"})
    assert res.returncode == 0, res.stderr
    assert float(res.stdout) == pytest.approx(2 * np.cos(0.5))
    assert "running without compiled code" in res.stderr


def test_an_uncreatable_cache_falls_back_to_a_private_folder(tmp_path: Path) -> None:
    res = _run(tmp_path, f"f{uuid.uuid4().hex[:8]}", env={"FLEXSIM_CACHE": "/proc/flexsim-cache"})
    assert res.returncode == 0, res.stderr
    assert "cannot be created" in res.stderr and "private folder" in res.stderr


def test_cache_folders_are_private_and_unsafe_ones_are_not_used(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path / "c"))
    d = cache_dir("codegen")
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    assert stat.S_IMODE((tmp_path / "c").stat().st_mode) == 0o700
    os.chmod(d, 0o777)  # anyone may write: its libraries could be anyone's code
    cache._private.cache_clear()
    with caplog.at_level(logging.WARNING, logger="flexsim.infra.cache"):
        other = cache_dir("codegen")
    assert other != d and stat.S_IMODE(other.stat().st_mode) == 0o700
    assert "can be written by other users" in caplog.text


def test_the_private_fallback_folder_is_removed_at_exit(tmp_path: Path) -> None:
    """A run on an unsafe cache works in a private temporary folder and leaves none behind."""
    unsafe = tmp_path / "open"
    unsafe.mkdir(mode=0o777)
    os.chmod(unsafe, 0o777)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    res = _run(
        unsafe, f"f{uuid.uuid4().hex[:8]}", env={"FLEXSIM_CACHE": str(unsafe), "TMPDIR": str(tmp)}
    )
    assert res.returncode == 0, res.stderr
    assert "private folder" in res.stderr and "removed when it ends" in res.stderr
    assert not any(p.name.startswith("flexsim-") for p in tmp.iterdir()), list(tmp.iterdir())
    assert not any(unsafe.iterdir())  # nothing was written into the unsafe folder either


def test_cache_info_and_clear_act_on_an_unsafe_cache_itself(tmp_path: Path) -> None:
    """``cache info`` names the real folder and why it is unsafe; ``cache clear`` empties it,
    removing a link without touching what it points to."""
    root = tmp_path / "c"
    (root / "plans").mkdir(parents=True)
    (root / "plans" / "a.npz").write_bytes(b"x" * 1000)
    keep = tmp_path / "elsewhere.txt"
    keep.write_text("not the cache's")
    (root / "plans" / "link.npz").symlink_to(keep)
    (root / "plans" / "dangling.npz").symlink_to(tmp_path / "gone")
    os.chmod(root, 0o777)
    env = {**os.environ, "FLEXSIM_CACHE": str(root)}

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "flexsim", "cache", *args],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )

    res = cli("info", "--json")
    assert res.returncode == 0, res.stderr
    import json

    data = json.loads(res.stdout)
    assert data["root"] == str(root) and "can be written by other users" in data["unsafe"]
    assert data["parts"]["plans"]["files"] == 1  # the regular file; links are not files
    res = cli("clear")
    assert res.returncode == 0, res.stderr
    assert str(root) in res.stdout and "unsafe" in res.stderr
    assert not any((root / "plans").iterdir()) and keep.read_text() == "not the cache's"


def test_a_library_without_its_checksum_is_not_loaded(tmp_path: Path) -> None:
    lib = tmp_path / "x.so"
    lib.write_bytes(b"\x7fELF" + bytes(100))
    assert "no checksum" in (verify(lib) or "")
    cache.write_checksum(lib)
    assert verify(lib) is None
    lib.write_bytes(b"\x7fELF" + bytes(101))
    assert "cut short or replaced" in (verify(lib) or "")


@pytest.mark.slow
def test_a_damaged_plan_is_planned_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from flexsim.model.params import load_params
    from flexsim.model.reduced import build_reduced_model
    from flexsim.planners.cases import cached_plan
    from flexsim.planners.problem import PlannerOptions

    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    model = build_reduced_model(load_params())
    said: list[str] = []
    opts = PlannerOptions(N=20)
    traj, res = cached_plan(model, "ptptom_elastic", opts, progress=said.append)
    assert res is not None
    (plan,) = (tmp_path / "plans").glob("*.npz")
    for damage in (plan.read_bytes()[:100], b""):
        plan.write_bytes(damage)
        again, res = cached_plan(model, "ptptom_elastic", opts, progress=said.append)
        assert res is not None and again.duration == pytest.approx(traj.duration)
        assert any("planning again" in m for m in said)
    # a valid plan of another case copied over the file is not taken for this one
    _, res = cached_plan(model, "pctom_elastic", opts)
    assert res is not None
    (other,) = (p for p in (tmp_path / "plans").glob("*.npz") if p != plan)
    plan.write_bytes(other.read_bytes())
    said.clear()
    again, res = cached_plan(model, "ptptom_elastic", opts, progress=said.append)
    assert res is not None and again.meta["case"] == "ptptom_elastic"
    assert again.duration == pytest.approx(traj.duration)
    assert any("holds another plan" in m for m in said), said
    hit, res = cached_plan(model, "ptptom_elastic", opts)
    assert res is None and hit.duration == pytest.approx(traj.duration)


def test_stale_temporary_files_of_killed_runs_are_removed(tmp_path: Path) -> None:
    """Only what this package names as its temporary files: a user's files that look like
    temporary ones (a number before ``.part``, a hidden ``.tmp``) stay."""
    import flexsim.infra.atomic as atomic
    from flexsim.analysis.rerun_log import recording
    from flexsim.infra.atomic import temp_prefix

    dead = 2**22 + 12345  # no such process
    left = [
        tmp_path / f".summary.json.flexsim-{dead}-abc123.tmp",
        tmp_path / "runs" / f".r.rrd.flexsim-{dead}-.part",
    ]
    build = tmp_path / f".lib.so.flexsim-{dead}-xyz_1.build"
    build.mkdir()
    (build / "a.c").write_text("int x;")
    mine = tmp_path / f"{temp_prefix('fig.png')}q.tmp"
    users = [
        tmp_path / "notes" / "thesis.2024.part",
        tmp_path / f".summary.json.{dead}.abc.tmp",
        tmp_path / f"data.{dead}.part",
        tmp_path / f".build.{dead}.x",
    ]
    for f in [*left, mine, *users]:
        f.parent.mkdir(exist_ok=True)
        f.write_text("partial")
    removed = clean_stale(tmp_path)
    assert set(removed) == {*left, build}
    assert mine.exists() and all(f.exists() for f in users)
    assert not any(f.exists() for f in left) and not build.exists()
    # what the writers name their temporary files is what the clean-up knows
    seen: list[str] = []
    real = os.replace

    def spy(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        seen.append(Path(src).name)
        real(src, dst)

    with pytest.MonkeyPatch.context() as m:
        m.setattr(atomic.os, "replace", spy)
        atomic.atomic_write_text(tmp_path / "s.json", "{}")
        with recording("t", tmp_path / "rec" / "r.rrd"):
            pass
    assert len(seen) == 2 and all(atomic._TEMP.match(n) for n in seen), seen


def test_cached_library_hits_are_checked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    monkeypatch.setenv(codegen.OPT_ENV, "0")
    x = ca.SX.sym("x", 2)
    name = f"g{uuid.uuid4().hex[:8]}"
    build = [ca.Function(f"{name}_g", [x], [ca.sin(x)])]
    codegen.cached_library(name, "z" * 20, [f"{name}_g"], lambda: build)
    lib = tmp_path / "codegen" / f"{name}_k{'z' * 20}.so"
    assert verify(lib) is None
    lib.write_bytes(lib.read_bytes()[:64])
    rebuilt = []
    codegen.cached_library(name, "z" * 20, [f"{name}_g"], lambda: rebuilt.append(1) or build)
    assert rebuilt == [1] and verify(lib) is None


def test_the_command_line_says_it_rebuilds_a_damaged_library(tmp_path: Path) -> None:
    env = {**os.environ, "FLEXSIM_CACHE": str(tmp_path / "cache")}
    out = tmp_path / "p.npz"
    cmd = [sys.executable, "-m", "flexsim", "plan", "poly", "--out", str(out), "-q"]
    assert subprocess.run(cmd, env=env, capture_output=True, timeout=120).returncode == 0
    (flat,) = (tmp_path / "cache" / "codegen").glob("reduced_flat_*.so")
    flat.write_bytes(flat.read_bytes()[:1000])
    res = subprocess.run(cmd[:-1], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "warning: cached" in res.stderr and "(cut short or replaced)" in res.stderr
    assert "it is built again" in res.stderr


def test_a_full_disk_names_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    from flexsim.infra.atomic import atomic_write_text

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match=r"cannot write .*summary.json: No space left on device"):
        atomic_write_text(tmp_path / "summary.json", "{}")
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_a_write_failure_undoes_the_journal_and_nothing_else(tmp_path: Path) -> None:
    """What a block wrote below its folder goes when it ends in an OSError, with the summary
    named; a file outside the folder, one written before and one of another writer stay; a
    Ctrl-C keeps what was written (each file whole)."""
    import errno

    from flexsim.infra.atomic import atomic_write_text, undone_on_write_failure

    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere.txt"
    (out / "sub").mkdir(parents=True)
    (out / "before.txt").write_text("kept")
    (out / "summary.md").write_text("old")
    said: list[str] = []
    with pytest.raises(OSError, match="No space"):
        with undone_on_write_failure(out, also=(out / "summary.md",), say=said.append) as j:
            atomic_write_text(out / "a.json", "{}")
            atomic_write_text(out / "sub" / "b.json", "{}")
            atomic_write_text(elsewhere, "x")
            (out / "other.txt").write_text("not ours")
            assert [p.name for p in j.paths] == ["a.json", "b.json"]
            raise OSError(errno.ENOSPC, "No space left on device")
    assert sorted(p.name for p in out.rglob("*") if p.is_file()) == ["before.txt", "other.txt"]
    assert elsewhere.exists() and said == [f"removed the 2 files this run had written in {out}"]
    with pytest.raises(KeyboardInterrupt):
        with undone_on_write_failure(out):
            atomic_write_text(out / "a.json", "{}")
            raise KeyboardInterrupt
    assert (out / "a.json").read_text() == "{}"

"""Tiered compilation of large generated code: -O0 now, -O1 in a detached background job that
later runs load (flexsim.codegen.library.compile_in_background)."""

from __future__ import annotations

import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from flexsim.codegen import library as codegen
from flexsim.infra.cache import verify


def _tiny() -> ca.Function:
    x = ca.SX.sym("x", 2)
    return ca.Function("tiny_g", [x], [ca.sin(x) * 3.0])


def _wait_for(path: Path, timeout: float = 120.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            return True
        time.sleep(0.2)
    return False


def test_background_compile_writes_the_library_and_cleans_up(tmp_path: Path) -> None:
    src = codegen.generated_source([_tiny()])
    target = tmp_path / "tiny-O1.so"
    assert codegen.compile_in_background(src, target)
    # one job at a time: a second one is not started while the first holds the lock
    assert not codegen.compile_in_background(src, tmp_path / "other-O1.so")
    assert _wait_for(target)
    end = time.monotonic() + 30.0
    while (tmp_path / "background.lock").exists() and time.monotonic() < end:
        time.sleep(0.1)
    assert not (tmp_path / "background.lock").exists()
    # no temporary file; the library has its checksum; the refused job's source waits
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "other-O1.c",
        "tiny-O1.so",
        "tiny-O1.so.sha256",
    ]
    assert verify(target) is None
    f = ca.external("tiny_g", str(target))
    np.testing.assert_allclose(np.asarray(f([0.1, 0.2])).ravel(), 3.0 * np.sin([0.1, 0.2]))
    assert not codegen.compile_in_background(src, target)  # already there


def _idle(folder: Path) -> None:
    end = time.monotonic() + 30.0
    while (folder / "background.lock").exists() and time.monotonic() < end:
        time.sleep(0.1)


def test_failed_background_compile_is_retried_a_few_times(tmp_path: Path) -> None:
    target = tmp_path / "bad-O1.so"
    failed = tmp_path / "bad-O1.so.failed"
    for attempt in range(1, codegen.BACKGROUND_ATTEMPTS + 1):
        assert codegen.compile_in_background("this is not C", target), attempt
        end = time.monotonic() + 60
        while (not failed.exists() or len(failed.read_text().splitlines()) < attempt) and (
            time.monotonic() < end
        ):
            time.sleep(0.1)
        _idle(tmp_path)
        assert len(failed.read_text().splitlines()) == attempt
        assert "exited" in failed.read_text().splitlines()[-1]  # why, for `cache info`
    assert not target.exists()
    assert not codegen.compile_in_background("this is not C", target)  # not forever


def test_large_code_gets_an_optimised_copy_that_later_runs_load(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, loaded_libraries: list[str]
) -> None:
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    monkeypatch.delenv(codegen.OPT_ENV, raising=False)
    monkeypatch.setattr(codegen, "_opt_level", lambda n: "-O0")  # as if the code were large
    loaded = loaded_libraries
    codegen.cached_library("tiny", "k" * 20, ["tiny_g"], lambda: [_tiny()])
    assert not loaded[0].endswith("-O1.so")
    assert _wait_for(tmp_path / "codegen" / f"tiny_k{'k' * 20}-O1.so")
    f = codegen.cached_library("tiny", "k" * 20, ["tiny_g"], lambda: [_tiny()])["tiny_g"]
    assert loaded[-1].endswith("-O1.so")
    np.testing.assert_allclose(np.asarray(f([0.3, 0.4])).ravel(), 3.0 * np.sin([0.3, 0.4]))


def test_no_background_compile_when_the_level_is_forced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    monkeypatch.setenv(codegen.OPT_ENV, "0")
    started: list[Path] = []
    monkeypatch.setattr(codegen, "compile_in_background", lambda src, t: started.append(t))
    monkeypatch.setattr(codegen, "_opt_level", lambda n: "-O0")
    codegen.cached_library("tiny", "j" * 20, ["tiny_g"], lambda: [_tiny()])
    assert started == []


def test_a_copy_left_pending_is_started_by_a_later_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    monkeypatch.delenv(codegen.OPT_ENV, raising=False)
    monkeypatch.setattr(codegen, "_opt_level", lambda n: "-O0")
    folder = tmp_path / "codegen"
    folder.mkdir()
    lock = folder / "background.lock"
    lock.touch()  # another job is running
    base = folder / f"tiny_k{'p' * 20}"
    codegen.cached_library("tiny", "p" * 20, ["tiny_g"], lambda: [_tiny()])
    assert Path(f"{base}.so").exists() and Path(f"{base}-O1.c").exists()
    assert not Path(f"{base}-O1.so").exists()
    lock.unlink()  # that job ended
    codegen.cached_library("tiny", "p" * 20, ["tiny_g"], lambda: [_tiny()])
    assert _wait_for(Path(f"{base}-O1.so"))


def test_a_pending_copy_is_dropped_once_an_optimised_library_exists(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    monkeypatch.setattr(codegen, "_opt_level", lambda n: "-O0")
    folder = tmp_path / "codegen"
    folder.mkdir()
    (folder / "background.lock").touch()  # another job is running: the copy stays pending
    monkeypatch.delenv(codegen.OPT_ENV, raising=False)
    codegen.cached_library("tiny", "q" * 20, ["tiny_g"], lambda: [_tiny()])
    pending = folder / f"tiny_k{'q' * 20}-O1.c"
    assert pending.exists()
    monkeypatch.setenv(codegen.OPT_ENV, "1")  # -O1 built in the foreground
    codegen.cached_library("tiny", "q" * 20, ["tiny_g"], lambda: [_tiny()])
    monkeypatch.delenv(codegen.OPT_ENV)
    codegen.cached_library("tiny", "q" * 20, ["tiny_g"], lambda: [_tiny()])
    assert not pending.exists()

"""Shared fixtures: the default parameters and reduced model, built once per session."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

# The suite compiles the planners' large point libraries at -O0 without the -O1 copy a run
# otherwise starts in the background (minutes of CPU on a 2-core CI machine); the tests of
# that tiering set the variable themselves.
os.environ.setdefault("FLEXSIM_CODEGEN_OPT", "0")

from flexsim.model.params import RobotParams, load_params
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.path import Path


@pytest.fixture(scope="session")
def params() -> RobotParams:
    return load_params()


@pytest.fixture(scope="session")
def model(params: RobotParams) -> ReducedModel:
    return build_reduced_model(params)


@pytest.fixture(scope="session")
def line(params: RobotParams) -> Path:
    return Path.from_params(params)


@pytest.fixture
def loaded_libraries(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The paths of the compiled libraries flexsim.codegen.library loads during a test, in order."""
    import casadi as ca

    from flexsim.codegen import library as codegen

    loaded: list[str] = []
    real_external = codegen.ca.external

    def external(name: str, path: str) -> ca.Function:
        loaded.append(path)
        return real_external(name, path)

    monkeypatch.setattr(codegen.ca, "external", external)
    return loaded


#: every process the tests start inherits this mark (children of children and orphans too),
#: so the check after the last test finds what they left running
RUN_MARK = f"FLEXSIM_TEST_RUN={os.getpid()}"
os.environ["FLEXSIM_TEST_RUN"] = str(os.getpid())


def _left_running() -> list[str]:
    """The command lines of the processes, other than this one, that carry this test run's
    mark (Linux: read from /proc); multiprocessing's resource tracker belongs to this
    interpreter and ends with it."""
    from pathlib import Path as _P

    mark = RUN_MARK.encode() + b"\0"
    out = []
    for proc in _P("/proc").glob("[0-9]*"):
        if int(proc.name) == os.getpid():
            continue
        try:
            if mark not in proc.joinpath("environ").read_bytes():
                continue
            state = proc.joinpath("stat").read_text().rsplit(")", 1)[1].split()[0]
            cmd = proc.joinpath("cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if state != "Z" and "multiprocessing.resource_tracker" not in cmd:
            out.append(cmd)
    return out


@pytest.fixture(scope="session", autouse=True)
def no_process_left_behind() -> Iterator[None]:
    """The suite leaves no process running: a viewer, a pool worker or a command a test
    started is ended by that test (checked once, after the last test, with a grace period for
    processes on their way out)."""
    import sys
    import time

    yield
    if not sys.platform.startswith("linux"):
        return
    deadline = time.monotonic() + 10.0
    while (left := _left_running()) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not left, f"the tests left processes running: {left}"

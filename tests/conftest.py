"""Shared fixtures: the default parameters and reduced model, built once per session."""

from __future__ import annotations

import os

import pytest

# The suite compiles the planners' large point libraries at -O0 without the -O1 copy a run
# otherwise starts in the background (minutes of CPU on a 2-core CI machine); the tests of
# that tiering set the variable themselves.
os.environ.setdefault("FLEXSIM_CODEGEN_OPT", "0")

from flexsim.params import RobotParams, load_params
from flexsim.path import Path
from flexsim.reduced import ReducedModel, build_reduced_model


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
    """The paths of the compiled libraries flexsim.codegen loads during a test, in order."""
    import casadi as ca

    from flexsim import codegen

    loaded: list[str] = []
    real_external = codegen.ca.external

    def external(name: str, path: str) -> ca.Function:
        loaded.append(path)
        return real_external(name, path)

    monkeypatch.setattr(codegen.ca, "external", external)
    return loaded

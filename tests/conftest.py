"""Shared fixtures: the default parameters and reduced model, built once per session."""

from __future__ import annotations

import pytest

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

"""Types of the lazy exports of :mod:`flexsim.experiments` (tests/test_stubs.py)."""

from flexsim.experiments.common import Context as Context
from flexsim.experiments.mismatch import StudyConfig as StudyConfig
from flexsim.experiments.mismatch import run_study as run_study
from flexsim.experiments.registry import EXPERIMENTS as EXPERIMENTS
from flexsim.experiments.registry import run_experiment as run_experiment

__all__: list[str]

"""The four paper cases and the planned-trajectory cache (key, hit, miss, corrupt file)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

import flexsim.planners.cases as cases
from flexsim.model.params import with_overrides
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.path import Path as FlexPath
from flexsim.planners.cases import Case, cache_key, cached_case_trajectory
from flexsim.planners.polynomial import polynomial_trajectory
from flexsim.planners.problem import PlannerOptions


def test_case_names() -> None:
    assert Case.parse("ptptom_none") == Case("ptptom", False)
    assert Case("pctom", True).name == "pctom_elastic"
    with pytest.raises(ValueError, match="unknown case 'pctom_soft'; valid: pctom_elastic"):
        Case.parse("pctom_soft")


def test_cache_key_changes_with_what_the_plan_depends_on(model: ReducedModel) -> None:
    base = cache_key(model, "pctom_elastic", PlannerOptions(N=50))
    assert base == cache_key(model, "pctom_elastic", PlannerOptions(N=50))
    assert base != cache_key(model, "pctom_none", PlannerOptions(N=50))
    assert base != cache_key(model, "pctom_elastic", PlannerOptions(N=100))
    assert base != cache_key(model, "pctom_elastic", PlannerOptions(N=50, regularization=0.0))
    heavier = build_reduced_model(with_overrides(model.params, {"payload.mass": 1.0}))
    assert base != cache_key(heavier, "pctom_elastic", PlannerOptions(N=50))


@pytest.fixture
def fake_planner(model: ReducedModel, monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Replace the optimiser by the degree-9 polynomial (the cache logic is what is tested)."""
    calls: list[str] = []
    traj = polynomial_trajectory(model, FlexPath.from_params(model.params), 1.0)

    def plan(
        model: ReducedModel, case: Any, options: Any, progress: Any = None, warm_start: Any = None
    ) -> Any:
        calls.append(str(case))
        return SimpleNamespace(
            trajectory=traj,
            t_e=1.0,
            info=SimpleNamespace(iterations=0, build_s=0.0, solve_s=0.0),
            summary=lambda: {"t_e": 1.0, "iterations": 0},
        )

    monkeypatch.setattr(cases, "plan_case", plan)
    return calls


def test_second_call_hits_the_cache(
    model: ReducedModel, fake_planner: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    opts = PlannerOptions(N=50)
    t1, hit1 = cached_case_trajectory(model, "ptptom_none", opts)
    t2, hit2 = cached_case_trajectory(model, "ptptom_none", opts)
    assert (hit1, hit2) == (False, True) and fake_planner == ["ptptom_none"]
    assert t2.meta["case"] == "ptptom_none"
    assert t2.q_A.tobytes() == t1.q_A.tobytes()
    cached_case_trajectory(model, "ptptom_none", opts, use_cache=False)
    assert len(fake_planner) == 2
    assert not list(tmp_path.rglob(".*.tmp"))


def test_corrupt_cache_file_is_replanned(
    model: ReducedModel, fake_planner: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    opts = PlannerOptions(N=50)
    cached_case_trajectory(model, "pctom_none", opts)
    (f,) = (tmp_path / "plans").glob("pctom_none-*.npz")
    f.write_bytes(b"not a zip file")
    _, hit = cached_case_trajectory(model, "pctom_none", opts)
    assert not hit and len(fake_planner) == 2
    _, hit = cached_case_trajectory(model, "pctom_none", opts)
    assert hit

"""Time-optimal planners (eqs. 29, 31), the TOPP-RA baseline and the chain splines."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np
import pytest

from flexsim.infra.errors import InputError
from flexsim.model.params import RobotParams, with_overrides
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.chain import ChainSpline
from flexsim.motion.path import Path
from flexsim.planners import points, solve, transcription
from flexsim.planners.bounds import plan_limits
from flexsim.planners.pctom import pctom_problem, plan_pctom
from flexsim.planners.plan_meta import PlanMeta
from flexsim.planners.points import BOUND_NAMES
from flexsim.planners.polynomial import polynomial_trajectory
from flexsim.planners.problem import (
    InfeasibleProblemError,
    PlannerOptions,
    PlanningError,
    SolveStatus,
)
from flexsim.planners.ptptom import plan_ptptom, ptptom_problem
from flexsim.planners.results import PlanResult, chattering
from flexsim.planners.toppra_baseline import plan_toppra

N_FAST = 50  # the fast suite's grid; the default N runs in the slow tests


@pytest.fixture(scope="module")
def ends(model: ReducedModel, params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    kin = model.kinematics
    return kin.ik(params.path.start), kin.ik(params.path.end)


@pytest.fixture(scope="module")
def fast_plans(
    model: ReducedModel, line: Path, ends: tuple[np.ndarray, np.ndarray]
) -> dict[str, PlanResult]:
    out = {}
    for elastic in (True, False):
        opts = PlannerOptions(N=N_FAST, elastic_limits=elastic)
        tag = "elastic" if elastic else "none"
        out[f"pctom_{tag}"] = plan_pctom(model, line, opts)
        out[f"ptptom_{tag}"] = plan_ptptom(model, opts, start_q=ends[0], end_q=ends[1])
    return out


@pytest.mark.parametrize("case", ["pctom_elastic", "ptptom_none"])
def test_a_plans_meta_reads_as_its_plan_meta(
    model: ReducedModel, fast_plans: dict[str, PlanResult], case: str
) -> None:
    """What re-timing and the plan families read of a plan is what it was planned with."""
    res = fast_plans[case]
    meta = PlanMeta.of(res.trajectory)
    assert meta.kind == res.kind == case.split("_")[0]
    assert meta.elastic_limits is res.options.elastic_limits
    assert meta.N == res.info.N == N_FAST and meta.regularization == res.options.regularization
    assert meta.violations_pct == res.violations_pct and meta.shaper is None
    assert meta.solver == "ipopt" and meta.solver_fallback is None and meta.mode_aware is None
    limits = plan_limits(model, res.options)
    assert set(meta.bounds()) <= set(limits)
    for name, bound in meta.bounds().items():
        np.testing.assert_array_equal(bound, np.asarray(limits[name], dtype=float))


def test_plan_meta_names_what_a_trajectory_that_is_not_a_plan_lacks(
    model: ReducedModel, line: Path
) -> None:
    poly = polynomial_trajectory(model, line, 1.0)
    with pytest.raises(InputError, match=r"re-timing needs a planned trajectory.*'limits'"):
        PlanMeta.of(poly, purpose="re-timing")


def test_chain_spline_is_exact() -> None:
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(4, 2))
    spl = ChainSpline.from_controls(1.3, x0, rng.normal(size=(13, 2)))
    h = 1e-6
    t = np.linspace(0.01, 1.29, 50)
    d = spl.derivatives(t)
    for j in range(4):
        fd = (spl.derivatives(t + h)[j] - spl.derivatives(t - h)[j]) / (2 * h)
        np.testing.assert_allclose(d[j + 1], fd, atol=1e-5 * (1 + np.abs(d[j + 1]).max()))
    # continuity of x..x''' at the knots, the control constant inside each interval
    k = spl.knots[1:-1]
    left, right = spl.derivatives(k - 1e-12), spl.derivatives(k + 1e-12)
    np.testing.assert_allclose(left[:4], right[:4], atol=1e-9)
    np.testing.assert_allclose(spl.derivatives([0.0])[:4, 0], x0, atol=1e-15)


@pytest.mark.parametrize("d", [1, 3])
def test_transcription_maps_sample_the_chain_exactly(d: int) -> None:
    """The dynamics rows hold for an exact chain, and the point map gives its normalised
    derivatives at the nodes and mid-points, the duration and both controls of each node."""
    rng = np.random.default_rng(d)
    N, T, T_guess = 9, 0.8, 0.5
    scale = rng.uniform(0.5, 2.0, size=(5, d))
    spl = ChainSpline.from_controls(T, rng.normal(size=(4, d)), rng.normal(size=(N, d)))
    powers = T ** np.arange(5)[:, None, None]

    def normalised(tau: np.ndarray) -> np.ndarray:
        return spl.derivatives(tau * T) * powers  # (5, n, d)

    sn = normalised(np.linspace(0.0, 1.0, N + 1))
    grid = transcription.Grid(d, N, scale, T_guess)
    S = (sn[:4] / scale[:4, None, :]).transpose(0, 2, 1).reshape(4 * d, N + 1)
    v = spl.u * T**4  # normalised control per interval (N, d)
    w = grid.join(T / T_guess, S, (v / scale[4]).T)
    D, b = grid.linear_constraints(sn[:4, 0], sn[:4, -1])
    np.testing.assert_allclose(np.asarray(D @ ca.DM(w) - b).ravel(), 0.0, atol=1e-12)
    U = (grid.point_map() @ w).reshape(2 * N + 1, 6 * d + 1)
    mid = normalised((np.arange(N) + 0.5) / N)
    k = np.arange(N)
    expect_s = np.concatenate([sn[:4, :N], mid[:4], sn[:4, N:]], axis=1)  # (4, 2N+1, d)
    control = np.concatenate([v, v, v[-1:]])
    left = np.concatenate([v[np.maximum(k - 1, 0)], v, v[-1:]])
    for j in range(4):
        np.testing.assert_allclose(U[:, j * d : (j + 1) * d], expect_s[j], atol=1e-12)
    np.testing.assert_allclose(U[:, 4 * d : 5 * d], control, atol=1e-12)
    np.testing.assert_allclose(U[:, 5 * d], T, atol=1e-15)
    np.testing.assert_allclose(U[:, 5 * d + 1 :], left, atol=1e-12)


def _check_solution(res: PlanResult) -> None:
    assert res.info.ipopt_status == "Solve_Succeeded"
    assert max(res.violations_pct.values()) <= 1.0, res.violations_pct
    assert res.boundary_error < 1e-8
    tr = res.trajectory
    np.testing.assert_allclose(np.diff(tr.t)[:-1], 4e-4, atol=1e-9)  # the last sample is t_e
    assert 0 < np.diff(tr.t)[-1] <= 4e-4 + 1e-12
    assert tr.t[-1] == pytest.approx(res.t_e, abs=1e-12)
    for k in ("dq_A", "ddq_A", "d3q_A"):
        np.testing.assert_allclose(getattr(tr, k)[[0, -1]], 0.0, atol=1e-8)


@pytest.mark.parametrize("case", ["pctom_elastic", "pctom_none", "ptptom_elastic", "ptptom_none"])
def test_solutions_meet_every_bound(fast_plans: dict[str, PlanResult], case: str) -> None:
    res = fast_plans[case]
    _check_solution(res)
    if case.startswith("pctom"):
        assert res.path_deviation_m < 1e-6
        assert np.all(res.trajectory.sigma[:, 1] >= -1e-9)  # dsigma >= 0


def test_elastic_bounds_cost_time_and_ptptom_is_faster(fast_plans: dict[str, PlanResult]) -> None:
    t = {k: v.t_e for k, v in fast_plans.items()}
    assert t["pctom_elastic"] > t["pctom_none"]
    assert t["ptptom_elastic"] > t["ptptom_none"]
    assert t["ptptom_elastic"] < t["pctom_elastic"]
    # the elastic bounds are what is active with them: Q_A or dQ_A at their limit
    v = fast_plans["pctom_elastic"].violations_pct
    assert max(v["Q_A"], v["dQ_A"]) > -1.0
    # and without them both are exceeded (the paper's figures 13 and 15)
    tr = fast_plans["pctom_none"].trajectory
    assert np.max(np.abs(tr.dQ_A)) > 1200.0


def test_warm_start_converges_fast(
    model: ReducedModel, line: Path, fast_plans: dict[str, PlanResult]
) -> None:
    ref = fast_plans["pctom_elastic"]
    res = plan_pctom(model, line, ref.options, warm_start=ref)
    assert res.t_e == pytest.approx(ref.t_e, rel=1e-4)  # singular arcs: a flat optimum
    assert res.info.iterations < ref.info.iterations


def test_warm_start_on_a_changed_bound(
    model: ReducedModel, line: Path, fast_plans: dict[str, PlanResult]
) -> None:
    """The use of a warm start: a 2.7 % tighter Q_A bound, from the earlier solution, reaches
    the changed problem's optimum. (Fewer iterations than cold at N = 200, 19-21 vs 25-26; at
    this test's N = 50 about the same, so only the optimum is asserted.)"""
    tighter = build_reduced_model(with_overrides(model.params, {"limits.Q_A": [180.0] * 3}))
    ref = fast_plans["pctom_elastic"]
    cold = plan_pctom(tighter, line, ref.options)
    warm = plan_pctom(tighter, line, ref.options, warm_start=ref)
    assert warm.t_e == pytest.approx(cold.t_e, rel=1e-4) and cold.t_e > ref.t_e
    _check_solution(warm)


def _tighter(model: ReducedModel) -> ReducedModel:
    return build_reduced_model(with_overrides(model.params, {"limits.Q_A": [180.0] * 3}))


@pytest.fixture(scope="module")
def warm_every_row(
    model: ReducedModel, ends: tuple[np.ndarray, np.ndarray], fast_plans: dict[str, PlanResult]
) -> PlanResult:
    """The reference of the screening tests: the 180 N m warm start with every row."""
    ref = fast_plans["ptptom_elastic"]
    options = replace(ref.options, screen_margin=None)
    return plan_ptptom(_tighter(model), options, start_q=ends[0], end_q=ends[1], warm_start=ref)


def test_screened_warm_start_reaches_the_full_optimum(
    model: ReducedModel,
    ends: tuple[np.ndarray, np.ndarray],
    fast_plans: dict[str, PlanResult],
    warm_every_row: PlanResult,
) -> None:
    """A warm start solves with the rows near their bounds only (PlannerOptions.screen_margin):
    same optimum as with every row, in a smaller NLP, and every row holds."""
    ref = fast_plans["ptptom_elastic"]
    tighter = _tighter(model)
    screened = plan_ptptom(tighter, ref.options, start_q=ends[0], end_q=ends[1], warm_start=ref)
    every = warm_every_row
    rows = [r.trajectory.meta["screen"] for r in (screened, every)]
    assert len(rows[0]) == 1 and len(rows[1]) == 1  # one round each
    assert rows[0][0]["rows"] < 0.8 * rows[1][0]["rows"]
    assert screened.t_e == pytest.approx(every.t_e, rel=1e-6)
    _check_solution(screened)


def test_screening_adds_a_row_it_left_out_and_that_binds(
    model: ReducedModel,
    ends: tuple[np.ndarray, np.ndarray],
    fast_plans: dict[str, PlanResult],
    warm_every_row: PlanResult,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A first round that leaves out rows that bind at the optimum (here: every Q_A row, which
    the tighter bound makes active) is caught by the check of every row and solved again with
    every row."""
    original = transcription.Rows.near
    calls: list[int] = []
    qa = BOUND_NAMES.index("Q_A")

    def near(self: Any, values: np.ndarray, margin: float) -> np.ndarray:
        out = original(self, values, margin)
        calls.append(out.size)
        if len(calls) == 1:
            in_point = (out - self.n_lin) % self.m
            out = out[(out < self.n_lin) | (in_point < 3 * qa) | (in_point >= 3 * qa + 3)]
        return out

    monkeypatch.setattr(transcription.Rows, "near", near)
    ref = fast_plans["ptptom_elastic"]
    tighter = _tighter(model)
    res = plan_ptptom(tighter, ref.options, start_q=ends[0], end_q=ends[1], warm_start=ref)
    rounds = res.trajectory.meta["screen"]
    assert len(rounds) == 2 and len(calls) == 1
    assert res.info.iterations == sum(r["iterations"] for r in rounds)
    every = warm_every_row
    assert rounds[1]["rows"] == every.trajectory.meta["screen"][0]["rows"] > rounds[0]["rows"]
    assert res.t_e == pytest.approx(every.t_e, rel=1e-6)
    _check_solution(res)


def test_a_failed_screened_round_is_solved_again_with_every_row(
    model: ReducedModel,
    ends: tuple[np.ndarray, np.ndarray],
    fast_plans: dict[str, PlanResult],
    warm_every_row: PlanResult,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    original = solve.nlp_solver
    calls: list[int] = []

    def solver(*args: Any, **kw: Any) -> Any:
        calls.append(1)
        if len(calls) == 1:  # the screened round stops after 2 iterations
            args = (*args[:6], replace(args[6], max_iter=2), *args[7:])
        return original(*args, **kw)

    monkeypatch.setattr(solve, "nlp_solver", solver)
    ref = fast_plans["ptptom_elastic"]
    tighter = _tighter(model)
    res = plan_ptptom(tighter, ref.options, start_q=ends[0], end_q=ends[1], warm_start=ref)
    rounds = res.trajectory.meta["screen"]
    assert [r["status"] for r in rounds] == ["Maximum_Iterations_Exceeded", "Solve_Succeeded"]
    assert (
        rounds[0]["rows"] < rounds[1]["rows"] and res.info.iterations == 2 + rounds[1]["iterations"]
    )
    every = warm_every_row
    assert rounds[1]["rows"] == every.trajectory.meta["screen"][0]["rows"]
    assert res.t_e == pytest.approx(every.t_e, rel=1e-9)
    _check_solution(res)


def test_a_warm_start_from_another_nlp_starts_cold(
    model: ReducedModel, line: Path, fast_plans: dict[str, PlanResult]
) -> None:
    """Without the elastic bounds the NLP has other rows: its solution is no warm start for
    the problem with them (it took 4-6x the cold iterations), so the solve starts cold."""
    ref = fast_plans["pctom_elastic"]
    res = plan_pctom(model, line, ref.options, warm_start=fast_plans["pctom_none"])
    assert res.info.iterations == ref.info.iterations and res.t_e == pytest.approx(
        ref.t_e, rel=1e-12
    )


def test_compiled_rows_do_not_depend_on_the_bounds(
    model: ReducedModel, line: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Changing a bound reuses the compiled point library; changing the robot does not."""

    keys: list[str] = []

    class Looked(Exception):
        pass

    def spy(name: str, key: str, *args: Any, **kw: Any) -> Any:
        keys.append(key)
        raise Looked  # the key is all this test needs: nothing is built or compiled

    monkeypatch.setattr(points, "cached_library", spy)
    problem = pctom_problem(line)
    for overrides in ({}, {"limits.Q_A": [100.0] * 3}, {"drives.gear_stiffness": [9e3] * 3}):
        m = build_reduced_model(with_overrides(model.params, overrides))
        with pytest.raises(Looked):
            points.point_type_for(problem, m)
    assert keys[0] == keys[1] != keys[2]


def test_a_new_motion_compiles_nothing(
    model: ReducedModel, line: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Another line, or the paper's line under other end points in the parameter file, looks
    up the same point library for PCTOM and PTPTOM: the motion is an input of its rows."""
    keys: list[str] = []

    class Looked(Exception):
        pass

    def spy(name: str, key: str, *args: Any, **kw: Any) -> Any:
        keys.append(key)
        raise Looked

    monkeypatch.setattr(points, "cached_library", spy)
    other = Path.line([1.2, -0.6, -0.3], [1.0, 0.9, 0.5], model.kinematics)
    moved = build_reduced_model(with_overrides(model.params, {"path.start": [1.3, 0.0, 0.2]}))
    for m, p in ((model, line), (model, other), (moved, other)):
        for problem in (pctom_problem(p), ptptom_problem([0.1, 0.2, -1.0], [0.5, 0.4, -0.8])):
            with pytest.raises(Looked):
                points.point_type_for(problem, m)
    assert len(set(keys[0::2])) == 1 and len(set(keys[1::2])) == 1
    # a path that is no line of the family is compiled into its rows: its own library
    fixed = replace(other, family=None, family_values=None)
    with pytest.raises(Looked):
        points.point_type_for(pctom_problem(fixed), model)
    assert keys[-1] != keys[0]


@pytest.mark.slow
def test_a_line_as_input_gives_the_plan_of_the_line_compiled_in(model: ReducedModel) -> None:
    """The line's end points as parameters of the rows (a new motion compiles nothing) give
    the same plan as the rows with the line compiled into them (CasADi's VM for both)."""
    vm = replace(model, compiled=False, _shared={})
    family = Path.line([1.2, -0.6, -0.3], [1.0, 0.9, 0.5], vm.kinematics)
    fixed = replace(family, family=None, family_values=None)
    opts = PlannerOptions(N=20)
    a, b = plan_pctom(vm, family, opts), plan_pctom(vm, fixed, opts)
    assert a.t_e == pytest.approx(b.t_e, rel=1e-9)
    assert a.info.iterations == b.info.iterations


def test_toppra_baseline_is_faster_but_violates_higher_orders(
    model: ReducedModel, line: Path, fast_plans: dict[str, PlanResult]
) -> None:
    tp = plan_toppra(model, line, elastic_limits=True)
    assert tp.t_e < fast_plans["pctom_elastic"].t_e
    assert tp.violations_pct["dq_M"] <= 0.5 and tp.violations_pct["Q_A"] <= 1.0
    assert tp.violations_pct["d3q_A"] > 100.0 and tp.violations_pct["dQ_A"] > 100.0


def test_bound_below_gravity_is_infeasible(params: RobotParams, line: Path) -> None:
    p = with_overrides(params, {"limits.Q_A": [185.0, 50.0, 185.0]})
    with pytest.raises(InfeasibleProblemError, match=r"\|Q_A\[1\]\| <= 50 .* sigma = 0\.\d+"):
        plan_pctom(build_reduced_model(p), line, PlannerOptions(N=N_FAST))


def test_equal_end_points(model: ReducedModel, ends: tuple[np.ndarray, np.ndarray]) -> None:
    with pytest.raises(ValueError, match="end points are equal"):
        plan_ptptom(model, start_q=ends[0], end_q=ends[0])


def test_not_converging_names_status_and_constraint(model: ReducedModel, line: Path) -> None:
    with pytest.raises(
        PlanningError,
        match=r"Maximum_Iterations_Exceeded \(stopped at the "
        r"iteration .+\) after 3 iterations; most violated "
        r"constraint .+ by ",
    ) as e:
        plan_pctom(model, line, PlannerOptions(N=N_FAST, max_iter=3))
    assert e.value.status is SolveStatus.MAX_ITERATIONS
    assert SolveStatus.from_ipopt("Solve_Succeeded") is SolveStatus.SOLVED
    assert SolveStatus.from_ipopt("Something_New") is SolveStatus.OTHER


def test_bad_options() -> None:
    with pytest.raises(ValueError, match=r"N must be an integer in \[4, 5000\]"):
        PlannerOptions(N=2)
    with pytest.raises(ValueError, match="regularization must be >= 0"):
        PlannerOptions(regularization=-1.0)
    with pytest.raises(ValueError, match=r"screen_margin must be > 0 or None, got 0\.0"):
        PlannerOptions(screen_margin=0.0)


# At the default N = 200 the four solves take 1-3 s each, so they run in the fast set
@pytest.mark.slow
@pytest.mark.parametrize("kind", ["pctom", "ptptom"])
@pytest.mark.parametrize("elastic", [True, False])
def test_default_grid(
    model: ReducedModel, line: Path, ends: tuple[np.ndarray, np.ndarray], kind: str, elastic: bool
) -> None:
    opts = PlannerOptions(elastic_limits=elastic)
    res = (
        plan_pctom(model, line, opts)
        if kind == "pctom"
        else plan_ptptom(model, opts, start_q=ends[0], end_q=ends[1])
    )
    _check_solution(res)


def test_regularization_costs_little_time_and_bounds_chattering(
    model: ReducedModel, line: Path, fast_plans: dict[str, PlanResult]
) -> None:
    ref = fast_plans["pctom_elastic"]  # default regularization
    bare = plan_pctom(model, line, PlannerOptions(N=N_FAST, regularization=0.0))
    assert abs(ref.t_e - bare.t_e) / bare.t_e < 1e-3  # < 0.1 % of t_e
    ch = chattering(model, ref)
    assert ch["active_intervals"] > N_FAST // 2  # the elastic bounds shape most of the motion
    # a chattering control flips the sign of its variation at nearly every interval
    assert ch["sign_changes"] < 0.5 * ch["active_intervals"] * ch["components"]


def test_mesh_refinement_reaches_the_same_optimum(
    model: ReducedModel, line: Path, fast_plans: dict[str, PlanResult]
) -> None:
    ref = fast_plans["pctom_elastic"]
    res = plan_pctom(model, line, PlannerOptions(N=N_FAST, coarse_N=25))
    assert res.t_e == pytest.approx(ref.t_e, rel=1e-4)
    _check_solution(res)


def test_the_ends_of_a_motion_are_said_explicitly(model: ReducedModel) -> None:
    """PTPTOM's ends as TCP points plan exactly the motion of their IK's link angles; an end
    given both ways or not at all, options in the end points' place, a PCTOM path that is not
    a Path: each a TypeError naming what to give; a point out of reach names itself."""
    from flexsim.model.kinematics import UnreachableError
    from flexsim.motion.path import Path

    opts = PlannerOptions(N=20)
    a, b = np.array([1.3, -0.3, -0.4]), np.array([1.2, 0.8, 0.4])
    by_tcp = plan_ptptom(model, opts, start_tcp=a, end_tcp=b)
    q0, q1 = model.kinematics.ik(np.stack([a, b]))
    by_q = plan_ptptom(model, opts, start_q=q0, end_q=q1)
    assert by_tcp.t_e == by_q.t_e
    np.testing.assert_array_equal(by_tcp.trajectory.q_A, by_q.trajectory.q_A)
    with pytest.raises(TypeError, match=r"start_q= .* or start_tcp= .*got both"):
        plan_ptptom(model, opts, start_q=q0, start_tcp=a, end_q=q1)
    with pytest.raises(TypeError, match=r"end_q= .* or end_tcp= .*got neither"):
        plan_ptptom(model, opts, start_q=q0)
    with pytest.raises(TypeError, match="options must be PlannerOptions, got ndarray"):
        plan_ptptom(model, q0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"start_q .* three finite numbers"):
        plan_ptptom(model, opts, start_q=[0.1, 0.2], end_q=q1)
    with pytest.raises(UnreachableError):
        plan_ptptom(model, opts, start_tcp=[5.0, 0.0, 0.0], end_tcp=b)
    line = plan_pctom(model, options=opts, start_tcp=a, end_tcp=b)
    assert line.t_e == plan_pctom(model, Path.line(a, b, model.kinematics), opts).t_e
    with pytest.raises(TypeError, match=r"path must be a flexsim.motion.path.Path, got ndarray"):
        plan_pctom(model, a, opts)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="got both a path and TCP points"):
        plan_pctom(model, Path.line(a, b, model.kinematics), opts, start_tcp=a, end_tcp=b)
    with pytest.raises(TypeError, match="got neither"):
        plan_pctom(model, None, opts)

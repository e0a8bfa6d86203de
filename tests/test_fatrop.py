"""FATROP on the stage-wise NLP (flexsim.planners.stagewise): the layout is the IPOPT NLP's, and
both solvers reach the same plan."""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.motion.shaping import make_shaper
from flexsim.planners import PlannerOptions
from flexsim.planners.cases import Case, plan_case
from flexsim.planners.problems import ptptom_problem
from flexsim.planners.stagewise import stage_layout
from flexsim.planners.transcription import Grid, row_bounds


def _layout(model, N=12):
    from flexsim.planners.bounds import bound_names, plan_limits
    from flexsim.planners.points import point_type_for

    params = model.params
    problem = ptptom_problem(*model.kinematics.ik(np.stack([params.path.start, params.path.end])))
    options = PlannerOptions(N=N)
    limits = plan_limits(model, options)
    full = point_type_for(problem, model).with_limits(limits)
    grid = Grid(problem.d, N, problem.scale, 0.7)
    rows = row_bounds(full, bound_names(options, limits), grid, problem.jerk_is_state)
    P = grid.point_map()
    lay = stage_layout(grid, P, problem.x_start, problem.x_end, rows, rows.bounded)
    return problem, grid, P, rows, lay


def test_stage_layout_reads_the_same_points_and_dynamics(model):
    """For any decision vector w: the stage-wise vector gives every point the same inputs, the
    chain's dynamics rows the same residuals (with the sign FATROP needs) and the added states'
    rows (T_(k+1) = T_k, P_(k+1) = V_k) hold exactly; w comes back unchanged."""
    problem, grid, P, rows, lay = _layout(model)
    w = np.random.default_rng(0).normal(size=grid.nw)
    z = lay.to_z(w)
    np.testing.assert_array_equal(lay.to_w(z), w)
    np.testing.assert_allclose(lay.P @ z, P @ w, rtol=0, atol=1e-12)
    D, b = grid.linear_constraints(problem.x_start, problem.x_end)
    from flexsim.planners.transcription import to_scipy

    r_w = to_scipy(D) @ w - np.asarray(b).ravel()
    r_z = lay.D @ z - lay.b
    ix, d, N = lay.index, grid.d, grid.N
    starts = np.concatenate([[0], np.cumsum([ix.nx * (k < N) + ng for k, ng in enumerate(lay.ng)])])
    for k in range(N):
        s = starts[k]
        # IPOPT's rows of interval k: A S_k + B V_k - S_(k+1); FATROP's: S_(k+1) - (...)
        np.testing.assert_allclose(
            r_z[s : s + 4 * d], -r_w[k * 4 * d : (k + 1) * 4 * d], atol=1e-12
        )
        np.testing.assert_allclose(r_z[s + 4 * d : s + ix.nx], 0.0, atol=1e-12)
    # rest conditions: the same residuals
    n_dyn = 4 * d * N
    first0 = starts[0] + ix.nx
    np.testing.assert_allclose(r_z[first0 : first0 + 4 * d], r_w[n_dyn : n_dyn + 4 * d], atol=1e-12)
    np.testing.assert_allclose(r_z[starts[N] : starts[N] + 4 * d], r_w[n_dyn + 4 * d :], atol=1e-12)
    # every kept bound row once, with its bounds
    kept = lay.row_of[lay.row_of >= 0]
    assert np.unique(kept).size == kept.size == rows.bounded.size - grid.n_lin


def test_every_row_of_a_stage_depends_on_that_stage_only(model):
    """FATROP's condition: a row of stage k reads x_k, u_k (and its dynamics rows x_(k+1))."""
    _, grid, _, _, lay = _layout(model)
    ix = lay.index
    width = ix.nx + ix.nu
    nzs = lay.D.tocoo()
    starts = np.concatenate(
        [[0], np.cumsum([ix.nx * (k < grid.N) + ng for k, ng in enumerate(lay.ng)])]
    )
    stage_of_row = np.searchsorted(starts, np.arange(lay.lb.size), side="right") - 1
    stage_of_col = nzs.col // width
    dyn = (nzs.row - starts[stage_of_row[nzs.row]]) < ix.nx
    dyn &= stage_of_row[nzs.row] < grid.N
    own = stage_of_col == stage_of_row[nzs.row]
    ok = own | (dyn & (stage_of_col == stage_of_row[nzs.row] + 1))
    assert ok.all()
    # the points: each reads the variables of one stage
    pts = lay.P.tocoo()
    nu_pt = 6 * grid.d + 1
    stage_pt = np.concatenate([np.arange(grid.N), np.arange(grid.N), [grid.N]])
    assert np.all(pts.col // width == stage_pt[pts.row // nu_pt])


@pytest.mark.parametrize("kind", ["pctom", pytest.param("ptptom", marks=pytest.mark.slow)])
@pytest.mark.parametrize("elastic", [True, False])
def test_fatrop_and_ipopt_reach_the_same_plan(model, kind, elastic):
    """Same optimum (t_e within 1e-5 relative) and the same dense-sample check."""
    case = Case(kind, elastic)
    ref = plan_case(model, case, PlannerOptions(N=60))
    fat = plan_case(model, case, PlannerOptions(N=60, solver="fatrop"))
    assert fat.trajectory.meta["solver"] == "fatrop"
    assert fat.trajectory.meta["solver_fallback"] is None
    assert ref.trajectory.meta["solver"] == "ipopt"
    assert abs(fat.t_e / ref.t_e - 1.0) < 1e-5
    for name, v in ref.violations_pct.items():
        assert fat.violations_pct[name] == pytest.approx(v, abs=0.05), name


def test_a_failed_fatrop_solve_is_solved_with_ipopt_and_says_so(model):
    ref = plan_case(model, Case("pctom", True), PlannerOptions(N=40))
    res = plan_case(
        model, Case("pctom", True), PlannerOptions(N=40, solver="fatrop", fatrop={"max_iter": 2})
    )
    assert res.trajectory.meta["solver"] == "ipopt"
    assert "FATROP did not converge" in res.trajectory.meta["solver_fallback"]
    assert res.t_e == pytest.approx(ref.t_e, rel=1e-9)


@pytest.mark.slow
def test_a_shaped_plan_is_solved_with_ipopt_and_says_why(model):
    shaper = make_shaper("zv", [6.0], 0.0)
    res = plan_case(
        model, Case("ptptom", True), PlannerOptions(N=60, solver="fatrop", shaper=shaper)
    )
    assert res.trajectory.meta["solver"] == "ipopt"
    assert "stage-wise" in res.trajectory.meta["solver_fallback"]
    # the whole plan is IPOPT's, its unshaped duration estimate too
    ref = plan_case(model, Case("ptptom", True), PlannerOptions(N=60, shaper=shaper))
    assert (res.t_e, res.info.iterations) == (ref.t_e, ref.info.iterations)


def test_an_unknown_solver_is_refused_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"ipopt, fatrop.*'knitro'"):
        PlannerOptions(solver="knitro")


def test_a_fatrop_plan_warm_starts_ipopt_from_its_primal_point(model):
    """FATROP's multipliers follow its own convention: an IPOPT warm start takes the point."""
    case = Case("pctom", True)
    fat = plan_case(model, case, PlannerOptions(N=40, solver="fatrop"))
    assert fat.info.solution["solver"] == "fatrop"
    ref = plan_case(model, case, PlannerOptions(N=40))
    warm = plan_case(model, case, PlannerOptions(N=40), warm_start=fat)
    assert warm.trajectory.meta["solver"] == "ipopt"
    assert warm.t_e == pytest.approx(ref.t_e, rel=1e-7)

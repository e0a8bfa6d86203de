"""Solving a transcribed problem with IPOPT: the initial point, warm starts and screening.

Warm start: from an earlier solution of the same NLP (:func:`usable_warm_start`), primal and
dual, with only the bound rows near their bounds there (``PlannerOptions.screen_margin``; a
smaller KKT system for IPOPT and MUMPS, which were half of an iteration's time), every row
checked at the solution (:func:`solve`).
"""

from __future__ import annotations

import hashlib
import logging
import signal
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.model.reduced import ReducedModel
from flexsim.motion.chain import ChainSpline
from flexsim.planners.bounds import bound_names, plan_limits
from flexsim.planners.nlp import fatrop_solver, nlp_solver
from flexsim.planners.points import CORNER, PointType, point_type_for
from flexsim.planners.problem import (
    PlannerOptions,
    PlanningError,
    SolveStatus,
    TimeOptimalProblem,
)
from flexsim.planners.results import PlanResult
from flexsim.planners.solveinfo import SolveInfo
from flexsim.planners.stagewise import StageLayout, stage_layout
from flexsim.planners.transcription import Grid, describe_row, row_bounds, row_values

__all__ = ["solve", "usable_warm_start"]

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def usable_warm_start(
    warm_start: PlanResult | None,
    kind: str,
    options: PlannerOptions,
    names: Sequence[str] | None = None,
) -> PlanResult | None:
    """``warm_start`` if it solved the same NLP (problem kind, N, the bounds in use ``names``,
    the shaper), else None (the solve starts cold, and its duration guess is not taken from the
    other problem). See :func:`_initial_point` for what a warm start from another NLP cost."""
    if warm_start is None:
        return None
    o = warm_start.options
    used = set(warm_start.trajectory.meta.get("limits") or ())
    same_bounds = names is None or used == set(names)
    same_shaper = (o.shaper is None and options.shaper is None) or (
        o.shaper is not None
        and options.shaper is not None
        and o.shaper.describe() == options.shaper.describe()
    )
    if (
        warm_start.kind == kind
        and o.N == options.N
        and o.elastic_limits == options.elastic_limits
        and same_bounds
        and same_shaper
    ):
        return warm_start
    log.info(
        "%s: the warm start is of another problem (%s, N = %d, elastic bounds %s): starting cold",
        kind,
        warm_start.kind,
        o.N,
        o.elastic_limits,
    )
    return None


def _initial_point(
    problem: TimeOptimalProblem,
    grid: Grid,
    bounded: IntArray,
    warm_start: PlanResult | None,
    initial: ChainSpline | None,
) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    """(x0, lam_g0 over all rows, lam_x0): the earlier solution if it is of the same NLP (grid
    and bounded rows), else the chain ``initial`` sampled on the grid, else the problem's
    polynomial guess (no duals). (From the solution without the elastic bounds, a warm start
    with them took 116-167 iterations against 25-26 cold, the other way 950-1080 against
    27-34: a different NLP starts cold.)"""
    d, N, sc, T_guess = grid.d, grid.N, problem.scale, grid.T_guess
    if warm_start is not None:
        sol = warm_start.info.solution
        if sol["x"].shape[0] == grid.nw and np.array_equal(sol["bounded"], bounded):
            _, S0, V0, X0 = grid.split(sol["x"])
            # T (the chain's own duration, before any shaping) is scaled by this solve's guess
            T_prev = float(sol.get("T", warm_start.t_e))
            w0 = grid.join(T_prev / T_guess, S0, V0, X0)
            if sol.get("solver", "ipopt") != "ipopt":
                # FATROP's multipliers follow its own sign convention: the primal point only
                return w0, None, None
            return w0, sol["lam_g"], sol["lam_x"]
    tau_nodes = np.linspace(0.0, 1.0, N + 1)
    tau_mid = (np.arange(N) + 0.5) / N
    if initial is not None:
        Ti = initial.T
        powers = Ti ** np.arange(5)[:, None, None]
        sn = initial.derivatives(tau_nodes * Ti) * powers
        sv = (initial.derivatives(tau_mid * Ti) * powers)[4]
    else:
        sn = problem.guess(tau_nodes)  # (5, N+1, d)
        sv = problem.guess(tau_mid)[4]  # (N, d)
    S0 = (sn[:4] / sc[:4, None, :]).transpose(0, 2, 1).reshape(4 * d, N + 1)
    V0 = (sv / sc[4]).T
    T0 = 1.0 if initial is None else initial.T / T_guess
    if not grid.shaped:
        return grid.join(T0, S0, V0), None, None
    # y of the guess: the shaped nodes and controls (y's mid-points follow from its chain)
    Sy, Vy = grid.shaped_chain(S0.T, V0.T)
    return grid.join(T0, Sy.T, Vy.T, V0), None, None


@contextmanager
def interruptible() -> Iterator[None]:
    """Ctrl-C or SIGTERM during an IPOPT solve: IPOPT stops at its next callback (the
    interrupt reaches Python there, and CasADi ends the solve with NonIpopt_Exception_Thrown),
    and the interrupt is raised again when the solver returns, so the caller sees a
    KeyboardInterrupt, not a failed plan. Outside the main thread nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit: list[int] = []

    def handler(signum: int, frame: object) -> None:
        hit.append(signum)
        raise KeyboardInterrupt

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    if hit:
        raise KeyboardInterrupt


#: how far beyond [sigma_start, sigma_end] (fraction of it) a FATROP solve's interior nodes may
#: go. Without bounds PCTOM at mu_init 0.1 met NaN rows and FATROP did not return (a margin of
#: 0.1 the same); with 0.01 it stopped at its iteration limit and IPOPT solved the plan; the
#: bounds at the domain itself (0) cost 25 -> 34 iterations at the default mu_init, 0.01 none
#: (paper's line, N = 200, 2026-12-18)
FATROP_PATH_MARGIN = 0.01

#: NLP solvers kept per robot (shared by its payloads): the most recent ones
SOLVER_CACHE = 8


def _cached_solver(
    model: ReducedModel,
    full: PointType,
    grid: Grid,
    P: Any,
    D: ca.DM,
    b: ca.DM,
    keep: IntArray,
    options: PlannerOptions,
    warm: bool,
    stages: StageLayout | None = None,
) -> ca.Function:
    """:func:`nlp_solver` (with ``stages``: :func:`fatrop_solver` of that layout), built once
    per NLP and kept with the model's shared functions: the payload is the NLP's parameter, so
    a replan for another payload (same grid, same rows) reuses the solver instead of building
    it again (0.1-0.2 s at N = 200)."""
    h = hashlib.sha256()
    for a in (
        P.data,
        P.indices,
        P.indptr,
        np.asarray(D.nonzeros()),
        np.asarray(b).ravel(),
        keep,
        full.scale,
        full.lb,
        full.ub,
    ):
        h.update(np.ascontiguousarray(a).tobytes())
    # the library's key: two problems of one kind (two paths compiled into their rows) have
    # the same NLP structure but other rows
    h.update(
        f"{full.key}|{full.g.name()}|{grid.N}|{grid.nw}|{warm}|{options.tol}|{options.max_iter}|"
        f"{options.regularization}|{sorted(options.ipopt.items())}|"
        f"{stages is not None}|{sorted(options.fatrop.items())}".encode()
    )
    cache: OrderedDict[str, ca.Function] = model._shared.setdefault("nlp_solvers", OrderedDict())
    key = h.hexdigest()
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    if stages is None:
        solver = nlp_solver(full, grid, P, D, b, keep, options, warm=warm)
    else:
        solver = fatrop_solver(full, stages, options)
    cache[key] = solver
    while len(cache) > SOLVER_CACHE:
        cache.popitem(last=False)
    return solver


def solve(
    problem: TimeOptimalProblem,
    model: ReducedModel,
    options: PlannerOptions,
    *,
    T_guess: float,
    warm_start: PlanResult | None = None,
    initial: ChainSpline | None = None,
    progress: Callable[[str], None] | None = None,
    shifts: ArrayLike = (0,),
    weights: ArrayLike = (1.0,),
) -> tuple[float, ChainSpline, SolveInfo]:
    """Transcribe and solve; returns (t_e, chain spline, :class:`SolveInfo`).

    The initial guess is ``warm_start`` (same N: primal and dual), else ``initial`` (a chain of
    any N, sampled on this grid), else the problem's polynomial guess.

    ``shifts`` and ``weights`` shape the chain (:class:`Grid`): the bounds hold on
    y = sum_i A_i x(t - m_i h), which is the spline returned (``info.unshaped``: x).

    A warm start solves with the bound rows near their bounds at the earlier solution only
    (``options.screen_margin``); the solution is then checked against every row, and if one
    left out is violated (or IPOPT fails on the smaller NLP), the warm start is solved again with
    every row (``info.screen``: rows, iterations and IPOPT status of each round).

    Raises:
        PlanningError: IPOPT did not reach "Solve_Succeeded" ("Solved_To_Acceptable_Level"
            counts as a failure), naming the most violated constraint.
    """
    say = progress or (lambda msg: log.info("%s", msg))
    t0 = time.perf_counter()
    d, N = problem.d, options.N
    limits = plan_limits(model, options)
    names = bound_names(options, limits)
    say(f"{problem.kind}: building the constraint functions (compiled once, then cached)")
    full = point_type_for(problem, model, corner=CORNER in names).with_limits(limits)
    grid = Grid(d, N, problem.scale, T_guess, shifts, weights)
    rows = row_bounds(full, names, grid, problem.jerk_is_state)
    D, b = grid.linear_constraints(problem.x_start, problem.x_end)
    P = grid.point_map()
    bounded = rows.bounded
    theta = problem.point_parameters(model.payload)
    x0, lam0, lamx0 = _initial_point(problem, grid, bounded, warm_start, initial)
    keep = bounded
    if lam0 is not None and options.screen_margin is not None:
        # screened with the payload the warm start was solved for: a replan for another
        # payload keeps the same rows, so its NLP is the one already built (solver cache)
        assert warm_start is not None
        theta0 = np.asarray(warm_start.info.solution.get("theta", model.payload), dtype=float)
        theta0 = problem.point_parameters(theta0[:2])
        keep = rows.near(row_values(full, P, D, b, x0, theta0), options.screen_margin)
    lbx = -np.inf * np.ones(grid.nw)
    ubx = np.inf * np.ones(grid.nw)
    lbx[0] = 1e-3  # positive duration
    build_s = solve_s = 0.0
    iters = 0
    rounds = []
    # a shaped grid has no stage-wise layout (flexsim.planners.stagewise): IPOPT
    solver_used = "fatrop" if options.solver == "fatrop" and not grid.shaped else "ipopt"
    fallback: str | None = None
    if options.solver == "fatrop" and grid.shaped:
        fallback = "a shaped plan has no stage-wise layout (flexsim.planners.stagewise)"
    while True:
        say(
            f"{problem.kind}: building the NLP (N = {N}, {grid.nw} variables, {keep.size} of "
            f"{bounded.size} constraints)"
        )
        sol: dict[str, Any]
        if solver_used == "fatrop":
            lay = stage_layout(grid, P, problem.x_start, problem.x_end, rows, keep)
            solver = _cached_solver(model, full, grid, P, D, b, keep, options, False, lay)
            lbz, ubz = -np.inf * np.ones(lay.index.nz), np.inf * np.ones(lay.index.nz)
            # every stage's copy of the duration bounded (not only T_0): FATROP's iterates
            # meet T_(k+1) = T_k only at convergence, and a copy at or below zero divides by
            # zero in the point rows (NaN rows, and FATROP did not return)
            lbz[lay.index.iT(np.arange(grid.N + 1))] = lbx[0]
            if problem.d == 1:
                # the path parameter near its domain at the interior nodes: beyond it the path
                # may leave the workspace (NaN rows), and FATROP does not step back from an
                # evaluation error as IPOPT does (see FATROP_PATH_MARGIN)
                ends = np.sort([problem.x_start[0, 0], problem.x_end[0, 0]]) / problem.scale[0, 0]
                inner = lay.index.iS(np.arange(1, grid.N), 0, 0)
                span = FATROP_PATH_MARGIN * (ends[1] - ends[0])
                lbz[inner], ubz[inner] = ends[0] - span, ends[1] + span
            t1 = time.perf_counter()
            build_s += t1 - t0
            say(f"{problem.kind}: solving with FATROP")
            with interruptible():
                sol = solver(x0=lay.to_z(x0), p=theta, lbx=lbz, ubx=ubz, lbg=lay.lb, ubg=lay.ub)
            stats = solver.stats()
            status = "Solve_Succeeded" if stats["success"] else f"FATROP: {stats['return_status']}"
            # in the IPOPT layout, where every result is read
            sol = {
                "x": lay.to_w(np.asarray(sol["x"]).ravel()),
                "g": lay.to_rows(np.asarray(sol["g"]).ravel())[keep],
                "lam_g": lay.to_rows(np.asarray(sol["lam_g"]).ravel())[keep],
                "lam_x": np.zeros(grid.nw),
            }
        else:
            solver = _cached_solver(model, full, grid, P, D, b, keep, options, lam0 is not None)
            t1 = time.perf_counter()
            build_s += t1 - t0
            say(f"{problem.kind}: solving with IPOPT")
            duals: dict[str, FloatArray] = {}
            if lam0 is not None and lamx0 is not None:
                duals = {"lam_g0": lam0[keep], "lam_x0": lamx0}
            with interruptible():
                sol = solver(
                    x0=x0, p=theta, lbx=lbx, ubx=ubx, lbg=rows.lb[keep], ubg=rows.ub[keep], **duals
                )
            stats = solver.stats()
            status = str(stats["return_status"])
        t0 = time.perf_counter()
        last_s = t0 - t1
        solve_s += last_s
        iters += int(stats["iter_count"])
        xs = np.asarray(sol["x"]).ravel()
        rounds.append(
            {
                "rows": int(keep.size),
                "iterations": int(stats["iter_count"]),
                "status": status,
                "solver": solver_used,
            }
        )
        if status != "Solve_Succeeded" and solver_used == "fatrop":
            # IPOPT, the reference, from the same start
            log.warning(
                "%s: FATROP did not converge (%s after %d iterations): solving with IPOPT",
                problem.kind,
                status,
                int(stats["iter_count"]),
            )
            fallback = (
                f"FATROP did not converge ({status} after {int(stats['iter_count'])} iterations)"
            )
            solver_used = "ipopt"
            continue
        if status != "Solve_Succeeded" and keep.size < bounded.size:
            keep = bounded  # a screened round that fails: the warm start with every row
            continue
        if status != "Solve_Succeeded":
            gval = np.asarray(sol["g"]).ravel()
            viol = np.maximum(gval - rows.ub[keep], rows.lb[keep] - gval)
            i = int(np.argmax(viol))
            where = describe_row(int(keep[i]), grid.n_lin, grid.Np, full.m, full.names)
            outcome = SolveStatus.from_ipopt(status)
            raise PlanningError(
                f"{problem.kind}: IPOPT did not converge: status {status} ({outcome.message}) "
                f"after {iters} iterations; most violated constraint {where} by {viol[i]:.3g} "
                "(normalised by its bound)",
                outcome,
            )
        lam = np.zeros(rows.lb.size)
        lam[keep] = np.asarray(sol["lam_g"]).ravel()
        lamx = np.asarray(sol["lam_x"]).ravel()
        if keep.size == bounded.size:
            break
        # every row left out must hold at the solution (IPOPT's own tolerance on the others)
        values = row_values(full, P, D, b, xs, theta)
        left_out = np.setdiff1d(bounded, keep)
        excess = np.maximum(values - rows.ub, rows.lb - values)[left_out]
        if np.max(excess) <= 0.0:
            break
        # again with every row from the warm start: from this solution, which violates the
        # rows left out, IPOPT took hundreds of iterations where the problems were far apart
        keep = bounded
    T_s, S_s, V_s, X_s = grid.split(xs)
    sc = problem.scale
    t_e = T_guess * T_s
    Sn = S_s * sc[:4].reshape(-1)[:, None]
    Vn = V_s * sc[4][:, None]
    nodes = np.stack([Sn[j * d : (j + 1) * d].T / t_e**j for j in range(4)], axis=1)
    spline = ChainSpline(t_e * grid.Np / N, nodes, Vn.T / t_e**4)
    unshaped = spline
    if grid.shaped:
        unshaped = ChainSpline.from_controls(
            t_e, problem.x_start, (X_s * sc[4][:, None]).T / t_e**4
        )
    # where the (last round's) solve time went: CasADi's timers of the derivative callbacks,
    # the rest is IPOPT itself with MUMPS
    evals = {
        k: float(stats.get(f"t_wall_nlp_{k}", 0.0)) for k in ("hess_l", "jac_g", "g", "grad_f")
    }
    evals["ipopt_and_linear_solver"] = max(last_s - sum(evals.values()), 0.0)
    info = SolveInfo(
        status=SolveStatus.from_ipopt(status),
        ipopt_status=status,
        iterations=iters,
        build_s=build_s,
        solve_s=solve_s,
        eval_s=evals,
        screen=rounds,
        unshaped=unshaped,
        solution={
            "x": xs,
            "lam_g": lam,
            "lam_x": lamx,
            "bounded": bounded,
            "T": t_e,
            "theta": model.payload,
            "solver": solver_used,
        },
        N=N,
        solver=solver_used,
        solver_fallback=fallback,
    )
    return float(spline.T), spline, info

"""Solves in stages: mesh refinement (:func:`solve_refined`, the entry of both planners) and plans
with an input shaper planned in, every bound on the shaped trajectory the robot receives.

:func:`solve_shaped` plans the chain x and the shaped chain y = sum_i A_i x(t - tau_i) together
(:class:`flexsim.planners.transcription.Grid` ties them with linear rows on their controls); the
delays must be whole intervals of the grid, whose interval the solve itself finds.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.model.reduced import ReducedModel
from flexsim.motion.chain import ChainSpline
from flexsim.motion.shaping import Shaper
from flexsim.planners.problem import PlannerOptions, TimeOptimalProblem
from flexsim.planners.results import PlanResult
from flexsim.planners.solve import solve
from flexsim.planners.solveinfo import SolveInfo

__all__ = [
    "SHAPER_FREQUENCY_TOLERANCE",
    "SHAPER_GRID_RANGE",
    "solve_refined",
    "solve_shaped",
]

IntArray = NDArray[np.int64]

#: relative frequency error of a plan's shaper below which :func:`solve_shaped` stops (ZVD and EI
#: leave < 0.2 % of a mode's excitation at 1 % off; the modes move by 30 % along the path)
SHAPER_FREQUENCY_TOLERANCE = 1e-2
#: the largest relative frequency error of a plan's shaper that a plan is given with: beyond it
#: the grid cannot carry the shaper asked for (10 % off, an undamped mode keeps 16 % of its
#: excitation through a ZV shaper, 2.4 % through a ZVD), and the plan is refused with the
#: frequencies the grid can carry
SHAPER_FREQUENCY_LIMIT = 0.1
#: how far :func:`solve_shaped` may move the grid size from the one asked for (fraction of N)
SHAPER_GRID_RANGE = 0.1


def _grid_sizes(N: int, spread: float = SHAPER_GRID_RANGE) -> range:
    span = max(1, round(spread * N))
    return range(max(4, N - span), N + span + 1)


def _shaper_grid(
    shaper: Shaper, T: float, N: int, spread: float = SHAPER_GRID_RANGE
) -> tuple[int, Shaper, IntArray]:
    """(N', quantized shaper, its delays in intervals): the grid size within ``spread`` of N
    (at least the range in which the shortest half period gains one interval, so a grid that
    fits exists) on which a chain of duration T puts the shaper's delays closest to whole
    intervals (largest relative frequency error over its modes; ties: closest to N)."""
    spread = _spread(shaper, T, N, spread)
    best = min(
        _grid_sizes(N, spread),
        key=lambda n: (round(shaper.frequency_error(shaper.quantized(T / n)[0]), 6), abs(n - N)),
    )
    q, shifts = shaper.quantized(T / best)
    return best, q, shifts


def _check_carried(shaper: Shaper, used: Shaper, h: float) -> None:
    """Raise ValueError when ``used`` (``shaper`` on a grid of interval h) is more than
    :data:`SHAPER_FREQUENCY_LIMIT` off the frequencies asked for, naming what the grid carries
    (a half period of at least 5 intervals keeps the rounding error within 10 %)."""
    err = shaper.frequency_error(used)
    if err <= SHAPER_FREQUENCY_LIMIT:
        return
    asked = ", ".join(f"{f:g}" for _, f, _ in shaper.modes)
    got = ", ".join(f"{f:.4g}" for _, f, _ in used.modes)
    raise InputError(
        f"the shaper's frequency {asked} Hz cannot be carried by the plan's grid (interval "
        f"{h * 1e3:.3g} ms): its delays round to {got} Hz, {100 * err:.0f} % off (limit "
        f"{100 * SHAPER_FREQUENCY_LIMIT:.0f} %); give frequencies up to about {0.1 / h:.0f} Hz "
        "or a finer --grid"
    )


def _spread(shaper: Shaper, T: float, N: int, spread: float) -> float:
    """``spread``, widened to 1.2 / m for the shortest half period of m intervals at T / N."""
    q, _ = shaper.quantized(T / N)
    halves = [0.5 / (f * math.sqrt(1.0 - z**2)) for _, f, z in q.modes] or [float(q.delays[1])]
    m = max(1.0, min(halves) / (T / N))
    return max(spread, 1.2 / m)


def _duration_estimate(
    problem: TimeOptimalProblem,
    model: ReducedModel,
    options: PlannerOptions,
    T_guess: float,
    progress: Callable[[str], None] | None,
    *,
    rounds: int = 2,
) -> tuple[float, int]:
    """(T, iterations): the unshaped chain's duration in the shaped problem, estimated on about
    a quarter of the grid. First the problem without the shaper: a shaper planned in costs
    little total time (about 1 % with a d2Q_A bound, measured on the mode-aware plans), so T
    is about that duration less the shaper's; then the shaped problem on a coarse grid fitted
    to that T, once more if T moved by more than the tolerance."""
    assert options.shaper is not None
    Nc = max(16, options.N // 4)
    # with IPOPT, as the shaped problem it estimates for (flexsim.planners.stagewise): with
    # FATROP the mode-aware PTPTOM plan took 326 iterations in all against 76 (2026-12-18)
    coarse = dataclasses.replace(options, N=Nc, shaper=None, solver="ipopt")
    _, _, info = solve(problem, model, coarse, T_guess=T_guess, progress=progress)
    iters = info.iterations
    T = max(info.unshaped.T - options.shaper.duration, 0.5 * info.unshaped.T)
    last: tuple[int, list[int]] | None = None
    for _ in range(rounds):
        Nc, q, shifts = _shaper_grid(options.shaper, T, max(16, options.N // 4), spread=0.25)
        if last == (Nc, shifts.tolist()):
            break  # the same coarse problem again
        last = (Nc, shifts.tolist())
        _, _, info = solve(
            problem,
            model,
            dataclasses.replace(options, N=Nc),
            T_guess=T_guess,
            progress=progress,
            shifts=shifts,
            weights=q.amplitudes,
        )
        iters += info.iterations
        T_found = float(info.unshaped.T)
        moved = abs(T_found / T - 1.0)
        T = T_found
        if moved <= SHAPER_FREQUENCY_TOLERANCE:
            break
    return T, iters


def solve_shaped(
    problem: TimeOptimalProblem,
    model: ReducedModel,
    options: PlannerOptions,
    *,
    T_guess: float,
    warm_start: PlanResult | None = None,
    progress: Callable[[str], None] | None = None,
    max_rounds: int = 3,
) -> tuple[float, ChainSpline, SolveInfo]:
    """The time-optimal trajectory the robot receives after ``options.shaper``: every bound on
    the shaped chain y = sum A_i x(t - tau_i).

    The delays must be whole intervals of the chain's grid (then y is a chain on the same grid,
    linear in the decision variables, see :class:`Grid`), and the interval h = T / N depends
    on the duration T the solve finds. So: estimate T (the problem on a quarter of the grid),
    take the grid size N' near N (within :data:`SHAPER_GRID_RANGE`) on which the delays come
    closest to whole intervals, solve there from the polynomial guess; if the found T puts a
    mode's frequency off by more than :data:`SHAPER_FREQUENCY_TOLERANCE`, keep the delays in
    intervals, move N' so that they fit T, and solve again from that solution. A warm start
    from a plan with the same shaper solves on its grid. ``info.shaper`` is the shaper the
    plan applies (its modes at the frequencies its delays make), with the requested one, the
    grid and each round.
    """
    shaper = options.shaper
    assert shaper is not None
    total: dict[str, Any] = {"iterations": 0, "build_s": 0.0, "solve_s": 0.0}
    t0 = time.perf_counter()
    prev = warm_start.info.solution.get("shaper_grid") if warm_start is not None else None
    ws: PlanResult | None = None
    if warm_start is not None and prev is not None and prev["requested"] == shaper.describe():
        N, T_q, ws = int(prev["N"]), float(prev["T_q"]), warm_start
        q, shifts = shaper.quantized(T_q / N)
    else:
        T_q, total["iterations"] = _duration_estimate(problem, model, options, T_guess, progress)
        N, q, shifts = _shaper_grid(shaper, T_q, options.N)
        _check_carried(shaper, q, T_q / N)
    total["build_s"] += time.perf_counter() - t0  # the estimate counts as set-up
    h_q = T_q / N  # the interval q was quantized on
    initial: ChainSpline | None = None
    rounds = []
    for round_ in range(max_rounds):
        opt_n = dataclasses.replace(options, N=N)
        guess_T = T_guess if initial is None and ws is None else T_q
        t_e, spline, info = solve(
            problem,
            model,
            opt_n,
            T_guess=guess_T,
            warm_start=ws,
            initial=initial,
            progress=progress,
            shifts=shifts,
            weights=q.amplitudes,
        )
        for k in total:
            total[k] += getattr(info, k)
        T_u = float(info.unshaped.T)
        used = q.time_scaled(T_u / N / h_q)
        err = shaper.frequency_error(used)
        rounds.append(
            {
                "N": N,
                "shifts": shifts.tolist(),
                "t_e": t_e,
                "frequency_error": err,
                "iterations": info.iterations,
            }
        )
        if err <= SHAPER_FREQUENCY_TOLERANCE or round_ == max_rounds - 1:
            break
        # the same delays in intervals on the grid that fits the duration found
        sizes = _grid_sizes(options.N, _spread(shaper, T_u, options.N, SHAPER_GRID_RANGE))
        N_next = min(sizes, key=lambda n: shaper.frequency_error(q.time_scaled(T_u / n / h_q)))
        if N_next == N:
            break
        N, initial, ws, T_q = N_next, info.unshaped, None, T_u
    _check_carried(shaper, used, T_u / N)
    solution = {
        **info.solution,
        "shaper_grid": {
            "N": N,
            "shifts": shifts.tolist(),
            "T_q": h_q * N,
            "requested": shaper.describe(),
        },
    }
    record = {
        **used.describe(),
        "requested": shaper.describe(),
        "rounds": rounds,
        "frequency_error": err,
    }
    info = dataclasses.replace(info, N=N, shaper=record, solution=solution, **total)
    return t_e, spline, info


def solve_refined(
    problem: TimeOptimalProblem,
    model: ReducedModel,
    options: PlannerOptions,
    *,
    T_guess: float,
    warm_start: PlanResult | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[float, ChainSpline, SolveInfo]:
    """:func:`solve` with mesh refinement (``options.coarse_N``); iterations and times summed.
    With a shaper, :func:`solve_shaped`."""
    if options.shaper is not None:
        return solve_shaped(
            problem, model, options, T_guess=T_guess, warm_start=warm_start, progress=progress
        )
    if warm_start is not None or options.coarse_N is None or options.coarse_N >= options.N:
        return solve(
            problem, model, options, T_guess=T_guess, warm_start=warm_start, progress=progress
        )
    stages = [options.N]
    while stages[-1] // 2 >= options.coarse_N:
        stages.append(stages[-1] // 2)
    initial = None
    total: dict[str, Any] = {"iterations": 0, "build_s": 0.0, "solve_s": 0.0, "stages": []}
    for n in reversed(stages):
        opt_n = dataclasses.replace(options, N=n)
        t_e, spline, info = solve(
            problem, model, opt_n, T_guess=T_guess, initial=initial, progress=progress
        )
        total["iterations"] += info.iterations
        total["build_s"] += info.build_s
        total["solve_s"] += info.solve_s
        total["stages"].append({"N": n, "t_e": t_e, "iterations": info.iterations})
        initial = info.unshaped
    info = dataclasses.replace(
        info, **{k: total[k] for k in ("iterations", "build_s", "solve_s", "stages")}
    )
    return t_e, spline, info

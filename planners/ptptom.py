"""Point-to-point time-optimal motion, PTPTOM (eq. 31), solved with CasADi + IPOPT.

State (q_A, dq_A, ddq_A, q_A''') of the chain (30), control q_A'''' piecewise constant, free
final time t_e, rest-to-rest between two link-angle vectors (the IK of the paper's end points
r_0, r_end of eq. 33). Same bounds as PCTOM (eq. 29 with the typo of eq. 31 read through: the
second elastic line bounds Q_A, not dQ_A).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from flexsim.model.reduced import ReducedModel
from flexsim.planners.bounds import bound_names, minimal_polynomial_duration, plan_limits
from flexsim.planners.endpoints import joint_ends
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.problems import ptptom_problem
from flexsim.planners.results import PlanResult, make_result
from flexsim.planners.solve import usable_warm_start
from flexsim.planners.stages import solve_refined

__all__ = ["plan_ptptom", "ptptom_problem"]


def plan_ptptom(
    model: ReducedModel,
    options: PlannerOptions | None = None,
    *,
    start_q: ArrayLike | None = None,
    end_q: ArrayLike | None = None,
    start_tcp: ArrayLike | None = None,
    end_tcp: ArrayLike | None = None,
    warm_start: PlanResult | None = None,
    dt: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> PlanResult:
    """Minimum-time rest-to-rest motion (eq. 31), each end given as link angles (``start_q=``,
    ``end_q=`` [rad]) or as a TCP point (``start_tcp=``, ``end_tcp=`` [m], by the analytic IK):
    exactly one way per end, never guessed (:mod:`flexsim.planners.endpoints`).

    Raises:
        TypeError: an end given both ways or not at all, ``options`` not PlannerOptions.
        ValueError: equal end points, not three numbers, a TCP point out of reach.
        InfeasibleProblemError: no polynomial reference meets the bounds (e.g. gravity alone
            exceeds a bound at an end point).
        PlanningError: IPOPT did not converge.
    """
    if options is not None and not isinstance(options, PlannerOptions):
        raise TypeError(
            f"options must be PlannerOptions, got {type(options).__name__}; the end "
            "points are keywords: start_q=/end_q= or start_tcp=/end_tcp="
        )
    q_start, q_end = joint_ends(
        model, start_q=start_q, end_q=end_q, start_tcp=start_tcp, end_tcp=end_tcp
    )
    options = options or PlannerOptions()
    limits = plan_limits(model, options)
    names = bound_names(options, limits)
    problem = ptptom_problem(q_start, q_end)
    warm_start = usable_warm_start(warm_start, problem.kind, options, names)
    if warm_start is not None:
        T_guess = warm_start.unshaped_t_e
    else:
        guess = problem.guess

        def z_of_T(T: float) -> np.ndarray:
            tau = np.linspace(0.0, 1.0, 801)
            g = guess(tau)
            return np.stack([g[j] / T**j for j in range(5)])

        T_guess = minimal_polynomial_duration(model, z_of_T, names, limits)
    _, spline, info = solve_refined(
        problem, model, options, T_guess=T_guess, warm_start=warm_start, progress=progress
    )
    return make_result(problem, model, spline, info, options, names, dt)

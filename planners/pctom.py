"""Path-constrained time-optimal motion, PCTOM (eq. 29), solved with CasADi + IPOPT.

State (sigma, dsigma, ddsigma, sigma''') of the chain (28), control sigma'''' piecewise constant,
free final time t_e. q_A(sigma) and its time derivatives follow from the IK and the chain rule
of eq. (24) (:attr:`flexsim.motion.path.Path.joint_chain`); q_M, dq_M, Q_M, Q_A and dQ_A from the
flatness maps (15)-(16). Bounds |Q_M|, |dq_M|, |q_A'''| always; |Q_A|, |dQ_A| with
``elastic_limits`` (the paper's additional constraints); dsigma >= 0.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from flexsim.model.reduced import ReducedModel
from flexsim.motion.path import Path
from flexsim.planners.bounds import bound_names, minimal_polynomial_duration, plan_limits
from flexsim.planners.endpoints import pctom_path
from flexsim.planners.polynomial import PathPolynomial
from flexsim.planners.problem import InfeasibleProblemError, PlannerOptions
from flexsim.planners.problems import pctom_problem
from flexsim.planners.results import PlanResult, make_result
from flexsim.planners.solve import usable_warm_start
from flexsim.planners.stages import solve_refined

__all__ = ["pctom_problem", "plan_pctom"]


def check_static_feasibility(
    model: ReducedModel, path: Path, names: Sequence[str], limits: Mapping[str, np.ndarray]
) -> None:
    """Raise :class:`InfeasibleProblemError` where holding the arm still on the path already
    violates a bound in ``names`` (gravity alone): names the axis and sigma."""
    sigma = np.linspace(0.0, 1.0, 401)
    q = model.kinematics.ik(path.points(sigma))
    Q_static = model.static_torque(q)
    checks = [("Q_M_motor", Q_static / model.params.drives.gear_ratio, limits["Q_M_motor"])]
    if "Q_A" in names:
        checks.append(("Q_A", Q_static, limits["Q_A"]))
    for name, val, bound in checks:
        ratio = np.abs(val) / bound
        if ratio.max() > 1.0:
            i, axis = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            raise InfeasibleProblemError(
                f"bound |{name}[{axis}]| <= {bound[axis]:g} is infeasible on the path: the static "
                f"gravity torque alone is {abs(val[i, axis]):.4g} at sigma = {sigma[i]:.3f}"
            )


def plan_pctom(
    model: ReducedModel,
    path: Path | None = None,
    options: PlannerOptions | None = None,
    *,
    start_tcp: ArrayLike | None = None,
    end_tcp: ArrayLike | None = None,
    warm_start: PlanResult | None = None,
    dt: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> PlanResult:
    """Minimum-time motion along ``path`` (eq. 29), or along the straight TCP line from
    ``start_tcp`` to ``end_tcp`` [m] (eq. 32; :mod:`flexsim.planners.endpoints`).

    Returns a :class:`PlanResult` whose trajectory is sampled every ``dt`` (default the 400 us
    control cycle) exactly, with the dense re-check of every bound.

    Raises:
        TypeError: a path and TCP points, or neither; ``options`` not PlannerOptions.
        ValueError: bad TCP points or a line out of reach.
        InfeasibleProblemError: a bound that gravity alone violates on the path.
        PlanningError: IPOPT did not converge.
    """
    if options is not None and not isinstance(options, PlannerOptions):
        raise TypeError(f"options must be PlannerOptions, got {type(options).__name__}")
    path = pctom_path(model, path, start_tcp, end_tcp)
    options = options or PlannerOptions()
    limits = plan_limits(model, options)
    names = bound_names(options, limits)
    check_static_feasibility(model, path, names, limits)
    problem = pctom_problem(path)
    warm_start = usable_warm_start(warm_start, problem.kind, options, names)
    T_guess = (
        warm_start.unshaped_t_e
        if warm_start is not None
        else minimal_polynomial_duration(
            model,
            lambda T: PathPolynomial(path, T).flat_output(np.linspace(0, T, 801)),
            names,
            limits,
        )
    )
    _, spline, info = solve_refined(
        problem, model, options, T_guess=T_guess, warm_start=warm_start, progress=progress
    )
    return make_result(problem, model, spline, info, options, names, dt, path=path)

"""What a time-optimal problem is: its options, the chain it drives, its bounds and outcomes.

The problems (29) PCTOM and (31) PTPTOM drive an integrator chain (eq. 28: the path coordinate
sigma, d = 1; eq. 30: the link angles q_A, d = 3) with a piecewise-constant fourth derivative on N
equal intervals and a free final time t_e (:mod:`flexsim.planners.transcription` writes them for
IPOPT). :class:`TimeOptimalProblem` is what distinguishes the two, :class:`PlannerOptions` what a
caller chooses, :class:`SolveStatus` and the errors how a solve ends.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InfeasibleProblemError, InputError, PlanningError
from flexsim.motion.shaping import Shaper
from flexsim.planners.points import BOUND_NAMES, CORNER
from flexsim.planners.polynomial import rest_to_rest_polynomial

__all__ = [
    "MAX_N",
    "POLY_SCALE",
    "SIGMA_CORNER",
    "SOLVERS",
    "InfeasibleProblemError",
    "PlannerOptions",
    "PlanningError",
    "SolveStatus",
    "TimeOptimalProblem",
    "check_limits",
    "polynomial_guess",
]

FloatArray = NDArray[np.float64]

#: magnitude of the normalised derivatives of the degree-9 reference, used as scales
POLY_SCALE = np.array([1.0, 2.4609375, 9.371976, 78.75, 622.53])


class SolveStatus(enum.Enum):
    """How IPOPT ended, as its ``return_status`` says. Only :attr:`SOLVED` makes a plan; every
    other outcome raises :class:`PlanningError` carrying it."""

    SOLVED = "solved"
    ACCEPTABLE = "acceptable"
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    RESTORATION_FAILED = "restoration_failed"
    DIVERGING = "diverging"
    NUMERICAL_ERROR = "numerical_error"
    OTHER = "other"

    @classmethod
    def from_ipopt(cls, return_status: str) -> SolveStatus:
        """The outcome of IPOPT's ``return_status`` string."""
        return _IPOPT_STATUS.get(return_status, cls.OTHER)

    @property
    def message(self) -> str:
        """What the outcome means for a plan."""
        return _MESSAGES[self]


_IPOPT_STATUS = {
    "Solve_Succeeded": SolveStatus.SOLVED,
    "Solved_To_Acceptable_Level": SolveStatus.ACCEPTABLE,
    "Infeasible_Problem_Detected": SolveStatus.INFEASIBLE,
    "Not_Enough_Degrees_Of_Freedom": SolveStatus.INFEASIBLE,
    "Maximum_Iterations_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Maximum_WallTime_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Restoration_Failed": SolveStatus.RESTORATION_FAILED,
    "Diverging_Iterates": SolveStatus.DIVERGING,
    "Error_In_Step_Computation": SolveStatus.NUMERICAL_ERROR,
    "Invalid_Number_Detected": SolveStatus.NUMERICAL_ERROR,
}
_MESSAGES = {
    SolveStatus.SOLVED: "converged to the tolerance",
    SolveStatus.ACCEPTABLE: "stopped at a looser tolerance than asked, not counted as solved",
    SolveStatus.INFEASIBLE: "the bounds cannot be met together (locally infeasible)",
    SolveStatus.MAX_ITERATIONS: "stopped at the iteration or time limit before converging",
    SolveStatus.RESTORATION_FAILED: "the feasibility restoration failed (often infeasible bounds)",
    SolveStatus.DIVERGING: "the iterates diverged",
    SolveStatus.NUMERICAL_ERROR: "a numerical error in IPOPT's step computation",
    SolveStatus.OTHER: "IPOPT stopped for another reason",
}


#: the NLP solvers a plan may use (:attr:`PlannerOptions.solver`)
SOLVERS = ("ipopt", "fatrop")

#: the largest grid a plan may ask for (N = 2000 already needs minutes and about a GB)
MAX_N = 5000


#: the corner bound as a fraction of sigma_max (eq. 35), turned into :data:`CORNER` [N m] with
#: the section modulus at ``PlannerOptions.wall_tolerance``
#: (:func:`flexsim.planners.bounds.plan_limits`)
SIGMA_CORNER = "sigma_corner"


def check_limits(limits: Mapping[str, Any]) -> dict[str, tuple[float, ...]]:
    """Validated bound overrides: name -> positive values, one for every axis or three
    (:data:`CORNER`: one for both beams or two, in N m), or ``sigma_corner``: the corner
    bound as one fraction of sigma_max.

    Raises:
        ValueError: an unknown name (the valid ones listed), a value that is not one or three
            positive numbers (d2Q_A and the corner may be inf: no bound), or the corner bound
            given both ways."""
    out: dict[str, tuple[float, ...]] = {}
    valid = (*BOUND_NAMES, SIGMA_CORNER)
    if SIGMA_CORNER in limits and CORNER in limits:
        raise InputError(
            f"give the corner bound once: {SIGMA_CORNER} (a fraction of "
            f"sigma_max) or {CORNER} (N m per beam), not both"
        )
    for name, value in limits.items():
        if name not in valid:
            raise InputError(f"unknown bound {name!r}; valid: {', '.join(valid)}")
        n_values = {CORNER: 2, SIGMA_CORNER: 1}.get(name, 3)
        what = {
            2: "one or two (beam 1, beam 2) positive finite numbers",
            1: "one positive finite number",
            3: "one or three positive finite numbers",
        }[n_values]
        try:
            v = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            count = "a number" + (f" or {n_values} numbers" if n_values > 1 else "")
            raise InputError(f"bound {name} must be {count}, got {value!r}") from None
        if v.size == 1:
            v = np.repeat(v, n_values)
        finite_ok = name in ("ddQ_A", CORNER)
        if (
            v.size != n_values
            or np.any(np.isnan(v))
            or np.any(v <= 0)
            or (not finite_ok and not np.all(np.isfinite(v)))
        ):
            raise InputError(f"bound {name} must be {what}, got {np.asarray(value).tolist()!r}")
        out[name] = tuple(float(x) for x in v)
    return out


@dataclass(frozen=True)
class PlannerOptions:
    """Options of both time-optimal planners.

    Attributes:
        N: number of control intervals.
        elastic_limits: add the |Q_A| and |dQ_A| bounds (the paper's "additional constraints").
        regularization: weight rho of the control-variation penalty (see the module doc).
        tol: IPOPT tolerance.
        max_iter: IPOPT iteration limit.
        coarse_N: mesh refinement: solve first with this many intervals, then double up to N,
            each stage started from the previous solution (exactly representable on the finer
            grid, a piecewise-constant control stays piecewise constant). None: solve at N
            from the polynomial guess directly.
        screen_margin: a warm start solves first with only the bound rows within this
            distance of their bounds at the earlier solution (rows normalised by their
            bounds, so 0.5: at more than half the bound); None: every row.
        limits: bounds that replace the parameter file's for this plan, name -> one value for
            every axis or three (:data:`BOUND_NAMES`; ``ddQ_A``, the bound on d2Q_A/dt2, has no
            value in the parameter file and is used only when given here), and the tube
            corners' bound of eq. (34') (:mod:`flexsim.model.stress`, none unless given): as
            ``sigma_corner``, a fraction of sigma_max (eq. 35), or as ``M_corner``, the bound on
            |M_in| + |M_out| at each beam's root [N m].
        wall_tolerance: ``sigma_corner`` holds for a wall this fraction thinner than the
            parameter file's (the section modulus of the thinnest wall).
        shaper: the plan is the trajectory the robot receives after this input shaper
            (:mod:`flexsim.motion.shaping`): every bound holds on the shaped trajectory; see
            :func:`solve_shaped`. None: no shaping.
        ipopt: further IPOPT options (override the defaults).
        solver: "ipopt" (IPOPT with MUMPS, the reference) or "fatrop" (FATROP on the NLP laid
            out stage by stage, :mod:`flexsim.planners.stagewise`; a shaped plan, or a FATROP
            solve that fails, is solved with IPOPT, and the plan's meta says so).
        fatrop: further FATROP options (override the defaults).
        origin: how these options were made (e.g. the mode-aware rule and its arguments),
            recorded in the plan's meta (``origin``) so the plan can be made again for another
            model (the adaptive run re-plans a mode-aware plan from it).
    """

    N: int = 200
    elastic_limits: bool = True
    regularization: float = 1e-6
    tol: float = 1e-8
    max_iter: int = 1000
    coarse_N: int | None = None
    screen_margin: float | None = 0.5
    limits: Mapping[str, Any] = field(default_factory=dict)
    wall_tolerance: float = 0.0
    shaper: Shaper | None = None
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    solver: str = "ipopt"
    fatrop: Mapping[str, Any] = field(default_factory=dict)
    origin: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "limits", check_limits(self.limits))
        if self.shaper is not None and self.shaper.is_identity:
            object.__setattr__(self, "shaper", None)
        if isinstance(self.N, bool) or not isinstance(self.N, int) or not 4 <= self.N <= MAX_N:
            raise InputError(
                f"N must be an integer in [4, {MAX_N}], got {self.N!r} (the NLP "
                "grows with N: N = 200 plans in about a second)"
            )
        if self.coarse_N is not None and self.coarse_N < 4:
            raise InputError(f"coarse_N must be >= 4 or None, got {self.coarse_N!r}")
        if not (isinstance(self.wall_tolerance, (int, float)) and 0 <= self.wall_tolerance < 1):
            raise InputError(
                f"wall_tolerance must be a fraction in [0, 1), got "
                f"{self.wall_tolerance!r} (0.1: a wall 10 % thinner)"
            )
        if self.regularization < 0:
            raise InputError(f"regularization must be >= 0, got {self.regularization}")
        if self.solver not in SOLVERS:
            raise InputError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if self.screen_margin is not None and not self.screen_margin > 0:
            raise InputError(f"screen_margin must be > 0 or None, got {self.screen_margin!r}")


@dataclass(frozen=True)
class TimeOptimalProblem:
    """What distinguishes PCTOM from PTPTOM; :func:`solve` does the rest.

    Attributes:
        kind: "pctom" or "ptptom".
        d: chain dimension (1 or 3).
        z_of: symbolic map (chain derivatives x^(0..4) as d-vectors, the problem's parameter
            vector p) -> z = q_A^(0..4).
        z_numeric: the same numerically, (5, n, d) -> (5, n, 3).
        x_start, x_end: chain state (4, d) at both ends (rest).
        scale: (5, d) magnitude of the normalised derivatives s_0..s_4.
        guess: (T, sigma-like reference) builder for the initial guess: tau (n,) -> (5, n, d)
            normalised derivatives.
        extra: optional symbolic extra constraints of a point (rows, lb, ub), e.g. dsigma >= 0.
        jerk_is_state: the jerk q_A^(3) is a state of the chain (PTPTOM), so it is linear within
            each interval and its node bounds imply the mid-point ones.
        key: what ``z_of`` and ``extra`` depend on beyond the model and ``param`` (e.g. the
            path's family), part of the key of the compiled point functions.
        param: numeric values of the parameter p of ``z_of`` (e.g. a line's end points): an
            input of the compiled rows, like the payload, so a new motion compiles nothing.
    """

    kind: str
    d: int
    z_of: Callable[[list[Any], Any], list[Any]]
    z_numeric: Callable[[FloatArray], FloatArray]
    x_start: FloatArray
    x_end: FloatArray
    scale: FloatArray
    guess: Callable[[FloatArray], FloatArray]
    extra: Callable[[list[Any]], tuple[Any, FloatArray, FloatArray]] | None = None
    jerk_is_state: bool = False  # the jerk is a chain state (PTPTOM): see row_bounds
    key: str = ""  # identifies z_of and extra (e.g. the path) for the compiled-code cache
    param: FloatArray = field(default_factory=lambda: np.zeros(0))

    def point_parameters(self, payload: FloatArray) -> FloatArray:
        """The compiled rows' parameter vector: the payload theta, then :attr:`param`."""
        return np.concatenate([np.asarray(payload, dtype=float).reshape(-1), self.param])


def polynomial_guess(start: FloatArray, move: FloatArray) -> Callable[[FloatArray], FloatArray]:
    """Normalised derivatives (5, n, d) of start + move s(tau), s the degree-9 rest-to-rest
    polynomial: the initial guess of both problems (and the reference PCTOM bisects for its
    duration guess)."""
    s = rest_to_rest_polynomial(9)
    derivs = [s] + [s.deriv(k) for k in range(1, 5)]
    q0, dq = np.asarray(start, dtype=float), np.asarray(move, dtype=float)

    def guess(tau: FloatArray) -> FloatArray:
        out = np.stack([np.outer(p(tau), dq) for p in derivs])
        out[0] += q0
        return out

    return guess

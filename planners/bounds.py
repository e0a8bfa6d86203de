"""The bounds a plan enforces and their check on dense samples.

A plan's bounds are the parameter file's (:func:`flexsim.planners.points.model_limits`),
replaced by ``PlannerOptions.limits`` where given; which of them a solve uses
(:func:`bound_names`) depends on the options. Every solve re-checks them on its dense 0.4 ms
samples (:func:`dense_check`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError
from flexsim.infra.option_rules import check_options
from flexsim.model.reduced import ReducedModel
from flexsim.model.stress import thin_wall_section_modulus
from flexsim.planners.points import BOUND_NAMES, CORNER, ELASTIC, ROWS, limits_of, model_limits
from flexsim.planners.problem import SIGMA_CORNER, InfeasibleProblemError, PlannerOptions

__all__ = [
    "bound_names",
    "corner_moment_bound",
    "dense_check",
    "excess_pct",
    "minimal_polynomial_duration",
    "plan_limits",
]

FloatArray = NDArray[np.float64]


def corner_moment_bound(model: ReducedModel, fraction: float, wall_tolerance: float) -> FloatArray:
    """The bound on |M_in| + |M_out| at each beam's root [N m] (2,) for a corner stress of
    ``fraction`` sigma_max (eqs. 34', 35) with the wall ``wall_tolerance`` thinner."""
    tube = model.params.tube
    W = thin_wall_section_modulus(tube, wall_tolerance)
    return np.full(2, fraction * tube.sigma_max * W)


def plan_limits(model: ReducedModel, options: PlannerOptions) -> dict[str, FloatArray]:
    """Every bound of :data:`BOUND_NAMES` for a plan: the parameter file's, replaced by
    ``options.limits`` where given (d2Q_A and the corner: +inf unless given; ``sigma_corner``
    turned into :data:`CORNER` by :func:`corner_moment_bound`)."""
    check_options(
        {"wall_tolerance": options.wall_tolerance, "sigma_corner": SIGMA_CORNER in options.limits}
    )
    out = model_limits(model)
    for k, v in options.limits.items():
        if k == SIGMA_CORNER:
            out[CORNER] = corner_moment_bound(model, v[0], options.wall_tolerance)
        else:
            out[k] = np.asarray(v, dtype=float)
    return out


def bound_names(options: PlannerOptions, limits: Mapping[str, FloatArray]) -> list[str]:
    """The bounds a plan enforces: Q_M, dq_M and the jerk always; Q_A and dQ_A with the elastic
    bounds; d2Q_A and the corner where they are finite."""
    names = [n for n in BOUND_NAMES if n not in (*ELASTIC, "ddQ_A", CORNER)]
    if options.elastic_limits:
        names += list(ELASTIC)
    for n in ("ddQ_A", CORNER):
        if np.all(np.isfinite(limits[n])):
            names.append(n)
        elif np.any(np.isfinite(limits[n])):
            raise InputError(
                f"bound {n} must be finite everywhere or nowhere, got "
                f"{np.asarray(limits[n]).tolist()}"
            )
    return [n for n in BOUND_NAMES if n in names]


def excess_pct(values: ArrayLike, bound: ArrayLike) -> float:
    """The worst excess of |values| over ``bound`` (per column), in % of the bound (<= 0: the
    values keep it): the one measure of a bound's excess the planners report."""
    return float(100.0 * (np.max(np.abs(values) / np.asarray(bound)) - 1.0))


def dense_check(
    model: ReducedModel,
    z: FloatArray,
    names: Sequence[str],
    limits: Mapping[str, FloatArray] | None = None,
) -> dict[str, float]:
    """Worst excess over each bound on dense samples z (5, n, 3), in % of the bound (<= 0: ok);
    the bounds are ``limits`` (default the model's parameter file)."""
    f = model.flat_outputs(z)
    values = {
        "Q_M_motor": f["Q_M_motor"],
        "dq_M": f["dq_M"],
        "d3q_A": z[3],
        "Q_A": f["Q_A"],
        "dQ_A": f["dQ_A"],
        "ddQ_A": f["ddQ_A"],
    }
    if CORNER in names:
        values[CORNER] = model.corner_rows(z)
    lim = model_limits(model) if limits is None else limits
    out = {}
    for n in names:
        bound = limits_of(lim, [n]) if n in ROWS else np.asarray(lim[n])
        out[n] = excess_pct(values[n], bound)
    return out


def minimal_polynomial_duration(
    model: ReducedModel,
    z_of_T: Callable[[float], FloatArray],
    names: Sequence[str],
    limits: Mapping[str, FloatArray] | None = None,
    *,
    lo: float = 0.05,
    hi: float = 30.0,
    rtol: float = 1e-3,
) -> float:
    """Shortest duration T for which a polynomial reference meets every bound, to within
    ``rtol`` (relative; bisection in log T). It starts a plan's solve: IPOPT finds the
    duration itself, so the guess needs no more."""

    def worst(T: float) -> float:
        return max(dense_check(model, z_of_T(T), names, limits).values())

    if worst(hi) > 0:
        raise InfeasibleProblemError(
            f"even a {hi:g} s polynomial reference violates the bounds: "
            + ", ".join(
                f"{k} by {v:.1f} %"
                for k, v in dense_check(model, z_of_T(hi), names, limits).items()
                if v > 0
            )
        )
    while hi / lo - 1.0 > rtol:
        mid = math.sqrt(lo * hi)
        if worst(mid) > 0:
            lo = mid
        else:
            hi = mid
    return hi

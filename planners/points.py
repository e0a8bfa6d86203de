"""The constraint rows of one grid point of the time-optimal problems, compiled with their exact
derivatives.

A grid point's input is u = (s_0..s_4, T, s_4 left) (normalised chain derivatives, the duration,
the control of the interval before); its rows are the bounded quantities of eqs. (29) / (31)
(Q_M,motor, dq_M, d3q_A, Q_A, dQ_A from the flatness maps (15)-(16)), the second derivative
d2Q_A/dt2 (a bound the paper does not have, for plans that must not switch dQ_A abruptly), in a
library built for it the tube corners' bending moments M_in +- M_out of eq. (34')
(:mod:`flexsim.model.stress`, at the root of each beam), the problem's extra rows, and the two
quantities that depend on the control, Q_M,motor and d2Q_A, on
the left side of a node. One library per problem kind and model, cached on
disk under a key of the source of this module and of :mod:`flexsim.planners.problems` with
everything they import (:func:`flexsim.codegen.library.source_closure`), so work on the NLP around
it (:mod:`flexsim.planners.transcription`, :mod:`flexsim.planners.nlp`) recompiles nothing.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from flexsim.codegen.library import cached_library, source_digest
from flexsim.model.reduced import ReducedModel

if TYPE_CHECKING:
    from flexsim.planners.problem import TimeOptimalProblem

__all__ = [
    "BOUND_NAMES",
    "CONTROL_DEPENDENT",
    "CORNER",
    "ELASTIC",
    "PointType",
    "bound_rows",
    "limits_of",
    "model_limits",
    "point_bounds",
    "point_type_for",
]

FloatArray = NDArray[np.float64]

#: the bounded quantities, in the order of the constraint rows of one point
BOUND_NAMES = ("Q_M_motor", "dq_M", "d3q_A", "Q_A", "dQ_A", "ddQ_A", "M_corner")
#: the paper's additional constraints
ELASTIC = ("Q_A", "dQ_A")
#: the quantities that depend on the control (the fourth derivative), which jumps at a node:
#: bounded on both sides of it, these rows again at the end of a point (the left side)
CONTROL_DEPENDENT = ("Q_M_motor", "ddQ_A")
#: the tube corners' bound of eq. (34'): rows M_in,i +- M_out,i (beams 1, 1, 2, 2) [N m], its
#: bound one value per beam; only in a point library built for it (it costs evaluations)
CORNER = "M_corner"
#: rows per bound (one per axis unless named) and values per bound in a limits mapping
ROWS = {CORNER: 4}
VALUES = {CORNER: 2}


def bound_rows(names: Sequence[str]) -> dict[str, slice]:
    """The rows of each bound in ``names``, laid out in that order (3 per axis-wise bound)."""
    out, k = {}, 0
    for n in names:
        out[n] = slice(k, k + ROWS.get(n, 3))
        k += ROWS.get(n, 3)
    return out


def limits_of(limits: Mapping[str, FloatArray], names: Sequence[str]) -> FloatArray:
    """The bounds ``names`` of a name -> bound mapping, one per row, concatenated (3 axes each;
    the corner bound's value per beam repeated for the beam's two rows)."""
    out = []
    for n in names:
        v = np.asarray(limits[n], dtype=float).reshape(VALUES.get(n, 3))
        out.append(np.repeat(v, ROWS.get(n, 3) // v.size))
    return np.concatenate(out)


@dataclass(frozen=True)
class PointType:
    """One constraint function of a grid point and its exact derivatives, all (6 d + 1) inputs
    u = (s_0..s_4, T, s_4 left) in one vector and the parameters theta: the payload (2,) of
    :data:`flexsim.model.reduced.PAYLOAD_KEYS`, then the problem's ``param`` (a line's end points):
    g(u, theta), J(u, theta) = dg/du, H(u, theta, lam) = d^2 (lam^T g) / du^2 (theta is the
    NLP's parameter: a new payload or a new motion compiles nothing). The
    rows (:func:`point_rows`) are the bounded quantities ``names`` (:data:`BOUND_NAMES`, the
    corner's only in a library built with them), the problem's extra rows,
    then :data:`CONTROL_DEPENDENT` with the control of the interval before the point (a node's
    left side). The compiled rows are physical (N m, rad/s, ...); ``scale`` (1 / bound)
    normalises them in the NLP (:meth:`with_limits`), so the compiled code does not depend on
    the bounds."""

    g: ca.Function
    jac: ca.Function
    hess: ca.Function
    lb: FloatArray
    ub: FloatArray
    scale: FloatArray

    n_extra: int = 0  # the problem's extra rows (their scale is 1)
    key: str = ""  # the compiled library's cache key: what the rows are (model, problem, code)
    names: tuple[str, ...] = tuple(n for n in BOUND_NAMES if n != CORNER)

    @property
    def rows(self) -> dict[str, slice]:
        """The rows of each bounded quantity (:func:`bound_rows` of :attr:`names`)."""
        return bound_rows(self.names)

    @property
    def m(self) -> int:
        return int(self.g.size1_out(0))

    def with_limits(self, limits: Mapping[str, FloatArray]) -> PointType:
        """The same point with every row divided by its bound in ``limits`` (an infinite bound
        scales by 1: such a row is never in an NLP)."""

        def inv(names: Sequence[str]) -> FloatArray:
            b = limits_of(limits, names)
            return np.where(np.isfinite(b), 1.0 / b, 1.0)

        scale = np.concatenate([inv(self.names), np.ones(self.n_extra), inv(CONTROL_DEPENDENT)])
        return dataclasses.replace(self, scale=scale)


def point_functions(name: str, u: ca.SX, theta: ca.SX, rows: ca.SX) -> list[ca.Function]:
    # common terms merged before differentiating: the left-side rows repeat most of the
    # right-side ones, and each copy would get its own derivative code
    rows = ca.cse(rows)
    lam = ca.SX.sym("lam", rows.shape[0])
    # structural zeros stay out (a point's rows depend on 61 % of its inputs, PTPTOM): fewer
    # entries to evaluate and a sparser KKT system
    J = ca.cse(ca.jacobian(rows, u))
    J_theta = ca.jacobian(rows, theta)
    H, grad = ca.hessian(ca.dot(lam, rows), u)
    out = ca.SX.sym("out", rows.shape[0])
    return [
        ca.Function(f"{name}_g", [u, theta], [rows]),
        # the NLP's Jacobian: with respect to u only (with a line's six end-point values in
        # theta, the derivative with respect to theta is 1.8x the code of this one)
        ca.Function(f"{name}_jac", [u, theta], [J]),
        # CasADi's name for the derivative of {name}_g, with respect to every input, so the
        # reverse mode nlpsol builds (for the parameters' multipliers) exists for the
        # compiled function too; the solves do not evaluate it (calc_lam_p off)
        ca.Function(
            f"jac_{name}_g",
            [u, theta, out],
            [J, J_theta],
            ["i0", "i1", "out_o0"],
            ["jac_o0_i0", "jac_o0_i1"],
        ),
        # with the Lagrangian's gradient J^T lam, a by-product of the Hessian's reverse sweep
        # (FATROP takes both at once; from the Jacobian it cost a second Jacobian evaluation)
        ca.Function(f"{name}_hess", [u, theta, lam], ca.cse([H, grad])),
    ]


def point_rows(
    problem: TimeOptimalProblem, model: ReducedModel, names: Sequence[str]
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(u, theta, rows): the symbolic point input, the parameters (payload, then the
    problem's :attr:`~flexsim.planners.problem.TimeOptimalProblem.param`) and the constraint rows
    (the bounded quantities ``names`` in physical units, the problem's extra rows, then
    Q_M,motor and d2Q_A on the left side).

    The control jumps at a node, and only Q_M and d2Q_A depend on it (affinely, through the
    fourth derivative), so the left side of a node is six more rows of the same point: one
    evaluation covers both sides, their common terms computed once (a separate left-side
    point cost a third of the derivative evaluations)."""
    d = problem.d
    u = ca.SX.sym("u", 6 * d + 1)
    T = u[5 * d]
    s = [u[j * d : (j + 1) * d] for j in range(5)]
    s_left = [*s[:4], u[5 * d + 1 :]]
    flat_names = ("q_M", "dq_M", "ddq_M", "Q_M", "Q_M_motor", "Q_A", "dQ_A", "ddQ_A")
    flat = model.parametric["flat"]
    theta = ca.SX.sym("theta", 2 + problem.param.size)
    payload, p = theta[:2], theta[2:]

    def outputs(sj: list[Any]) -> tuple[list[Any], dict[str, Any]]:
        z = problem.z_of([sj[j] / T**j for j in range(5)], p)
        return z, dict(zip(flat_names, flat(*z, payload), strict=True))

    z, f = outputs(s)
    quantities = {
        "Q_M_motor": f["Q_M_motor"],
        "dq_M": f["dq_M"],
        "d3q_A": z[3],
        "Q_A": f["Q_A"],
        "dQ_A": f["dQ_A"],
        "ddQ_A": f["ddQ_A"],
    }
    if CORNER in names:
        quantities[CORNER] = model.corner_function(*z[:3], payload)
    rows = ca.vertcat(*[quantities[n] for n in names])
    if problem.extra is not None:
        rows = ca.vertcat(rows, problem.extra(s)[0])
    left = outputs(s_left)[1]
    return u, theta, ca.vertcat(rows, *[left[n] for n in CONTROL_DEPENDENT])


def point_type_for(
    problem: TimeOptimalProblem, model: ReducedModel, *, corner: bool = False
) -> PointType:
    """The constraint rows of one grid point with every bound (one compiled library per problem
    kind and model, and with or without the ``corner`` rows of :data:`CORNER`):
    :data:`BOUND_NAMES`, the problem's extra rows, :data:`CONTROL_DEPENDENT` on the left side,
    scaled by the model's own bounds (a solve rescales them with :meth:`PointType.with_limits`
    and sets the bounds it does not use to +-inf).

    The library is found by a key of the model's parameters, the problem's ``key`` and the
    source of the code that builds the rows, so a cached one loads without building the
    symbolic derivatives (about 2 s)."""
    d = problem.d
    names = tuple(n for n in BOUND_NAMES if corner or n != CORNER)
    n_rows = sum(ROWS.get(n, 3) for n in names)
    lb, ub = -np.ones(n_rows), np.ones(n_rows)
    n_extra = 0
    if problem.extra is not None:
        _, elb, eub = problem.extra([ca.SX.sym(f"s{j}", d) for j in range(5)])
        lb, ub = np.concatenate([lb, elb]), np.concatenate([ub, eub])
        n_extra = len(elb)
    # the left side's control-dependent rows
    n_left = 3 * len(CONTROL_DEPENDENT)
    lb, ub = np.concatenate([lb, -np.ones(n_left)]), np.concatenate([ub, np.ones(n_left)])
    # this module, the problems' chains and everything they import (the model, kinematics,
    # paths): a change in any of them builds the rows anew
    code = source_digest(__name__, "flexsim.planners.problems")
    # the bounds only scale the rows, and the payload and the problem's param (the motion)
    # are inputs (outside the compiled code): changing any of them recompiles nothing
    params = model.params.digest(without=("limits.", "payload.", "path.start", "path.end"))
    key = hashlib.sha256(
        f"{problem.kind}|{problem.key}|{problem.param.size}|{params}|{code}|{names}".encode()
    )
    name = f"{problem.kind}_point" + ("_corner" if corner else "")
    functions = [f"{name}_g", f"{name}_jac", f"jac_{name}_g", f"{name}_hess"]

    def build() -> list[ca.Function]:
        return point_functions(name, *point_rows(problem, model, names))

    lib = cached_library(name, key.hexdigest(), functions, build, enabled=model.compiled)
    g, jac, hess = lib[functions[0]], lib[functions[1]], lib[functions[3]]
    point = PointType(g, jac, hess, lb, ub, np.ones(lb.size), n_extra, key.hexdigest(), names)
    return point.with_limits(model_limits(model))


def model_limits(model: ReducedModel) -> dict[str, FloatArray]:
    """The bounds of :data:`BOUND_NAMES` in the model's parameter file (d2Q_A and the corner:
    none, +inf)."""
    lim = model.params.limits
    out = {
        n: np.asarray(getattr(lim, n), dtype=float)
        for n in BOUND_NAMES
        if n not in ("ddQ_A", CORNER)
    }
    out["ddQ_A"] = np.full(3, np.inf)
    out[CORNER] = np.full(VALUES[CORNER], np.inf)
    return out


def point_bounds(
    point: PointType, names: Sequence[str], left: bool, skip: Sequence[str] = ()
) -> tuple[FloatArray, FloatArray]:
    """Row bounds of a point: the bounds in ``names``, +-inf for the others and for those in
    ``skip``; the left side's rows (of those in ``names``) only if ``left`` (a node between
    two intervals)."""
    lb, ub = point.lb.copy(), point.ub.copy()
    for n, r in point.rows.items():
        if n not in names or n in skip:
            lb[r] = -np.inf
            ub[r] = np.inf
    n_left = 3 * len(CONTROL_DEPENDENT)
    for k, n in enumerate(CONTROL_DEPENDENT):
        r = slice(point.m - n_left + 3 * k, point.m - n_left + 3 * k + 3)
        if not left or n not in names:
            lb[r] = -np.inf
            ub[r] = np.inf
    return lb, ub

"""Geometric paths r(sigma), sigma in [0, 1], and the link-angle chain rule of eq. (24).

A path is a CasADi function of the scalar path coordinate. Through the analytic IK, q_A(sigma)
and its time derivatives up to order 4 follow exactly from (sigma, dsigma, ..., sigma'''') by the
chain rule (eq. 24 for r, the same rule once more through the IK).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.codegen.library import MappedEvaluator, compile_function
from flexsim.infra.errors import InputError
from flexsim.model.kinematics import Kinematics, UnreachableError
from flexsim.model.params import RobotParams
from flexsim.model.symbolic import time_derivatives

__all__ = ["LINE_FAMILY", "Path", "UnreachableError"]

FloatArray = NDArray[np.float64]


def _line_family() -> ca.Function:
    s, p = ca.SX.sym("sigma"), ca.SX.sym("p", 6)
    return ca.Function("line", [s, p], [p[0:3] + (p[3:6] - p[0:3]) * s], ["sigma", "p"], ["r"])


#: the straight lines of eq. (32) as one family: (sigma, p = (start, end)) -> r(sigma) [m]
LINE_FAMILY = _line_family()


@dataclass(frozen=True)
class Path:
    """A TCP path r(sigma) (sigma in [0, 1]) for one arm and elbow branch.

    Build with :meth:`line` or :meth:`from_params`; any CasADi-differentiable ``r`` works.
    """

    r: ca.Function  # sigma (1x1) -> point (3x1), world frame [m]
    kinematics: Kinematics
    name: str = "path"
    #: the path as a member of a family, r(sigma) = r_family(sigma, values): the family's
    #: function (sigma, p) -> point and this path's numeric p. Code built on the family (the
    #: planners' compiled rows) serves every member: a new line compiles nothing. None: only
    #: ``r`` (the compiled rows are then specific to this path).
    family: ca.Function | None = None
    family_values: FloatArray | None = None

    @classmethod
    def line(cls, start: ArrayLike, end: ArrayLike, kinematics: Kinematics) -> Path:
        """The straight line of eq. (32) from ``start`` to ``end``."""
        a, b = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        if a.shape != (3,) or b.shape != (3,):
            raise InputError(f"line end points must be 3-vectors, got {a.tolist()}, {b.tolist()}")
        if np.linalg.norm(b - a) < 1e-9:
            raise InputError(f"line end points are equal: {a.tolist()}; a path needs length > 0")
        s = ca.SX.sym("sigma")
        path = cls(
            ca.Function("r", [s], [ca.DM(a) + (ca.DM(b) - ca.DM(a)) * s]),
            kinematics,
            "line",
            family=LINE_FAMILY,
            family_values=np.concatenate([a, b]),
        )
        path.check_reachable()
        return path

    @classmethod
    def from_params(cls, params: RobotParams) -> Path:
        """The paper's straight line (eq. 32) with the parameter file's end points."""
        return cls.line(params.path.start, params.path.end, Kinematics.from_params(params))

    def points(self, sigma: ArrayLike) -> FloatArray:
        """r(sigma) for sigma of shape (n,), result (n, 3)."""
        s = np.atleast_1d(np.asarray(sigma, dtype=float))
        return np.asarray(self.r(s[None, :])).T

    def check_reachable(self, n: int = 2001) -> None:
        """Raise :class:`UnreachableError` naming the first sigma whose point is out of reach."""
        sigma = np.linspace(0.0, 1.0, n)
        try:
            self.kinematics.check_reachable(self.points(sigma), what="path point")
        except UnreachableError as e:
            raise UnreachableError(
                f"path '{self.name}' leaves the workspace at sigma = {sigma[e.index]:.4f}: {e}",
                index=e.index,
            ) from None

    @property
    def length(self) -> float:
        """Arc length [m] (by dense sampling)."""
        p = self.points(np.linspace(0.0, 1.0, 2001))
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))

    @cached_property
    def joint_chain(self) -> ca.Function:
        """(sigma, dsigma, ddsigma, d3sigma, d4sigma) -> (q_A, dq_A, ddq_A, d3q_A, d4q_A), eq. (24).

        Scalar inputs, 3-vector outputs; call with rows of n samples for vectorised evaluation.
        """
        s = [ca.SX.sym(f"s{k}") for k in range(5)]
        q = self.kinematics.ik_expr(self.r(s[0]))
        return ca.Function("path_joint_chain", s, ca.cse(time_derivatives(q, s, 4)))

    @cached_property
    def joint_chain_family(self) -> ca.Function:
        """(sigma, ..., d4sigma, p) -> (q_A, ..., d4q_A): :attr:`joint_chain` for every member
        p of the path's family (eq. 24 through the IK); ValueError for a path without one."""
        if self.family is None:
            raise InputError(f"path '{self.name}' belongs to no family of paths")
        s = [ca.SX.sym(f"s{k}") for k in range(5)]
        p = ca.SX.sym("p", self.family.size1_in(1))
        q = self.kinematics.ik_expr(self.family(s[0], p))
        return ca.Function("path_joint_chain_family", [*s, p], ca.cse(time_derivatives(q, s, 4)))

    @cached_property
    def tcp_chain(self) -> ca.Function:
        """(sigma, ..., d4sigma) -> (r, dr/dt, ..., d4r/dt4), eq. (24)."""
        s = [ca.SX.sym(f"s{k}") for k in range(5)]
        return ca.Function("path_tcp_chain", s, time_derivatives(self.r(s[0]), s, 4))

    def joint_derivatives(self, sigma_derivs: ArrayLike) -> FloatArray:
        """q_A and its time derivatives 1..4 for samples of sigma and its derivatives.

        Args:
            sigma_derivs: (5, n): sigma, dsigma, ..., sigma''''.

        Returns:
            (5, n, 3).
        """
        sd = np.asarray(sigma_derivs, dtype=float)
        if sd.ndim != 2 or sd.shape[0] != 5:
            raise InputError(f"sigma_derivs must have shape (5, n), got {sd.shape}")
        self.kinematics.check_reachable(self.points(sd[0]), what="path point")
        if self._family_evaluator is not None and self.family_values is not None:
            p = np.broadcast_to(self.family_values, (sd.shape[1], len(self.family_values)))
            return np.stack(self._family_evaluator(*[sd[k][:, None] for k in range(5)], p))
        out = self.joint_chain(*[sd[k][None, :] for k in range(5)])
        return np.stack([np.asarray(o).T for o in out])

    @cached_property
    def _family_evaluator(self) -> MappedEvaluator | None:
        """:attr:`joint_chain_family` compiled (one library for every member of the family),
        10x faster than the VM on the planners' dense samples; None for a path of no family."""
        if self.family is None:
            return None
        return MappedEvaluator(compile_function(self.joint_chain_family))

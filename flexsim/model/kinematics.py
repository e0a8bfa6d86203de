"""Kinematics of the 3-axis articulated arm: forward kinematics, analytic IK, Jacobians.

Frames (see ``models/elrob.toml``): axis 1 rotates about the world z axis; axes 2 and 3 rotate
about the arm plane's horizontal axis -y, so q_A2 is the elevation of link 1 and q_A3 the angle of
link 2 relative to link 1. Link i lies along the x axis of its frame R_i:

    R_1 = R_z(q1) R_{-y}(q2),   R_2 = R_z(q1) R_{-y}(q2 + q3)
    p_elbow = s + R_1 (l1, 0, 0),   p_tcp = p_elbow + R_2 (l2, 0, 0)

The expressions are CasADi (SX or MX), so the same code serves the reduced model, the planners'
chain rule (eq. 24) and numeric evaluation (through :func:`numeric`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.codegen.library import MappedEvaluator
from flexsim.infra.errors import InputError
from flexsim.model.params import RobotParams

__all__ = ["Kinematics", "UnreachableError", "rot_neg_y", "rot_z"]

FloatArray = NDArray[np.float64]


class UnreachableError(InputError):
    """A Cartesian point outside the arm's workspace (message: the point and the reach).

    ``index`` is the position of the first offending point in the checked array.
    """

    def __init__(self, message: str, index: int = 0) -> None:
        super().__init__(message)
        self.index = index


def rot_z(a: Any) -> Any:
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def rot_neg_y(a: Any) -> Any:
    """Rotation by ``a`` about -y: x -> (cos a, 0, sin a), so a positive angle lifts the link."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))


@dataclass(frozen=True)
class Kinematics:
    """Forward / inverse kinematics of the arm (link lengths and shoulder from the parameters)."""

    shoulder: FloatArray
    l1: float
    l2: float
    elbow_up: bool = True

    @classmethod
    def from_params(cls, params: RobotParams) -> Kinematics:
        return cls(
            shoulder=np.asarray(params.shoulder, dtype=float),
            l1=float(params.link_lengths[0]),
            l2=float(params.link_lengths[1]),
            elbow_up=params.path.elbow_up,
        )

    # ---- symbolic --------------------------------------------------------------------------
    def frames(self, q: Any) -> tuple[Any, Any, Any]:
        """Rotation matrices (R_0 of the shoulder housing, R_1 of link 1, R_2 of link 2)."""
        R0 = rot_z(q[0])
        return R0, R0 @ rot_neg_y(q[1]), R0 @ rot_neg_y(q[1] + q[2])

    def elbow(self, q: Any) -> Any:
        """Elbow (axis 3) position, world frame [m]."""
        _, R1, _ = self.frames(q)
        return ca.DM(self.shoulder) + R1 @ ca.DM([self.l1, 0.0, 0.0])

    def tcp(self, q: Any) -> Any:
        """TCP position (end of link 2), world frame [m]."""
        _, _, R2 = self.frames(q)
        return self.elbow(q) + R2 @ ca.DM([self.l2, 0.0, 0.0])

    def angular_jacobians(self, q: Any) -> tuple[Any, Any, Any]:
        """World angular-velocity Jacobians (3 x 3) of shoulder housing, link 1, link 2."""
        ez = ca.DM([0.0, 0.0, 1.0])
        a = rot_z(q[0]) @ ca.DM([0.0, -1.0, 0.0])  # axis of joints 2 and 3
        zero = ca.DM.zeros(3, 1)
        return ca.horzcat(ez, zero, zero), ca.horzcat(ez, a, zero), ca.horzcat(ez, a, a)

    def ik_expr(self, p: Any) -> Any:
        """Analytic inverse kinematics as an expression (no reach check: see :meth:`ik`)."""
        d = p - ca.DM(self.shoulder)
        q1 = ca.atan2(d[1], d[0])
        rho = ca.sqrt(d[0] ** 2 + d[1] ** 2)
        c3 = (rho**2 + d[2] ** 2 - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        q3 = -ca.acos(c3) if self.elbow_up else ca.acos(c3)
        q2 = ca.atan2(d[2], rho) - ca.atan2(self.l2 * ca.sin(q3), self.l1 + self.l2 * ca.cos(q3))
        return ca.vertcat(q1, q2, q3)

    # ---- numeric ---------------------------------------------------------------------------
    @cached_property
    def _functions(self) -> dict[str, ca.Function]:
        q = ca.SX.sym("q", 3)
        p = ca.SX.sym("p", 3)
        e, t = self.elbow(q), self.tcp(q)
        return {
            "elbow": ca.Function("elbow", [q], [e]),
            "tcp": ca.Function("tcp", [q], [t]),
            "J_elbow": ca.Function("J_elbow", [q], [ca.jacobian(e, q)]),
            "J_tcp": ca.Function("J_tcp", [q], [ca.jacobian(t, q)]),
            "ik": ca.Function("ik", [p], [self.ik_expr(p)]),
            "fk": ca.Function("fk", [q], [e, t]),
        }

    @cached_property
    def _mapped(self) -> dict[str, MappedEvaluator]:
        """fk and ik over many points without DM conversions (they cost as much as the work)."""
        return {k: MappedEvaluator(self._functions[k]) for k in ("fk", "ik")}

    def fk(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(elbow, tcp) positions for q of shape (3,) or (n, 3); results of the same shape."""
        e, t = self._mapped["fk"](_as_points(q, "q"))
        return _shape_like(e, q), _shape_like(t, q)

    def jacobian_tcp(self, q: ArrayLike) -> FloatArray:
        """d p_tcp / d q (3 x 3) at one pose."""
        return np.asarray(self._functions["J_tcp"](np.asarray(q, dtype=float)))

    def jacobian_elbow(self, q: ArrayLike) -> FloatArray:
        """d p_elbow / d q (3 x 3) at one pose."""
        return np.asarray(self._functions["J_elbow"](np.asarray(q, dtype=float)))

    @property
    def reach(self) -> tuple[float, float]:
        """(inner, outer) radius of the workspace around the shoulder [m]."""
        return abs(self.l1 - self.l2), self.l1 + self.l2

    def check_reachable(self, p: ArrayLike, *, margin: float = 1e-9, what: str = "point") -> None:
        """Raise :class:`UnreachableError` naming the first point outside the workspace."""
        pts = _as_points(p, what)
        d = pts - self.shoulder
        r = np.linalg.norm(d, axis=1)
        rho = np.hypot(d[:, 0], d[:, 1])
        lo, hi = self.reach
        bad = np.flatnonzero((r > hi - margin) | (r < lo + margin) | (rho < 1e-9))
        if bad.size:
            i = int(bad[0])
            raise UnreachableError(
                f"{what} {i} = {np.round(pts[i], 6).tolist()} m is out of reach: distance from "
                f"the shoulder {r[i]:.6g} m, reachable {lo:.6g} < r < {hi:.6g} m off the "
                f"vertical axis (horizontal distance {rho[i]:.3g} m)",
                index=i,
            )

    def ik(self, p: ArrayLike) -> FloatArray:
        """Link angles q_A for TCP point(s) p, shape (3,) or (n, 3), on this elbow branch.

        Raises:
            UnreachableError: a point at or beyond full stretch, inside the inner radius, or on
                the vertical axis (where q_A1 is undefined).
        """
        pts = _as_points(p, "point")
        self.check_reachable(pts)
        (q,) = self._mapped["ik"](pts)
        return _shape_like(q, p)


def _as_points(p: ArrayLike, what: str) -> FloatArray:
    a = np.asarray(p, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{what} must have shape (3,) or (n, 3), got {np.shape(p)}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{what} must be finite, got {np.asarray(p).tolist()}")
    return a


def _shape_like(a: FloatArray, like: ArrayLike) -> FloatArray:
    return a[0] if np.ndim(like) == 1 else a

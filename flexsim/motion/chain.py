"""Integrator chains x'''' = u with u piecewise constant: the trajectories of eqs. (28) and (30).

On N equal intervals of [0, T] the chain is integrated exactly: within interval k, with
dt = t - t_k,

    x^(j)(t) = sum_{i=0}^{3-j} x_k^(j+i) dt^i / i!  +  u_k dt^(4-j) / (4-j)!,   j = 0..3,
    x^(4)(t) = u_k,

so sampling at any rate is exact (no interpolation error).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import factorial
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError

if TYPE_CHECKING:
    from flexsim.model.kinematics import Kinematics
    from flexsim.motion.path import Path

__all__ = ["CHAIN_VARIABLES", "ChainSpline", "PlanChain", "chain_matrices"]

FloatArray = NDArray[np.float64]


def chain_matrices(h: float) -> tuple[FloatArray, FloatArray]:
    """A (4, 4), B (4,) of the exact step x_{k+1} = A x_k + B u_k of x'''' = u over time h,
    for the state (x, x', x'', x''')."""
    A = np.zeros((4, 4))
    for j in range(4):
        for i in range(4 - j):
            A[j, j + i] = h**i / factorial(i)
    B = np.array([h ** (4 - j) / factorial(4 - j) for j in range(4)])
    return A, B


@dataclass(frozen=True)
class ChainSpline:
    """x'''' = u, u piecewise constant on N equal intervals of [0, T].

    Attributes:
        T: duration [s].
        nodes: (N + 1, 4, d): x and its derivatives 1..3 at the interval ends (physical units).
        u: (N, d): the fourth derivative on each interval.
    """

    T: float
    nodes: FloatArray
    u: FloatArray

    def __post_init__(self) -> None:
        n = self.u.shape[0]
        if self.nodes.shape[0] != n + 1 or self.nodes.shape[1] != 4:
            raise InputError(f"nodes must have shape ({n + 1}, 4, d), got {self.nodes.shape}")

    @property
    def N(self) -> int:
        return int(self.u.shape[0])

    @property
    def h(self) -> float:
        return self.T / self.N

    @property
    def knots(self) -> FloatArray:
        # the last knot is T itself, so a trajectory file's t_grid gives back T exactly
        return np.linspace(0.0, self.T, self.N + 1)

    def derivatives(self, t: ArrayLike, *, side: str = "right") -> FloatArray:
        """(5, n, d): x and its derivatives 1..4 at times t (held at the end values outside).

        At a knot the fourth derivative jumps: ``side="right"`` gives the interval starting
        there (the default), ``"left"`` the one ending there; x to x^(3) are continuous."""
        if side not in ("right", "left"):
            raise InputError(f"side must be 'right' or 'left', got {side!r}")
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.T)
        # within 1e-9 of an interval of a knot counts as on it (knot times carry rounding)
        if side == "right":
            k = np.clip(np.floor(tt / self.h + 1e-9).astype(int), 0, self.N - 1)
        else:
            k = np.clip(np.ceil(tt / self.h - 1e-9).astype(int) - 1, 0, self.N - 1)
        dt = (tt - k * self.h)[:, None]
        x = self.nodes[k]  # (n, 4, d)
        u = self.u[k]  # (n, d)
        out = np.empty((5, len(tt), self.nodes.shape[2]))
        for j in range(4):
            acc = np.zeros_like(u)
            for i in range(4 - j):
                acc = acc + x[:, j + i] * dt**i / factorial(i)
            out[j] = acc + u * dt ** (4 - j) / factorial(4 - j)
        out[4] = u
        return out

    @classmethod
    def from_controls(cls, T: float, x0: ArrayLike, u: ArrayLike) -> ChainSpline:
        """Integrate the chain from the state x0 (4, d) with controls u (N, d)."""
        ua = np.atleast_2d(np.asarray(u, dtype=float))
        x = np.asarray(x0, dtype=float).reshape(4, -1)
        A, B = chain_matrices(T / ua.shape[0])
        nodes = [x]
        for uk in ua:
            x = A @ x + np.outer(B, uk)
            nodes.append(x)
        return cls(float(T), np.stack(nodes), ua)


#: how a stored chain gives the flat output z = q_A
CHAIN_VARIABLES = ("q_A", "sigma")


@dataclass(frozen=True)
class PlanChain:
    """A plan's integrator chain as its trajectory file keeps it: evaluated exactly at any time.

    ``variable`` ``"q_A"``: the chain is the flat output itself (PTPTOM, eq. 30, d = 3);
    ``"sigma"``: the path coordinate of the straight TCP line ``line`` (start and end, (2, 3)),
    mapped to q_A by the IK and the chain rule of eq. (24) (PCTOM, eq. 28, d = 1). ``t0`` is
    the trajectory time of the chain's t = 0.
    """

    spline: ChainSpline
    variable: str
    line: FloatArray | None = None
    t0: float = 0.0
    #: the line's Path per kinematics (building one compiles its chain rule)
    _paths: dict[int, tuple[Any, Any]] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.variable not in CHAIN_VARIABLES:
            raise InputError(
                f"chain variable must be one of {CHAIN_VARIABLES}, got {self.variable!r}"
            )
        d = self.spline.nodes.shape[2]
        if self.variable == "q_A" and d != 3:
            raise InputError(f"a q_A chain has 3 components, got {d}")
        line_shape = None if self.line is None else np.shape(self.line)
        if self.variable == "sigma" and (d != 1 or line_shape != (2, 3)):
            raise InputError(
                f"a sigma chain has 1 component and a line (2, 3), got {d} and {line_shape}"
            )

    @property
    def t_grid(self) -> FloatArray:
        """The N + 1 knot times (trajectory time)."""
        return self.t0 + self.spline.knots

    def flat_output(
        self, t: ArrayLike, kinematics: Kinematics | None = None, *, side: str = "right"
    ) -> FloatArray:
        """z = q_A and its derivatives 1..4 at trajectory times t inside the chain, (5, n, 3);
        a sigma chain needs the robot's ``kinematics``
        (:class:`flexsim.model.kinematics.Kinematics`)."""
        x = self.spline.derivatives(np.asarray(t, dtype=float) - self.t0, side=side)
        if self.variable == "q_A":
            return x
        return np.asarray(self.path(kinematics).joint_derivatives(x[:, :, 0]))

    def path(self, kinematics: Kinematics | None) -> Path:
        """A sigma chain's line as a :class:`flexsim.motion.path.Path` of ``kinematics`` (built once
        per kinematics: building one compiles its chain rule)."""
        if kinematics is None:
            raise InputError("a sigma chain (PCTOM) needs the kinematics to give q_A")
        kin_path = self._paths.get(id(kinematics))
        if kin_path is None or kin_path[0] is not kinematics:
            from flexsim.motion.path import Path

            assert self.line is not None
            kin_path = (kinematics, Path.line(self.line[0], self.line[1], kinematics))
            self._paths[id(kinematics)] = kin_path
        return kin_path[1]

"""Integrator chains x'''' = u with u piecewise constant: the trajectories of eqs. (28) and (30).

On N equal intervals of [0, T] the chain is integrated exactly: within interval k, with
dt = t - t_k,

    x^(j)(t) = sum_{i=0}^{3-j} x_k^(j+i) dt^i / i!  +  u_k dt^(4-j) / (4-j)!,   j = 0..3,
    x^(4)(t) = u_k,

so sampling at any rate is exact (no interpolation error).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ChainSpline", "chain_matrices"]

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
            raise ValueError(f"nodes must have shape ({n + 1}, 4, d), got {self.nodes.shape}")

    @property
    def N(self) -> int:
        return int(self.u.shape[0])

    @property
    def h(self) -> float:
        return self.T / self.N

    @property
    def knots(self) -> FloatArray:
        return np.arange(self.N + 1, dtype=float) * self.h

    def derivatives(self, t: ArrayLike) -> FloatArray:
        """(5, n, d): x and its derivatives 1..4 at times t (held at the end values outside)."""
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.T)
        k = np.minimum((tt / self.h).astype(int), self.N - 1)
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

"""Symbolic helpers: exact time derivatives of CasADi expressions along derivative chains.

A quantity g(x_0, x_1, ..., x_k) where x_{j+1} = d x_j / dt has the total time derivative

    dg/dt = sum_j (dg/dx_j) x_{j+1}

(forward-mode directional derivatives, ``ca.jtimes``). Applied repeatedly this is the chain rule
of eq. (24) for a path r(sigma) and the differentiation of eq. (15) that yields eq. (16).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import casadi as ca

from flexsim.infra.errors import InputError

__all__ = ["time_derivative", "time_derivatives"]


def time_derivative(expr: Any, chain: Sequence[Any]) -> Any:
    """d expr / dt, where ``chain[j + 1]`` is the time derivative of ``chain[j]``.

    ``expr`` may depend on ``chain[0] .. chain[-2]``; a dependence on ``chain[-1]`` would need a
    further derivative that the chain does not hold and raises ``ValueError``.
    """
    if ca.depends_on(expr, chain[-1]):
        raise InputError("expression depends on the last element of the chain; extend the chain")
    out = ca.SX.zeros(expr.shape) if isinstance(expr, ca.SX) else ca.MX.zeros(expr.shape)
    for x, dx in itertools.pairwise(chain):
        if ca.depends_on(expr, x):
            out = out + ca.jtimes(expr, x, dx)
    return out


def time_derivatives(expr: Any, chain: Sequence[Any], order: int) -> list[Any]:
    """[expr, d expr/dt, ..., d^order expr/dt^order] along the derivative chain."""
    out = [expr]
    for _ in range(order):
        out.append(time_derivative(out[-1], chain))
    return out

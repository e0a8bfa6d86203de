"""Polynomial reference trajectories: rest-to-rest polynomials in the path coordinate.

The degree-(2k+1) rest-to-rest polynomial s(tau), tau = t / T in [0, 1], has s(0) = 0, s(1) = 1
and derivatives 1..k zero at both ends. Degree 9 (k = 4) makes the flat output four times
continuously differentiable with zero derivatives at rest, as eq. (16) needs for a continuous
Q_M; the paper's figure-6 reference ("five times continuous", 1.05 s, 2.1 m, 18 m/s^2) is this
polynomial on the line of eq. (32).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError
from flexsim.model.reduced import ReducedModel
from flexsim.motion.path import Path
from flexsim.motion.trajectory import Trajectory, sample_trajectory

__all__ = ["PathPolynomial", "polynomial_trajectory", "rest_to_rest_polynomial"]

FloatArray = NDArray[np.float64]


def rest_to_rest_polynomial(degree: int = 9) -> Polynomial:
    """s(tau) of odd ``degree`` = 2k + 1: s(0) = 0, s(1) = 1, s^(j)(0) = s^(j)(1) = 0 for j <= k."""
    if degree < 1 or degree % 2 == 0:
        raise InputError(f"degree must be odd and >= 1, got {degree}")
    k = (degree - 1) // 2
    # s' is proportional to tau^k (1 - tau)^k: zero to order k - 1 at both ends, so s^(1..k) are
    # zero there; integrating and normalising avoids an ill-conditioned monomial solve.
    ds = Polynomial([0.0, 1.0]) ** k * Polynomial([1.0, -1.0]) ** k
    s = ds.integ()
    return s / s(1.0)


@dataclass(frozen=True)
class PathPolynomial:
    """sigma(t) = s(t / T) along ``path``: a
    :class:`~flexsim.motion.trajectory.FlatOutputSource`."""

    path: Path
    duration: float
    degree: int = 9

    def __post_init__(self) -> None:
        if not np.isfinite(self.duration) or self.duration <= 0:
            raise InputError(f"duration must be > 0 s, got {self.duration}")

    @cached_property
    def _derivs(self) -> list[Polynomial]:
        s = rest_to_rest_polynomial(self.degree)
        return [s.deriv(k) if k else s for k in range(5)]

    def sigma_derivatives(self, t: ArrayLike) -> FloatArray:
        """(5, n): sigma and its time derivatives 1..4 (held at rest outside [0, T])."""
        tau = np.clip(np.asarray(t, dtype=float) / self.duration, 0.0, 1.0)
        return np.stack([p(tau) / self.duration**k for k, p in enumerate(self._derivs)])

    def flat_output(self, t: FloatArray) -> FloatArray:
        return self.path.joint_derivatives(self.sigma_derivatives(t))

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "polynomial",
            "degree": self.degree,
            "duration": self.duration,
            "path": self.path.name,
        }

    def peak_path_acceleration(self) -> float:
        """max |d^2 r / dt^2| for a straight path: L max|s''| / T^2 [m/s^2]."""
        tau = np.linspace(0.0, 1.0, 20001)
        return float(self.path.length * np.max(np.abs(self._derivs[2](tau))) / self.duration**2)


def polynomial_trajectory(
    model: ReducedModel,
    path: Path,
    duration: float,
    *,
    degree: int = 9,
    dt: float | None = None,
) -> Trajectory:
    """The degree-``degree`` rest-to-rest reference along ``path``, sampled every ``dt``
    (default the 400 us control cycle), with every field from the flatness maps."""
    src = PathPolynomial(path, duration, degree)
    probe = np.linspace(0.0, duration, 2)
    src.flat_output(probe)  # fail early on an unreachable path
    traj = sample_trajectory(model, src, dt=dt)
    sigma = src.sigma_derivatives(traj.t)[:4].T
    return dataclasses.replace(traj, sigma=sigma)

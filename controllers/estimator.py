"""The joint-torque estimate of eq. (20) from the two accelerometers.

    Q_A ~ m_2 (d 2v_2 / d dq_A)^T 2a_1  +  m_3 (d 3v_3 / d dq_A)^T 3a_2                    (20)

``2a_1`` and ``3a_2`` are what the accelerometers at the third axis and at the TCP read (specific
force, gravity included, in their own frames R_1 and R_2); the Jacobians are the partial
velocities of the two sensor points expressed in the same frames, evaluated at the *motor*
angles (the paper: q_A is not measured, q_M is close to it and the accelerations dominate).

Lumped masses (the paper's m_2, m_3: mass at the third axis and at the tip, inertias ignored):
the rule here is a least-squares fit of eq. (20), at the exact link angles, to the reduced model's
exact Q_A of eq. (13) over seeded random states around the configured path
(:func:`fit_lumped_masses`). That keeps the estimator's only approximation the paper's one
(point masses at the two sensors), instead of a hand-split of the tubes' mass.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from flexsim.model.reduced import ReducedModel

__all__ = ["LumpedMasses", "estimator_basis", "estimator_expr", "fit_lumped_masses"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LumpedMasses:
    """m_2 (third axis) and m_3 (tip) of eq. (20) and how well the fit reproduces Q_A."""

    m2: float  # [kg]
    m3: float  # [kg]
    fit_rms: FloatArray  # (3,) RMS of (estimate - exact Q_A) over the fit samples [N m]
    Q_A_rms: FloatArray  # (3,) RMS of the exact Q_A over the fit samples [N m]
    n_samples: int


def estimator_basis(model: ReducedModel, q: Any, a1: Any, a2: Any) -> tuple[Any, Any]:
    """The two terms of eq. (20) per unit mass: (J_2^T a_1, J_3^T a_2), each (3,)."""
    kin = model.kinematics
    _, R1, R2 = kin.frames(q)
    s = model.params.sensors
    p1 = kin.elbow(q) + R1 @ ca.DM(s.imu_elbow_offset)
    p2 = kin.tcp(q) + R2 @ ca.DM(s.imu_tcp_offset)
    J1 = R1.T @ ca.jacobian(p1, q)  # d 2v_2 / d dq_A in the sensor frame R_1
    J2 = R2.T @ ca.jacobian(p2, q)
    return J1.T @ a1, J2.T @ a2


def estimator_expr(model: ReducedModel, masses: LumpedMasses, q: Any, a1: Any, a2: Any) -> Any:
    """Eq. (20) as a CasADi expression of the angles q (the motor angles in use) and a1, a2."""
    b1, b2 = estimator_basis(model, q, a1, a2)
    return masses.m2 * b1 + masses.m3 * b2


def fit_lumped_masses(model: ReducedModel, *, n: int = 400, seed: int = 0) -> LumpedMasses:
    """Least-squares m_2, m_3 of eq. (20) against the exact Q_A of eq. (13).

    Samples: ``n`` states with link angles at random points of the configured path plus up to
    +-0.2 rad, speeds up to half the link-side speed limits and accelerations up to 30 rad/s^2
    (the planned motions reach about 20), from ``numpy.random.default_rng(seed)``.
    """
    rng = np.random.default_rng(seed)
    p = model.params
    kin = model.kinematics
    sig = rng.uniform(0.0, 1.0, n)
    pts = np.outer(1 - sig, p.path.start) + np.outer(sig, p.path.end)
    q = kin.ik(pts) + rng.uniform(-0.2, 0.2, (n, 3))
    dq = rng.uniform(-0.5, 0.5, (n, 3)) * p.limits.dq_M
    ddq = rng.uniform(-30.0, 30.0, (n, 3))
    z = np.stack([q, dq, ddq, np.zeros_like(q), np.zeros_like(q)])
    Q_A = model.flat_outputs(z)["Q_A"]
    imu = model.imu(q, dq, ddq)
    qs, a1s, a2s = ca.SX.sym("q", 3), ca.SX.sym("a1", 3), ca.SX.sym("a2", 3)
    b1, b2 = estimator_basis(model, qs, a1s, a2s)
    basis = ca.Function("basis", [qs, a1s, a2s], [b1, b2])
    B1, B2 = (np.asarray(v).T for v in basis(q.T, imu["a1"].T, imu["a2"].T))
    A = np.stack([B1.ravel(), B2.ravel()], axis=1)
    (m2, m3), *_ = np.linalg.lstsq(A, Q_A.ravel(), rcond=None)
    resid = (A @ np.array([m2, m3])).reshape(n, 3) - Q_A
    return LumpedMasses(
        m2=float(m2),
        m3=float(m3),
        fit_rms=np.sqrt(np.mean(resid**2, axis=0)),
        Q_A_rms=np.sqrt(np.mean(Q_A**2, axis=0)),
        n_samples=n,
    )

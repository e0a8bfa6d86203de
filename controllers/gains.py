"""Controller gains of eq. (17), diagonal as in the paper, chosen by a stated rule.

Rule (:func:`design_gains`), per axis i at a design pose q (default: the middle of the
configured path), with the two-mass model of the axis (motor inertia M_M,i, link inertia
M_A,ii(q), lumped stiffness K_ii):

* omega_1,i = sqrt(K_ii / M_A,ii): the axis' eigenfrequency with the motor held;
* motor joint PD (both controllers): a second-order loop on the rigid axis inertia
  J_i = M_M,i + M_A,ii with natural frequency r * omega_1,i and damping ratio zeta:
  K_PM = J_i (r omega_1,i)^2, K_DM = 2 zeta J_i r omega_1,i (default r = 0.5, zeta = 1);
* joint-torque feedback (AC only): K_PQ fixed (default 1: the torque loop halves the motor's
  apparent inertia), and K_DQ the value in [0, 0.2] s that maximises the smallest damping ratio
  of the closed-loop two-mass model (``scipy.optimize.minimize_scalar``).

The achieved damping ratios are returned with the gains, so the choice can be checked.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError
from flexsim.model.reduced import ReducedModel

__all__ = ["Gains", "axis_damping", "design_gains"]

#: the gains of eq. (17), in the order of :data:`flexsim.sim.loop_interface.GAINS`
GAIN_FIELDS = ("K_PM", "K_DM", "K_PQ", "K_DQ")

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Gains:
    """Diagonal gains of eq. (17), link side (torques in N m)."""

    K_PM: FloatArray  # (3,) motor angle [N m/rad]
    K_DM: FloatArray  # (3,) motor speed [N m s/rad]
    K_PQ: FloatArray  # (3,) joint torque [-]
    K_DQ: FloatArray  # (3,) joint torque rate [s]
    rule: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("K_PM", "K_DM", "K_PQ", "K_DQ"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise InputError(f"gain {name} must be 3 finite values >= 0, got {v.tolist()}")

    def vector(self) -> FloatArray:
        """The gains of eq. (17), the first part of the :data:`flexsim.sim.loop_interface.GAINS`
        layout (the lumped masses follow: ``ControlLaw.gain_vector``)."""
        return np.concatenate([getattr(self, f) for f in GAIN_FIELDS]).astype(float)

    def without_torque_feedback(self) -> Gains:
        """The same motor gains, K_PQ = K_DQ = 0 (the PD baseline)."""
        z = np.zeros(3)
        return Gains(self.K_PM, self.K_DM, z, z, {**self.rule, "torque_feedback": False})

    def as_dict(self) -> dict[str, Any]:
        return {
            k: np.asarray(getattr(self, k)).tolist() for k in ("K_PM", "K_DM", "K_PQ", "K_DQ")
        } | {"rule": self.rule}


def axis_damping(
    J_M: float, J_A: float, k: float, K_PM: float, K_DM: float, K_PQ: float, K_DQ: float
) -> FloatArray:
    """Damping ratios of the closed-loop two-mass model of one axis (regulation, no delay).

    J_M q_M'' = u - Q, J_A q_A'' = Q, Q = k (q_M - q_A),
    u = -K_PM q_M - K_DM q_M' - K_PQ Q - K_DQ Q'  (eq. 17 with zero references).
    Returns the damping ratio of each eigenvalue (1 for real ones, < 0 if unstable)."""
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [
        -(K_PM + (1 + K_PQ) * k) / J_M,
        (1 + K_PQ) * k / J_M,
        -(K_DM + K_DQ * k) / J_M,
        K_DQ * k / J_M,
    ]
    A[3, 0], A[3, 1] = k / J_A, -k / J_A
    ev = np.linalg.eigvals(A)
    return np.asarray(-ev.real / np.maximum(np.abs(ev), 1e-12))


def design_gains(
    model: ReducedModel,
    q: ArrayLike | None = None,
    *,
    bandwidth_ratio: float = 0.5,
    damping: float = 1.0,
    K_PQ: float = 1.0,
) -> Gains:
    """Gains by the rule in the module docstring.

    Args:
        q: design pose (3,) [rad]; default the IK of the configured path's mid-point.
        bandwidth_ratio: r, motor-loop natural frequency over omega_1 (> 0).
        damping: zeta of the motor loop (> 0).
        K_PQ: joint-torque gain (>= 0).
    """
    if bandwidth_ratio <= 0 or damping <= 0 or K_PQ < 0:
        raise InputError(
            f"bandwidth_ratio and damping must be > 0 and K_PQ >= 0, got {bandwidth_ratio}, "
            f"{damping}, {K_PQ}"
        )
    import scipy.optimize  # 0.7 s to import: only where gains are designed

    p = model.params
    if q is None:
        q = model.kinematics.ik(0.5 * (p.path.start + p.path.end))
    M = model.mass_matrix(np.asarray(q, dtype=float))
    KPM, KDM, KDQ, w1s, zetas, zetas_pd = (np.zeros(3) for _ in range(6))
    for i in range(3):
        J_M, J_A, k = float(model.M_M[i]), float(M[i, i]), float(model.K[i, i])
        w1 = np.sqrt(k / J_A)
        J, w = J_M + J_A, bandwidth_ratio * w1
        KPM[i], KDM[i] = J * w**2, 2 * damping * J * w

        def worst(
            kdq: float, i: int = i, J_M: float = J_M, J_A: float = J_A, k: float = k
        ) -> float:
            return -float(np.min(axis_damping(J_M, J_A, k, KPM[i], KDM[i], K_PQ, kdq)))

        res = scipy.optimize.minimize_scalar(
            worst, bounds=(0.0, 0.2), method="bounded", options={"xatol": 1e-6}
        )
        KDQ[i] = float(res.x)
        w1s[i], zetas[i] = w1, -res.fun
        zetas_pd[i] = np.min(axis_damping(J_M, J_A, k, KPM[i], KDM[i], 0.0, 0.0))
    rule = {
        "design_pose_rad": np.asarray(q, dtype=float).tolist(),
        "bandwidth_ratio": bandwidth_ratio,
        "damping": damping,
        "omega_1_rad_s": w1s.tolist(),
        "min_damping_ratio_ac": zetas.tolist(),
        "min_damping_ratio_pd": zetas_pd.tolist(),
    }
    return Gains(KPM, KDM, np.full(3, float(K_PQ)), KDQ, rule)

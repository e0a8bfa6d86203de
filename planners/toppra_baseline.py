"""TOPP-RA baseline: the second-order time-optimal parametrisation of the same path.

TOPP-RA (the ``toppra`` package) handles constraints of second order in the path coordinate:
the link speed (dq_A = dq_M for a rigid arm) and torques from rigid inverse dynamics,
Q_A,rigid = M_A q'' + G_A q' - Q_G,A, bounded by |Q_A| (with the elastic bounds) and by the
motor torque without the rotor term, |Q_A,rigid / i| <= Q_M,motor. It cannot bound the jerk,
dQ_A or the true motor torque (which needs q_A'''' through eq. 16): its acceleration jumps, so
those are what the 4th-order formulation of PCTOM exists for. :func:`plan_toppra` reports its
time and how far it violates them (sampled at 0.4 ms; the jerk and dQ_A of a discontinuous
acceleration grow without bound as the sampling gets finer).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flexsim.infra.exports import require
from flexsim.model.reduced import ReducedModel
from flexsim.motion.path import Path
from flexsim.motion.trajectory import Trajectory, trajectory_from_samples
from flexsim.planners.bounds import excess_pct

toppra = require("toppra", "baselines", "the TOPP-RA baseline")
require("toppra.algorithm", "baselines", "the TOPP-RA baseline")
require("toppra.constraint", "baselines", "the TOPP-RA baseline")

__all__ = ["ToppraResult", "plan_toppra", "plan_toppra_joint", "toppra_trajectory"]


@dataclass(frozen=True)
class ToppraResult:
    t_e: float
    t: np.ndarray  # samples [s]
    q_A: np.ndarray  # (n, 3)
    dq_A: np.ndarray
    ddq_A: np.ndarray
    violations_pct: dict[str, float]  # worst excess over each bound (% of the bound)

    def summary(self) -> dict[str, object]:
        return {"kind": "toppra", "t_e": self.t_e, "violations_pct": self.violations_pct}


def plan_toppra(
    model: ReducedModel,
    path: Path,
    *,
    elastic_limits: bool = True,
    gridpoints: int = 400,
    dt: float = 4e-4,
) -> ToppraResult:
    """Time-optimal second-order parametrisation of the TCP ``path`` with TOPP-RA."""
    ss = np.linspace(0.0, 1.0, 401)
    return _toppra(
        model,
        ss,
        model.kinematics.ik(path.points(ss)),
        elastic_limits=elastic_limits,
        gridpoints=gridpoints,
        dt=dt,
    )


def plan_toppra_joint(
    model: ReducedModel,
    q_start: np.ndarray,
    q_end: np.ndarray,
    *,
    elastic_limits: bool = True,
    gridpoints: int = 400,
    dt: float = 4e-4,
) -> ToppraResult:
    """The same along the straight line in joint space from ``q_start`` to ``q_end`` (the
    point-to-point baseline: TOPP-RA needs a path)."""
    q0, q1 = np.asarray(q_start, dtype=float), np.asarray(q_end, dtype=float)
    ss = np.linspace(0.0, 1.0, 401)
    q = q0[None, :] + ss[:, None] * (q1 - q0)[None, :]
    return _toppra(model, ss, q, elastic_limits=elastic_limits, gridpoints=gridpoints, dt=dt)


def toppra_trajectory(model: ReducedModel, result: ToppraResult) -> Trajectory:
    """The TOPP-RA motion as a trajectory for the closed loop: jerk and snap are differences of
    the sampled acceleration (spikes where it jumps, at every grid point of the solution) and
    the ends at rest (its acceleration jumps to 0 there too)."""
    dt = float(result.t[1] - result.t[0])
    z = np.stack(
        [
            result.q_A,
            result.dq_A,
            result.ddq_A,
            np.zeros_like(result.q_A),
            np.zeros_like(result.q_A),
        ]
    )
    z[2, [0, -1]] = 0.0
    z[1, [0, -1]] = 0.0
    z[3] = np.gradient(z[2], dt, axis=0)
    z[4] = np.gradient(z[3], dt, axis=0)
    z[3:, [0, -1]] = 0.0
    return trajectory_from_samples(
        model,
        result.t,
        z,
        {"kind": "toppra", "t_e": result.t_e, "violations_pct": result.violations_pct},
    )


def _toppra(
    model: ReducedModel,
    ss: np.ndarray,
    q: np.ndarray,
    *,
    elastic_limits: bool,
    gridpoints: int,
    dt: float,
) -> ToppraResult:
    lim = model.params.limits
    gear = model.params.drives.gear_ratio
    spline = toppra.SplineInterpolator(ss, q)
    inv = model.functions["Q_A_inv"]

    def inverse_dynamics(qq: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return np.asarray(inv(qq, qd, qdd)).ravel()

    zero = np.zeros(3)
    cons: list[Any] = [
        toppra.constraint.JointVelocityConstraint(np.column_stack([-lim.dq_M, lim.dq_M])),
        toppra.constraint.JointTorqueConstraint(
            inverse_dynamics, np.column_stack([-lim.Q_M_motor * gear, lim.Q_M_motor * gear]), zero
        ),
    ]
    if elastic_limits:
        cons.append(
            toppra.constraint.JointTorqueConstraint(
                inverse_dynamics, np.column_stack([-lim.Q_A, lim.Q_A]), zero
            )
        )
    algo = toppra.algorithm.TOPPRA(
        cons,
        spline,
        gridpoints=np.linspace(0, 1, gridpoints + 1),
        parametrizer="ParametrizeConstAccel",
    )
    traj = algo.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise RuntimeError("TOPP-RA found no feasible parametrisation of the path")
    t_e = float(traj.duration)
    t = np.linspace(0.0, t_e, int(np.ceil(t_e / dt - 1e-9)) + 1)
    qa, dqa, ddqa = (np.asarray(traj(t, k)) for k in (0, 1, 2))
    d3 = np.gradient(ddqa, dt, axis=0)
    Q_A = np.array([inverse_dynamics(a, b, c) for a, b, c in zip(qa, dqa, ddqa, strict=True)])
    dQ_A = np.gradient(Q_A, dt, axis=0)
    d4 = np.gradient(d3, dt, axis=0)
    true = model.flat_outputs(np.stack([qa, dqa, ddqa, d3, d4]))  # eq. (16) with the jumps
    checks = {
        "d3q_A": (d3, lim.d3q_A),
        "dQ_A": (dQ_A, lim.dQ_A),
        "Q_M_motor": (true["Q_M_motor"], lim.Q_M_motor),
        "Q_A": (Q_A, lim.Q_A),
        "dq_M": (dqa, lim.dq_M),
    }
    viol = {k: excess_pct(v, b) for k, (v, b) in checks.items()}
    return ToppraResult(t_e, t, qa, dqa, ddqa, viol)

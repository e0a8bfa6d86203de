"""Jerk-limited point-to-point baseline with Ruckig: the third-order time-optimal motion an
industrial controller would run.

Ruckig (the ``ruckig`` package) finds the time-optimal rest-to-rest motion under per-axis limits
of speed, acceleration and jerk, all axes synchronised to finish together. The paper's bounds give
the speed (|dq_M|, taken for the link speed as in TOPP-RA) and the jerk (|q_A'''|); Ruckig needs
an acceleration limit too, which the paper does not have: ``max_acceleration``. Its jerk is
piecewise constant, so the snap q_A'''' the feed-forward of eq. (16) needs is a train of jumps:
:func:`ruckig_trajectory` samples the motion at 0.4 ms and takes the snap as differences of the
sampled jerk, as the closed loop would see it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from flexsim.infra.errors import InputError
from flexsim.infra.exports import require
from flexsim.model.reduced import ReducedModel
from flexsim.motion.trajectory import Trajectory, trajectory_from_samples

__all__ = ["ruckig_trajectory"]


def ruckig_trajectory(
    model: ReducedModel,
    q_start: ArrayLike,
    q_end: ArrayLike,
    max_acceleration: ArrayLike,
    *,
    dt: float | None = None,
) -> Trajectory:
    """The Ruckig motion from ``q_start`` to ``q_end`` [rad] under the parameter file's speed and
    jerk bounds and ``max_acceleration`` [rad/s^2] (3 values), sampled every ``dt`` (default the
    control cycle).

    Raises:
        ValueError: a non-positive acceleration limit, or Ruckig finds no motion.
    """
    rk = require("ruckig", "baselines", "the jerk-limited (Ruckig) baseline")
    InputParameter, Result, Ruckig, RuckigTrajectory = (
        rk.InputParameter,
        rk.Result,
        rk.Ruckig,
        rk.Trajectory,
    )

    acc = np.asarray(max_acceleration, dtype=float).reshape(-1)
    if acc.shape != (3,) or not np.all(np.isfinite(acc)) or np.any(acc <= 0):
        raise InputError(
            f"max_acceleration must be 3 positive values [rad/s^2], got {acc.tolist()}"
        )
    lim = model.params.limits
    inp = InputParameter(3)
    inp.current_position = np.asarray(q_start, dtype=float).tolist()
    inp.target_position = np.asarray(q_end, dtype=float).tolist()
    inp.max_velocity = np.asarray(lim.dq_M, dtype=float).tolist()
    inp.max_acceleration = acc.tolist()
    inp.max_jerk = np.asarray(lim.d3q_A, dtype=float).tolist()
    traj = RuckigTrajectory(3)
    result = Ruckig(3).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise InputError(f"Ruckig found no motion: {result}")
    step = float(model.params.sensors.control_cycle if dt is None else dt)
    t_e = float(traj.duration)
    t = np.linspace(0.0, t_e, int(np.ceil(t_e / step - 1e-9)) + 1)
    z = np.zeros((5, len(t), 3))
    for k, tk in enumerate(t):
        p, v, a = traj.at_time(float(tk))
        z[0, k], z[1, k], z[2, k] = p, v, a
    h = float(t[1] - t[0])
    z[3] = np.gradient(z[2], h, axis=0)
    z[4] = np.gradient(z[3], h, axis=0)
    z[1:, [0, -1]] = 0.0
    meta = {
        "kind": "ruckig",
        "t_e": t_e,
        "max_acceleration": acc.tolist(),
        "max_velocity": inp.max_velocity,
        "max_jerk": inp.max_jerk,
    }
    return trajectory_from_samples(model, t, z, meta)

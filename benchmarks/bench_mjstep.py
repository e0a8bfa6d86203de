"""Benchmark: physics rate of the MJCF robot for N = 4, 8, 16 segments per link.

For each N: ``mj_step(m, d, nstep)`` in C over 1 s of simulated time (5,000 steps at 2e-4 s),
and as the baseline in the same run a Python loop of single ``mj_step`` calls. Median of the
repeats; prints JSON with steps/s and the real-time factor (simulated s per wall s).
Run: ``python benchmarks/bench_mjstep.py``.
"""

from __future__ import annotations

import json
import time

import mujoco
import numpy as np

from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import load_params


def _rate(
    robot_model: mujoco.MjModel,
    q0: np.ndarray,
    motor_qpos: np.ndarray,
    nstep: int,
    loop: bool,
    repeats: int,
) -> float:
    d = mujoco.MjData(robot_model)
    rates = []
    for _ in range(repeats):
        mujoco.mj_resetData(robot_model, d)
        d.qpos[motor_qpos] = q0
        t0 = time.perf_counter()
        if loop:
            for _ in range(nstep):
                mujoco.mj_step(robot_model, d)
        else:
            mujoco.mj_step(robot_model, d, nstep)
        rates.append(nstep / (time.perf_counter() - t0))
    return float(np.median(rates))


def main(repeats: int = 5) -> list[dict[str, float]]:
    params = load_params()
    rows = []
    for n in (4, 8, 16):
        robot = build_robot(params, MjcfOptions(segments=n))
        q0 = robot.kinematics.ik(params.path.start)
        dt = robot.model.opt.timestep
        nstep = round(1.0 / dt)
        c = _rate(robot.model, q0, robot.motor_qpos, nstep, False, repeats)
        py = _rate(robot.model, q0, robot.motor_qpos, nstep, True, repeats)
        rows.append(
            {
                "segments": n,
                "nv": robot.model.nv,
                "steps_per_s_nstep": c,
                "steps_per_s_python_loop": py,
                "realtime_factor_nstep": c * dt,
                "realtime_factor_python_loop": py * dt,
                "nstep_over_loop": c / py,
            }
        )
    print(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()

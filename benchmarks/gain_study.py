"""Study: what the joint-torque gains of axis 1 (eq. 17, diagonal) do to the out-of-plane modes
in closed loop, from the linearised loop of :mod:`flexsim.sim.modes` (MJCF robot, AC, one cycle
sensor delay, the dQ_A filter), at sigma = 0, 0.5, 1 of the path.

The default gain rule (:mod:`flexsim.controllers.gains`) gives K_DQ = 0 on axes 1 and 2: it
maximises the
smallest damping ratio of a two-mass model without delay or filter, and that minimum is the slow
pair, which K_DQ cannot raise. This study asks the real question instead: does a K_PQ or K_DQ on
axis 1 damp the lightly damped second out-of-plane mode? Prints JSON rows {K_PQ1, K_DQ1, sigma,
modes: [[f_Hz, zeta], ...]} of the out-of-plane modes below 20 Hz.
Run: ``python benchmarks/gain_study.py``.
"""

from __future__ import annotations

import json

import numpy as np

from flexsim.controllers.gains import Gains
from flexsim.controllers.laws import make_controller
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.sim.modes import closed_loop_modes


def main() -> None:
    params = load_params()
    model = build_reduced_model(params)
    robot = build_robot(params, MjcfOptions(timestep=float(params.sensors.control_cycle)))
    g0 = make_controller("ac", model).gains
    rows = []
    for kpq in (1.0, 2.0, 4.0):
        for kdq in (0.0, 0.005, 0.01, 0.02, 0.04):
            g = Gains(
                g0.K_PM,
                g0.K_DM,
                np.array([kpq, *g0.K_PQ[1:]]),
                np.array([kdq, *g0.K_DQ[1:]]),
                g0.rule,
            )
            law = make_controller("ac", model, gains=g)
            for s in (0.0, 0.5, 1.0):
                q = model.kinematics.ik(
                    params.path.start + (params.path.end - params.path.start) * s
                )
                modes = [
                    [round(m.frequency_hz, 2), round(m.damping_ratio, 3)]
                    for m in closed_loop_modes(robot, law, q, max_frequency_hz=20.0)
                    if m.label == "out-of-plane"
                ]
                rows.append({"K_PQ1": kpq, "K_DQ1": kdq, "sigma": s, "modes": modes})
    print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

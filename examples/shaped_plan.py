"""The robot's lightly damped modes at the end of the path, and a time-optimal PTPTOM plan with an
input shaper at them planned in (every bound holds on the shaped trajectory), against the plain
elastic plan, both run with AC on the MJCF robot.

Run: ``python examples/shaped_plan.py [--quick]``.
"""

from __future__ import annotations

import argparse
import dataclasses

from flexsim import (
    MjcfOptions,
    MjcfPlant,
    SimOptions,
    build_reduced_model,
    build_robot,
    case_metrics,
    load_params,
    make_shaper,
    simulate,
)
from flexsim.controllers import make_controller
from flexsim.mode_aware import end_pose_modes
from flexsim.planners import PlannerOptions, plan_case


def main(quick: bool) -> dict[str, float]:
    params = load_params()
    model = build_reduced_model(params)
    modes = end_pose_modes(model)
    for m in modes:
        print(
            f"end pose, closed loop: {m.frequency_hz:.2f} Hz, damping ratio "
            f"{m.damping_ratio:.3f}, {m.label}"
        )
    shaper = make_shaper("ei", [m.frequency_hz for m in modes], [m.damping_ratio for m in modes])
    base = PlannerOptions(N=50 if quick else 200)
    shaped = dataclasses.replace(base, shaper=shaper, limits={"ddQ_A": 2e4})
    robot = build_robot(params, MjcfOptions(timestep=float(params.sensors.control_cycle)))
    law = make_controller("ac", model)
    out = {}
    for name, opts in (("elastic", base), ("shaped, d2Q_A bound", shaped)):
        plan = plan_case(model, "ptptom_elastic", opts)
        run = simulate(MjcfPlant(robot), law, plan.trajectory, SimOptions(settle=0.1, hold=0.6))
        rv = case_metrics(run, params).residual_vibration
        print(f"{name}: t_e = {plan.t_e:.4f} s, residual vibration {rv:.3f} m/s^2")
        out[name] = rv
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="plan on N = 50 (default 200)")
    main(ap.parse_args().quick)

"""Plan a time-optimal motion along another straight line with a 3 kg payload, then run it with the
flatness-based controller (AC) on the MJCF robot.

Run: ``python examples/plan_and_run.py [--quick] [--out DIR]`` (``--quick``: a coarse grid).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flexsim import (
    MjcfOptions,
    MjcfPlant,
    SimOptions,
    build_reduced_model,
    build_robot,
    case_metrics,
    load_params,
    simulate,
    write_rrd,
)
from flexsim.controllers import make_controller
from flexsim.motion.path import Path as TcpPath
from flexsim.planners import PlannerOptions, plan_pctom


def main(quick: bool, out: Path) -> dict[str, float]:
    # the payload is known here: the planner's and controller's model and the robot carry it
    params = load_params(overrides={"payload.mass": 3.0})
    model = build_reduced_model(params)
    path = TcpPath.line([1.3, -0.3, -0.4], [1.2, 0.8, 0.4], model.kinematics)
    plan = plan_pctom(model, path, PlannerOptions(N=50 if quick else 200))
    print(
        f"planned: t_e = {plan.t_e:.4f} s, {plan.info.iterations} IPOPT iterations, worst bound "
        f"excess {max(plan.violations_pct.values()):+.3f} %"
    )

    robot = build_robot(params, MjcfOptions(timestep=float(params.sensors.control_cycle)))
    run = simulate(
        MjcfPlant(robot),
        make_controller("ac", model),
        plan.trajectory,
        SimOptions(settle=0.1, hold=0.6 if quick else 1.0),
    )
    m = case_metrics(run, params)
    print(
        f"AC on the MJCF robot: RMS TCP-acceleration error {m.rms_tcp_acc_error:.3f} m/s^2, "
        f"residual vibration {m.residual_vibration:.3f} m/s^2, max |Q_A| "
        f"{max(m.max_abs_Q_A):.0f} N m"
    )
    out.mkdir(parents=True, exist_ok=True)
    rrd = write_rrd(out / "plan_and_run.rrd", {"ac": (run, robot)}, kinematics=model.kinematics)
    print(f"recording: {rrd} (open it with `rerun {rrd}`)")
    return {"t_e": plan.t_e, "residual_vibration": m.residual_vibration}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="plan on N = 50 (default 200)")
    ap.add_argument("--out", type=Path, default=Path("results/examples"))
    a = ap.parse_args()
    main(a.quick, a.out)

"""``flexsim simulate`` and ``flexsim modes``."""

from __future__ import annotations

import argparse

from flexsim.cli.output import print_json, vec
from flexsim.cli.report import Reporter
from flexsim.infra.errors import InputError
from flexsim.infra.files import check_output_file
from flexsim.infra.option_rules import check_options
from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model

__all__ = ["modes", "simulate"]

# the plain names of flexsim.analysis.metrics with a units map, the convention of every command's
# JSON
SIMULATE_UNITS = {
    "rms_tcp_acc_error": "m/s^2",
    "residual_vibration": "m/s^2",
    "residual_low": "m/s^2",
    "residual_high": "m/s^2",
    "stop_error": "m/s^2",
    "max_abs_u_motor": "N m (motor side)",
    "max_abs_Q_A": "N m",
    "realtime_factor": "1 (simulated / wall time)",
    "payload": "kg",
    "adaptation": "kg, m, s (per key's suffix: the adaptation's own record)",
    "residual_axis_share": "1 (x, y, z of the TCP sensor)",
}


def simulate(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.analysis.metrics import (
        RESIDUAL_WINDOW,
        max_abs,
        residual_axis_share,
        residual_bands,
        residual_vibration,
        rms_tcp_acc_error,
        stop_error,
    )
    from flexsim.analysis.rerun_log import check_viewer, record_runs
    from flexsim.controllers.laws import make_controller
    from flexsim.model.mjcf import MjcfOptions, build_robot
    from flexsim.motion.trajectory import Trajectory, TrajectoryFileError, check_trajectory
    from flexsim.sim.handover import AdaptationRecord
    from flexsim.sim.plants import MjcfPlant, ReducedPlant
    from flexsim.sim.simulation import SensorNoise, SimOptions
    from flexsim.sim.simulation import simulate as run_simulation

    # everything that could fail after minutes of simulation is checked first
    check_output_file(args.out, ".npz", "--out", inputs=[args.trajectory])
    if args.rrd is not None:
        check_output_file(args.rrd, ".rrd", "--rrd", inputs=[args.trajectory, args.out])
    check_options(vars(args), cli=True)
    check_viewer(spawn=args.spawn, connect=args.connect)
    traj = Trajectory.load(args.trajectory)
    params = load_params(args.params)
    model = build_reduced_model(params)
    found = check_trajectory(traj, model)
    if found.errors:
        raise TrajectoryFileError(f"{args.trajectory}: " + "; ".join(found.errors))
    for w in found.warnings:
        report.warn(f"{args.trajectory}: {w}")
    law = make_controller(args.controller, model)
    robot = None
    if args.plant == "mjcf":
        robot = build_robot(
            params,
            MjcfOptions(timestep=args.timestep, payload=args.payload, integrator=args.integrator),
        )
        plant: MjcfPlant | ReducedPlant = MjcfPlant(robot)
    else:
        plant = ReducedPlant(model)
    settle = args.settle
    if settle is None:
        from flexsim.adaptive import ADAPTIVE_SETTLE

        settle = ADAPTIVE_SETTLE if args.adaptive else 0.3
    opts = SimOptions(
        settle=settle,
        hold=args.hold,
        sensor_delay=args.delay,
        noise=SensorNoise(acc=args.noise_acc, seed=args.seed),
    )
    adapter = None
    if args.adaptive:
        from flexsim.adaptive import AdaptOptions, PayloadAdapter

        margin = args.adapt_margin
        adapt = AdaptOptions() if margin is None else AdaptOptions(elastic_margin_per_kg=margin)
        # refuses a trajectory it cannot adapt; plans the motion's family (or loads it)
        adapter = PayloadAdapter(law, traj, adapt, progress=report)
    run = run_simulation(plant, law, traj, opts, progress=report, adapter=adapter)
    out = run.save(args.out)
    rrd = None
    if args.rrd or args.spawn or args.connect:
        try:
            rrd = record_runs(
                {args.plant: (run, robot)},
                path=args.rrd,
                kinematics=model.kinematics,
                params=params,
                spawn=args.spawn,
                connect=args.connect,
            )
        except BaseException:
            out.unlink(missing_ok=True)  # the run log and its recording: both or neither
            raise
    held = run.t[-1] - run.duration >= RESIDUAL_WINDOW - 1e-9
    low, high = residual_bands(run) if held else (None, None)
    summary = {
        "controller": args.controller,
        "plant": args.plant,
        "payload": params.payload_mass if args.payload is None else args.payload,
        # the definitions of flexsim.analysis.metrics, as in every summary (the maxima after the
        # settle phase, as case_metrics takes them)
        "rms_tcp_acc_error": rms_tcp_acc_error(run),
        "residual_vibration": residual_vibration(run) if held else None,
        "residual_low": low,
        "residual_high": high,
        "residual_axis_share": residual_axis_share(run) if held else None,
        "stop_error": stop_error(run),
        "max_abs_u_motor": max_abs(run["u_motor"], run),
        "max_abs_Q_A": max_abs(run["Q_A_true"], run),
        "realtime_factor": run.meta["realtime_factor"],
        "adaptation": run.meta.get("adaptation"),
        "out": str(out),
        "rrd": str(rrd) if rrd else None,
    }
    if args.json:
        print_json(summary, units=SIMULATE_UNITS)
        return 0
    resid = summary["residual_vibration"]
    print(
        f"{args.controller.upper()} on the {args.plant} plant: RMS TCP-acceleration error "
        f"{summary['rms_tcp_acc_error']:.4f} m/s^2, residual vibration "
        + (
            f"{resid:.4f} m/s^2"
            if resid is not None
            else f"- (hold shorter than {RESIDUAL_WINDOW} s)"
        )
        + f"; {summary['realtime_factor']:.1f}x real time"
    )
    a = AdaptationRecord.of(run)
    if a is not None:
        if a.fell_back:
            print(f"adaptive: fell back to the nominal plan ({a.reason or ''})")
        elif a.held:
            print(
                f"adaptive: payload {a.payload_identified_kg:.3f} kg, no plan is safe for "
                f"it ({a.reason or ''}): the arm held at the start, the motion not started"
            )
        else:
            print(
                f"adaptive: payload {a.payload_identified_kg:.3f} +- "
                f"{a.payload_sigma_kg:.3f} kg, {a.replan}: {a.t_e_nominal:.4f} -> "
                f"{a.t_e_adapted:.4f} s, identify + replan + re-arm {a.total_s:.3f} s"
            )
    print(f"wrote {out}" + (f" and {rrd}" if rrd else ""))
    return 0


def modes(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.controllers.laws import make_controller
    from flexsim.model.mjcf import MjcfOptions, build_robot
    from flexsim.sim.modes import modes_along_path

    if args.points < 1:
        raise InputError(f"--points must be >= 1, got {args.points}")
    params = load_params(args.params)
    model = build_reduced_model(params)
    # the robot the experiments simulate: one physics step per 400 us cycle
    robot = build_robot(params, MjcfOptions(timestep=float(params.sensors.control_cycle)))
    law = None if args.controller == "none" else make_controller(args.controller, model)
    sigmas = [0.5] if args.points == 1 else [k / (args.points - 1) for k in range(args.points)]
    poses = []
    for i, s in enumerate(sigmas):  # one pose at a time, so the progress says where it is
        report(f"modes at sigma = {s:.3f} ({i + 1} of {len(sigmas)})")
        poses += modes_along_path(
            robot,
            model,
            [s],
            law=law,
            sensor_delay=args.delay,
            n_modes=args.modes,
            max_frequency_hz=args.max_frequency,
        )
    if args.json:
        print_json(
            {"controller": args.controller, "poses": [p.as_dict() for p in poses]},
            units={"frequency_hz": "Hz", "q_A": "rad"},
        )
        return 0
    for p in poses:
        print(f"sigma = {p.sigma:.3f}  q_A = {vec(p.q_A)} rad")
        for title, ms in (
            ("locked motors", p.locked),
            (f"closed loop ({args.controller})", p.closed_loop),
        ):
            if not ms:
                continue
            print(
                f"  {title}: {'f [Hz]':>8} {'zeta':>7} {'label':<13} {'out of plane':>12} "
                f"{'TCP share':>9}"
            )
            for m in ms:
                print(
                    f"  {'':<{len(title)}}  {m.frequency_hz:8.2f} {m.damping_ratio:7.3f} "
                    f"{m.label:<13} {m.out_of_plane:12.2f} {m.tcp_share:9.3f}"
                )
    return 0

"""The ``flexsim`` command line. Thin: every command calls the library and prints its result."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = ["main"]


def _cmd_model_params(args: argparse.Namespace) -> int:
    from flexsim.params import load_params, parameter_table

    params = load_params(args.params)
    rows = parameter_table(params)
    if args.json:
        print(json.dumps([{"name": n, "value": v, "unit": u} for n, v, u in rows], indent=1))
        return 0
    w = max(len(n) for n, _, _ in rows)
    print(f"{'parameter':<{w}}  {'value':<34} unit")
    for name, value, unit in rows:
        print(f"{name:<{w}}  {value:<34} {unit}")
    return 0


def _cmd_plan_poly(args: argparse.Namespace) -> int:
    from flexsim.params import load_params
    from flexsim.path import Path as FlexPath
    from flexsim.reduced import build_reduced_model
    from planners.polynomial import PathPolynomial, polynomial_trajectory

    params = load_params(args.params)
    model = build_reduced_model(params)
    path = FlexPath.from_params(params)
    traj = polynomial_trajectory(model, path, args.duration, degree=args.degree, dt=args.dt)
    out = traj.save(args.out)
    summary = {
        "kind": "polynomial",
        "duration_s": traj.duration,
        "samples": len(traj.t),
        "peak_tcp_acceleration_m_s2": PathPolynomial(
            path, args.duration, args.degree
        ).peak_path_acceleration(),
        "max_abs_Q_M_motor_Nm": (abs(traj.Q_M) / params.drives.gear_ratio).max(axis=0).tolist(),
        "max_abs_Q_A_Nm": abs(traj.Q_A).max(axis=0).tolist(),
        "max_abs_dQ_A_Nm_s": abs(traj.dQ_A).max(axis=0).tolist(),
        "out": str(out),
    }
    print(json.dumps(summary, indent=1))
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="flexsim",
        description="Time-optimal, vibration-free motion of a flexible-link robot (MuJoCo).",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log progress and details")
    p.add_argument(
        "--params", type=Path, default=None, help="robot parameter file (default models/elrob.toml)"
    )
    sub = p.add_subparsers(dest="command", required=True)

    model = sub.add_parser("model", help="the robot model: parameters")
    msub = model.add_subparsers(dest="model_command", required=True)
    mp = msub.add_parser("params", help="print the parameter table with units and derived values")
    mp.add_argument("--json", action="store_true", help="print JSON rows {name, value, unit}")
    mp.set_defaults(func=_cmd_model_params)

    plan = sub.add_parser("plan", help="plan a trajectory and write it as .npz")
    psub = plan.add_subparsers(dest="planner", required=True)
    poly = psub.add_parser("poly", help="degree-9 rest-to-rest polynomial along the paper's line")
    poly.add_argument("--duration", type=float, default=1.05, help="duration T [s] (default 1.05)")
    poly.add_argument("--degree", type=int, default=9, help="odd polynomial degree (default 9)")
    poly.add_argument(
        "--dt",
        type=float,
        default=None,
        help="sample period [s] (default: the 400 us control cycle)",
    )
    poly.add_argument("--out", type=Path, required=True, help="output .npz file")
    poly.set_defaults(func=_cmd_plan_poly)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (ValueError, RuntimeError, OSError) as e:
        # Library errors are written to name the bad value; show them without a traceback.
        print(f"flexsim: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

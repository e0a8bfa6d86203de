"""``flexsim model params|build|validate``, ``flexsim identify``, ``flexsim view``."""

from __future__ import annotations

import argparse
import os
import sys

from flexsim.cli.output import print_json, vec
from flexsim.cli.report import Reporter
from flexsim.model.mjcf import MjcfOptions
from flexsim.model.params import format_value, load_params, parameter_table

__all__ = ["build", "identify", "mjcf_options", "params", "validate", "view"]


def mjcf_options(args: argparse.Namespace) -> MjcfOptions:
    return MjcfOptions(
        segments=args.segments,
        torsion=not args.no_torsion,
        torsion_link2=args.torsion_link2,
        timestep=args.timestep,
        integrator=args.integrator,
        payload=args.payload,
    )


def params(args: argparse.Namespace, report: Reporter) -> int:
    rows = parameter_table(load_params(args.params))
    if args.json:
        print_json([{"name": n, "value": v, "unit": u} for n, v, u in rows])
        return 0
    w = max(len(n) for n, _, _ in rows)
    print(f"{'parameter':<{w}}  {'value':<34} unit")
    for name, value, unit in rows:
        print(f"{name:<{w}}  {format_value(value):<34} {unit}")
    return 0


def build(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.model.mjcf import write_model_xml

    out = write_model_xml(load_params(args.params), args.out, mjcf_options(args))
    print(f"wrote {out}")
    return 0


def validate(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.model.validate import validate_beam

    rows = validate_beam(load_params(args.params), tuple(args.segments_list))
    if args.json:
        print_json([r.as_dict() for r in rows])
        return 0
    print("clamped link (length and tube of link 1) against Euler-Bernoulli")
    print(f"{'quantity':<26} {'N':>3} {'model':>13} {'analytic':>13} {'error %':>9}")
    for r in rows:
        print(
            f"{r.quantity:<26} {r.N:>3} {r.model:>13.6g} {r.analytic:>13.6g} {r.error_pct:>+9.3f}"
        )
    return 0


def identify(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.model.identify import identify as run_identification
    from flexsim.model.identify import write_reduced_toml

    p = load_params(args.params, reduced_path=None)
    res = run_identification(p, options=mjcf_options(args))
    out = args.out
    if out is None and args.params is not None:
        out = args.params.parent / "reduced.toml"  # where load_params looks for it
    written = None if args.no_write else write_reduced_toml(res, out)
    if args.json:
        print_json(
            {**res.as_dict(), "written": str(written) if written else None},
            units={"K": "N*m/rad", "K_spread_pct": "%"},
        )
        return 0
    print("identified K [N m/rad] (eq. 14):")
    for row in res.K:
        print("   " + "  ".join(f"{v:10.1f}" for v in row))
    print(
        "spread over the poses [%]: " + ", ".join(f"{res.K_spread_pct[i, i]:.1f}" for i in range(3))
    )
    print(
        f"{'sigma':>5}  {'MJCF matched [Hz]':<24} {'reduced [Hz]':<24} {'error %':<22} "
        "gravity err %"
    )
    for pose in res.poses:
        print(
            f"{pose.sigma:>5.2f}  {vec(pose.eig_matched_mjcf_hz):<24} "
            f"{vec(pose.eig_reduced_hz):<24} {vec(pose.eig_error_pct, '+.1f'):<22} "
            f"{pose.gravity_error_pct:.4f}"
        )
    if written:
        print(f"wrote {written}")
    return 0


def view(args: argparse.Namespace, report: Reporter) -> int:
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print(
            "flexsim view: no display (DISPLAY / WAYLAND_DISPLAY unset); the viewer needs one. "
            "Open models/elrob.xml in MuJoCo's viewer on a machine with a screen, or record a "
            "run with rerun instead.",
            file=sys.stderr,
        )
        return 2
    import mujoco.viewer

    from flexsim.model.mjcf import build_robot

    robot = build_robot(load_params(args.params), mjcf_options(args))
    mujoco.viewer.launch(robot.model)
    return 0

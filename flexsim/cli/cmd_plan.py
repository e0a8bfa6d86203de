"""``flexsim plan poly|pctom|ptptom|table``."""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from flexsim.cli.output import print_json
from flexsim.cli.report import Reporter
from flexsim.infra.errors import InputError
from flexsim.infra.files import check_output_file
from flexsim.infra.option_rules import check_options
from flexsim.model.params import RobotParams, load_params, with_overrides
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.shaping import Shaper

__all__ = ["PLAN_UNITS", "plan_params", "poly", "table", "timeopt"]

#: the longest reference polynomial (its samples: 400 s at the 400 us cycle is the limit of
#: flexsim.motion.trajectory.MAX_SAMPLES)
MAX_DURATION = 400.0
#: units of the plan summary's keys that carry none in their name
PLAN_UNITS = {
    "t_e": "s",
    "t_e_unshaped": "s",
    "boundary_error": "rad",
    "violations_pct": "%",
    "limits": "Q_M_motor N*m (motor side), dq_M rad/s, d3q_A rad/s^3, Q_A N*m, dQ_A N*m/s, "
    "ddQ_A N*m/s^2",
    "path.start": "m",
    "path.end": "m",
    "payload": "kg",
}


def plan_params(args: argparse.Namespace) -> RobotParams:
    """The parameter file with the command's ``--start``, ``--end`` and ``--payload``."""
    overrides: dict[str, Any] = {}
    if args.start is not None:
        overrides["path.start"] = args.start
    if args.end is not None:
        overrides["path.end"] = args.end
    if args.payload is not None:
        overrides["payload.mass"] = args.payload
    params = load_params(args.params)
    return with_overrides(params, overrides) if overrides else params


def _where(params: RobotParams) -> dict[str, Any]:
    return {
        "path.start": params.path.start.tolist(),
        "path.end": params.path.end.tolist(),
        "payload": params.payload_mass,
    }


def poly(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.motion.path import Path as FlexPath
    from flexsim.planners.polynomial import PathPolynomial, polynomial_trajectory

    check_output_file(args.out, ".npz", "--out")
    if not (math.isfinite(args.duration) and 0 < args.duration <= MAX_DURATION):
        raise InputError(f"--duration must be in (0, {MAX_DURATION:g}] s, got {args.duration}")
    params = plan_params(args)
    model = build_reduced_model(params)
    path = FlexPath.from_params(params)
    traj = polynomial_trajectory(model, path, args.duration, degree=args.degree, dt=args.dt)
    out = traj.save(args.out)
    peak = PathPolynomial(path, args.duration, args.degree).peak_path_acceleration()
    summary = {
        "kind": "polynomial",
        "duration": traj.duration,
        "samples": len(traj.t),
        "peak_tcp_acceleration": peak,
        "max_abs_Q_M_motor": (abs(traj.Q_M) / params.drives.gear_ratio).max(axis=0),
        "max_abs_Q_A": abs(traj.Q_A).max(axis=0),
        "max_abs_dQ_A": abs(traj.dQ_A).max(axis=0),
        **_where(params),
        "out": str(out),
    }
    if args.json:
        print_json(
            summary,
            units={
                "duration": "s",
                "peak_tcp_acceleration": "m/s^2",
                "max_abs_Q_M_motor": "N m (motor side)",
                "max_abs_Q_A": "N m",
                "max_abs_dQ_A": "N m/s",
                "path.start": "m",
                "path.end": "m",
                "payload": "kg",
            },
        )
        return 0
    print(
        f"polynomial of degree {args.degree}, {traj.duration:.4f} s, {len(traj.t)} samples; "
        f"peak TCP acceleration {peak:.2f} m/s^2"
    )
    print(f"wrote {out}")
    return 0


def _parse_limits(items: Sequence[str]) -> dict[str, list[float]]:
    """``NAME=VALUE`` or ``NAME=V1,V2,V3`` strings -> bound overrides (checked by the planner)."""
    out: dict[str, list[float]] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise InputError(f"--limit must be NAME=VALUE or NAME=V1,V2,V3, got {item!r}")
        if name.strip() in out:
            raise InputError(
                f"--limit {name.strip()} is given twice ({items!r}); give each bound once"
            )
        try:
            out[name.strip()] = [float(v) for v in value.split(",")]
        except ValueError:
            raise InputError(f"--limit {name}: not a number or 3 numbers: {value!r}") from None
    return out


def _floats(text: str | None, what: str) -> list[float]:
    if not text:
        return []
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"{what} must be comma-separated numbers, got {text!r}") from None


def _shaper(args: argparse.Namespace, model: ReducedModel) -> Shaper | None:
    """The shaper of ``--shaper`` / ``--shaper-freq`` / ``--shaper-damping``; without a
    frequency, the lightly damped closed-loop modes at the motion's end pose (AC law)."""
    from flexsim.motion.shaping import make_shaper

    if args.shaper == "none":
        return None
    band = args.shaper_band
    if args.shaper == "si" and band is None:
        from flexsim.mode_aware import DEFAULT_BAND

        band = DEFAULT_BAND
    freqs = _floats(args.shaper_freq, "--shaper-freq")
    damping = _floats(args.shaper_damping, "--shaper-damping") or [0.0]
    if not freqs:
        from flexsim.mode_aware import end_pose_modes

        modes = end_pose_modes(model)
        freqs = [m.frequency_hz for m in modes]
        damping = [m.damping_ratio for m in modes] if not args.shaper_damping else damping
    return make_shaper(
        args.shaper, freqs, damping if len(damping) > 1 else damping[0], band=band or 0.0
    )


def timeopt(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.planners.cases import Case, plan_case
    from flexsim.planners.problem import PlannerOptions

    check_output_file(args.out, ".npz", "--out")
    given = _parse_limits(args.limit)
    check_options({**vars(args), "sigma_corner": "sigma_corner" in given}, cli=True)
    # checks N and the wall tolerance before any work
    opts = PlannerOptions(N=args.grid, solver=args.solver, wall_tolerance=args.wall_tolerance)
    params = plan_params(args)
    model = build_reduced_model(params)
    if args.mode_aware:
        from flexsim.mode_aware import ModeAwareRule, mode_aware_options

        rule = ModeAwareRule() if args.shaper_band is None else ModeAwareRule(band=args.shaper_band)
        opts = mode_aware_options(model, args.planner, opts, rule)
    # explicit bounds and shaper replace the mode-aware plan's
    limits = {**opts.limits, **given}
    if {"sigma_corner", "M_corner"} & set(given):  # the corner bound given either way
        limits = {
            k: v for k, v in limits.items() if k in given or k not in ("sigma_corner", "M_corner")
        }
    opts = dataclasses.replace(
        opts,
        limits=limits,
        shaper=_shaper(args, model) if args.shaper != "none" else opts.shaper,
    )
    res = plan_case(model, Case(args.planner, not args.no_elastic_limits), opts, progress=report)
    out = res.trajectory.save(args.out)
    summary = {**res.summary(), "t_e_unshaped": res.unshaped_t_e, **_where(params), "out": str(out)}
    if args.json:
        print_json(summary, units=PLAN_UNITS)
        return 0
    worst = max(summary["violations_pct"].items(), key=lambda kv: kv[1])
    print(
        f"{args.planner.upper()} {'with' if res.options.elastic_limits else 'without'} the elastic "
        f"bounds, N = {summary['N']}: t_e = {res.t_e:.4f} s ({res.info.status.value}, "
        f"{res.info.iterations} iterations of {summary['solver'].upper()}, "
        f"{res.info.build_s:.2f} s build + {res.info.solve_s:.2f} s solve)"
    )
    if summary["solver_fallback"]:
        print(f"solved with IPOPT, not FATROP: {summary['solver_fallback']}")
    print(f"worst dense-sample excess over a bound: {worst[1]:+.3f} % ({worst[0]})")
    if res.options.shaper is not None:
        print(f"shaper: {summary['shaper']}")
    print(f"wrote {out}")
    return 0


def table(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.infra.progress import steps
    from flexsim.planners.cases import PAPER, Case, plan_case
    from flexsim.planners.problem import PlannerOptions

    model = build_reduced_model(load_params(args.params))
    rows = {}
    cases = [(kind, elastic) for kind in ("pctom", "ptptom") for elastic in (True, False)]
    with steps(report, "plan table", len(cases)) as done:
        for kind, elastic in cases:
            name = f"{kind}_{'elastic' if elastic else 'none'}"
            res = plan_case(
                model, Case(kind, elastic), PlannerOptions(N=args.grid), progress=report
            )
            rows[name] = res.summary()
            done(f"{name}: {res.t_e:.4f} s")
    ours = rows["pctom_elastic"]["t_e"], rows["ptptom_elastic"]["t_e"]
    result = {
        "cases": rows,
        "paper": PAPER,
        "improvement_pct": 100.0 * (ours[0] - ours[1]) / ours[0],
    }
    if args.json:
        print_json(result, units={**PLAN_UNITS, "paper": "s (times), % (improvement)"})
        return 0
    print(
        f"{'case':<16} {'t_e [s]':>9} {'paper [s]':>10} {'iters':>6} {'solve [s]':>10} "
        "worst dense violation [% of bound]"
    )
    for name, r in rows.items():
        paper = str(PAPER.get(name, "-"))
        worst = max(r["violations_pct"].values())
        print(
            f"{name:<16} {r['t_e']:>9.4f} {paper:>10} {r['iterations']:>6} "
            f"{r['solve_s']:>10.2f} {worst:+.3f}"
        )
    print(
        f"PTPTOM faster than PCTOM (elastic bounds): {result['improvement_pct']:.1f} % "
        f"(paper {PAPER['improvement_pct']} %)"
    )
    return 0

"""The ``flexsim`` argument parser: built without importing the library, so ``--help`` is fast.

The choices that come from the library (controllers, shapers, experiments) are named here and
checked against it by ``tests/test_cli.py``. Every command's handler is named by
``module:function`` and imported only when that command runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["CONTROLLERS", "EXIT_CODES", "EXPERIMENTS", "SHAPERS", "SOLVERS", "build_parser"]

#: :data:`flexsim.controllers.laws.CONTROLLERS`
CONTROLLERS = ("pd", "ac")
#: :data:`flexsim.motion.shaping.SHAPERS`
SHAPERS = ("none", "zv", "zvd", "ei", "zvdd", "ei2", "ei3", "si")
#: :data:`flexsim.planners.problem.SOLVERS`
SOLVERS = ("ipopt", "fatrop")
#: :data:`flexsim.experiments.registry.EXPERIMENTS`
EXPERIMENTS = (
    "fig05",
    "fig06",
    "fig07",
    "fig08",
    "fig09",
    "fig10",
    "fig11",
    "fig12",
    "fig13",
    "fig14",
    "fig15",
    "fig16",
    "fig17",
    "fig08ma",
    "fig10ma",
    "fig12ma",
    "fig14ma",
)
#: the exit codes, as ``--help`` prints them
EXIT_CODES = {
    0: "success",
    1: "internal error (a bug: -v prints the traceback)",
    2: "bad input or usage (the message names the value and what is valid)",
    3: "the plan is infeasible or the solver failed (no output file is written)",
    4: "the simulation went unstable (no run log is written)",
}

_EPILOG = "exit codes:\n" + "\n".join(f"  {k}  {v}" for k, v in EXIT_CODES.items())
_MODEL_NOTE = (
    "Which model an option changes: [both] the controller's or planner's reduced model and the "
    "simulated MJCF robot, [robot] the simulated robot only (a deliberate model mismatch), "
    "[model] the reduced model only."
)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def _globals(*, top: bool) -> argparse.ArgumentParser:
    """-v, -q, --params: accepted before and after the command (defaults set on the top only,
    so a value given after the command is not reset)."""
    g = argparse.ArgumentParser(add_help=False)
    default = None if top else argparse.SUPPRESS
    g.add_argument(
        "-v",
        "--verbose",
        action="store_const",
        const=1,
        dest="verbosity",
        default=0 if top else argparse.SUPPRESS,
        help="every progress message and the library's log",
    )
    g.add_argument(
        "-q",
        "--quiet",
        action="store_const",
        const=-1,
        dest="verbosity",
        default=argparse.SUPPRESS,
        help="no progress, only the result and errors",
    )
    g.add_argument(
        "--params",
        type=Path,
        default=default,
        help="[both] robot parameter file (default: the package's models/elrob.toml)",
    )
    return g


def _cmd(
    sub: argparse._SubParsersAction[argparse.ArgumentParser],
    name: str,
    handler: str,
    help: str,
    description: str | None = None,
) -> argparse.ArgumentParser:
    p = sub.add_parser(
        name,
        help=help,
        description=description or help[:1].upper() + help[1:] + ".",
        parents=[_globals(top=False)],
        epilog=_EPILOG,
        formatter_class=_Formatter,
    )
    p.set_defaults(handler=handler)
    return p


def _group(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str, help: str, dest: str
) -> argparse._SubParsersAction[argparse.ArgumentParser]:
    p = sub.add_parser(
        name,
        help=help,
        description=help[:1].upper() + help[1:] + ".",
        parents=[_globals(top=False)],
    )
    return p.add_subparsers(dest=dest, required=True, metavar="COMMAND")


def _xyz(text: str) -> list[float]:
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected 3 numbers X,Y,Z, got {len(v)}: {text!r}")
    return v


def _margin_per_kg(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a fraction per kg, got {text!r}") from None
    if not 0.0 <= v <= 0.5:
        raise argparse.ArgumentTypeError(f"expected a fraction per kg in [0, 0.5], got {text}")
    return v


def _adapt_margin(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--adapt-margin",
        type=_margin_per_kg,
        default=None,
        metavar="PER_KG",
        help="with --adaptive: tighten the adapted plan's elastic bounds by this fraction per kg "
        "of payload change, up to 0.1 (default 0.03: the identified model is an effective "
        "one; 0 plans to the bounds themselves, as fast as a plan with the payload known; "
        "docs/adaptive.md)",
    )


def _json(p: argparse.ArgumentParser, what: str = "typed JSON") -> None:
    p.add_argument("--json", action="store_true", help=f"print {what} on stdout")


def _mjcf_options(p: argparse.ArgumentParser, *, timestep: float = 2e-4) -> None:
    p.add_argument("--segments", type=int, default=8, help="segments per link (default 8)")
    p.add_argument("--no-torsion", action="store_true", help="no torsion hinges in the beams")
    p.add_argument(
        "--torsion-link2",
        action="store_true",
        help="torsion hinges in beam 2 too (off: no effect below 95 Hz, slower)",
    )
    p.add_argument(
        "--timestep", type=float, default=timestep, help=f"physics step [s] (default {timestep:g})"
    )
    p.add_argument(
        "--payload",
        type=float,
        default=None,
        help="payload mass at the TCP [kg] (default: the parameter file's)",
    )
    p.add_argument(
        "--integrator", default="implicitfast", help="implicitfast (default), euler, implicit, rk4"
    )


def _path_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--start",
        type=_xyz,
        default=None,
        metavar="X,Y,Z",
        help="[model] start of the straight TCP line [m] (default: the parameter "
        "file's path.start)",
    )
    p.add_argument(
        "--end",
        type=_xyz,
        default=None,
        metavar="X,Y,Z",
        help="[model] end of the line [m] (default: path.end)",
    )
    p.add_argument(
        "--payload",
        type=float,
        default=None,
        metavar="KG",
        help="[model] payload at the TCP the plan is made for [kg] (default: payload.mass)",
    )


def _output(p: argparse.ArgumentParser, default: str = "results") -> None:
    p.add_argument(
        "--out", type=Path, default=Path(default), help=f"output root (default {default})"
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="flexsim",
        description="Time-optimal, vibration-free motion of a flexible-link robot (MuJoCo).",
        parents=[_globals(top=True)],
        epilog=_EPILOG,
        formatter_class=_Formatter,
    )
    p.add_argument(
        "-V",
        "--version",
        action="store_true",
        help="print the version of flexsim and of its dependencies, then exit",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    models = _group(sub, "model", "the robot model: parameters, MJCF, validation", "model_command")
    mp = _cmd(
        models,
        "params",
        "cmd_model:params",
        "print the parameter table with units and derived values",
    )
    _json(mp, "JSON rows {name, value, unit} (numbers as numbers, vectors as lists)")
    mb = _cmd(models, "build", "cmd_model:build", "write the MJCF robot (default models/elrob.xml)")
    mb.add_argument("--out", type=Path, default=None, help="output .xml file")
    _mjcf_options(mb)
    mv = _cmd(
        models, "validate", "cmd_model:validate", "composite beam against Euler-Bernoulli theory"
    )
    _json(mv)
    mv.add_argument(
        "--segments-list",
        type=int,
        nargs="+",
        default=[4, 8, 16],
        help="segment counts to compare (default 4 8 16)",
    )

    ident = _cmd(
        sub, "identify", "cmd_model:identify", "identify the reduced model's K from the MJCF robot"
    )
    _json(ident)
    ident.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output file (default: reduced.toml beside the parameter file)",
    )
    ident.add_argument("--no-write", action="store_true", help="only print, write nothing")
    _mjcf_options(ident)

    view = _cmd(
        sub, "view", "cmd_model:view", "open the MJCF robot in MuJoCo's viewer (needs a display)"
    )
    _mjcf_options(view)

    plans = _group(sub, "plan", "plan a trajectory and write it as .npz", "planner")
    poly = _cmd(
        plans, "poly", "cmd_plan:poly", "degree-9 rest-to-rest polynomial along a straight line"
    )
    poly.add_argument("--duration", type=float, default=1.05, help="duration T [s] (default 1.05)")
    poly.add_argument("--degree", type=int, default=9, help="odd polynomial degree (default 9)")
    poly.add_argument(
        "--dt",
        type=float,
        default=None,
        help="sample period [s] (default: the 400 us control cycle)",
    )
    poly.add_argument("--out", type=Path, required=True, help="output .npz file")
    _path_options(poly)
    _json(poly)
    for kind, doc in (
        ("pctom", "path-constrained time-optimal motion along a line (eq. 29)"),
        ("ptptom", "point-to-point time-optimal motion (eq. 31)"),
    ):
        tp = _cmd(plans, kind, "cmd_plan:timeopt", doc, description=doc + ". " + _MODEL_NOTE)
        tp.add_argument(
            "--no-elastic-limits",
            action="store_true",
            help="without the |Q_A|, |dQ_A| bounds (the additional ones)",
        )
        tp.add_argument("--grid", type=int, default=200, help="control intervals N (default 200)")
        tp.add_argument(
            "--solver",
            choices=SOLVERS,
            default="ipopt",
            help="NLP solver: ipopt (with MUMPS, the reference) or fatrop (structure-"
            "exploiting; shaped plans and failed solves fall back to IPOPT, the plan says so; "
            "default ipopt)",
        )
        tp.add_argument(
            "--out",
            type=Path,
            required=True,
            help="output .npz (samples every 0.4 ms and the planner's grid)",
        )
        _path_options(tp)
        _json(tp, "the plan's summary as JSON (everything the text shows and more)")
        tp.add_argument(
            "--limit",
            action="append",
            default=[],
            metavar="NAME=VALUE",
            help="replace a bound of the parameter file for this plan (repeatable, each "
            "name once; one value or three per axis), names: Q_M_motor, dq_M, d3q_A, "
            "Q_A, dQ_A, and ddQ_A (d2Q_A/dt2, none unless given); sigma_corner=FRACTION: "
            "the tube corners' stress (|M_in| + |M_out|) / W at each beam's root within "
            "FRACTION x sigma_max, eq. (34') (none unless given; --mode-aware: 1)",
        )
        tp.add_argument(
            "--wall-tolerance",
            type=float,
            default=0.0,
            metavar="FRACTION",
            help="the sigma_corner bound holds for a wall this much thinner than the "
            "parameter file's (W of the thinnest wall; default 0)",
        )
        tp.add_argument(
            "--shaper",
            choices=SHAPERS,
            default="none",
            help="plan the input-shaped trajectory: every bound holds on what the "
            "robot receives (default none)",
        )
        tp.add_argument(
            "--shaper-freq",
            default=None,
            metavar="HZ[,HZ...]",
            help="the shaper's mode frequencies (default: the lightly damped "
            "closed-loop modes of the MJCF robot at the end pose)",
        )
        tp.add_argument(
            "--shaper-damping",
            default=None,
            metavar="Z[,Z...]",
            help="their damping ratios (default 0; with the modal analysis its own)",
        )
        tp.add_argument(
            "--shaper-band",
            type=float,
            default=None,
            metavar="FRACTION",
            help="the modes' frequency uncertainty the shaper covers (fraction, e.g. 0.15 "
            "for +-15 %%): the SI shaper's band (--shaper si) and the mode-aware plan's "
            "(default 0.05, the end-pose mode's spread over models/mismatch_known_payload.toml)",
        )
        tp.add_argument(
            "--mode-aware",
            action="store_true",
            help="the mode-aware elastic plan: the elastic bounds, a d2Q_A bound that ramps "
            "dQ_A over one period of the end pose's lowest lightly damped closed-loop mode and "
            "an SI shaper over --shaper-band at those modes",
        )
    tab = _cmd(plans, "table", "cmd_plan:table", "the four cases against the paper's minimum times")
    tab.add_argument("--grid", type=int, default=200, help="control intervals N (default 200)")
    _json(tab)

    md = _cmd(
        sub,
        "modes",
        "cmd_run:modes",
        "vibration modes of the MJCF robot along the path: motors locked and in closed loop",
    )
    md.add_argument("--points", type=int, default=5, help="poses sigma = 0 ... 1 (default 5)")
    md.add_argument(
        "--controller",
        choices=(*CONTROLLERS, "none"),
        default="ac",
        help="closed-loop law (default ac; none: locked motors only)",
    )
    md.add_argument(
        "--delay", type=float, default=None, help="sensor delay [s] (default one 400 us cycle)"
    )
    md.add_argument("--modes", type=int, default=6, help="locked-motor modes per pose (6)")
    md.add_argument(
        "--max-frequency",
        type=float,
        default=60.0,
        help="closed-loop modes up to this frequency [Hz] (60)",
    )
    _json(md)

    sim = _cmd(
        sub,
        "simulate",
        "cmd_run:simulate",
        "run a trajectory in closed loop (PD or AC)",
        description="Run a trajectory in closed loop (PD or AC). " + _MODEL_NOTE,
    )
    sim.add_argument("trajectory", type=Path, help="trajectory .npz (flexsim plan ...)")
    sim.add_argument(
        "--controller",
        choices=CONTROLLERS,
        required=True,
        help="pd: motor PD; ac: flatness feed-forward + eq. (17) feedback",
    )
    sim.add_argument("--out", type=Path, required=True, help="run log .npz")
    sim.add_argument(
        "--plant",
        choices=("mjcf", "reduced"),
        default="mjcf",
        help="the MJCF robot (default) or the reduced model",
    )
    sim.add_argument("--rrd", type=Path, default=None, help="also write a rerun recording")
    live = sim.add_mutually_exclusive_group()
    live.add_argument(
        "--spawn",
        action="store_true",
        help="stream to a new rerun viewer (needs a display and the rerun "
        "viewer; fails at once without)",
    )
    live.add_argument(
        "--connect",
        default=None,
        metavar="ADDR",
        help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy",
    )
    sim.add_argument(
        "--delay",
        type=float,
        default=None,
        help="[robot] sensor delay [s] (default one 400 us cycle; the paper's 1.6e-3)",
    )
    sim.add_argument(
        "--noise-acc",
        type=float,
        default=0.0,
        help="[robot] accelerometer noise std [m/s^2] (default 0)",
    )
    sim.add_argument("--seed", type=int, default=0, help="noise seed")
    sim.add_argument(
        "--settle",
        type=float,
        default=None,
        help="settle phase before the motion [s] (default 0.3; 0.6 with --adaptive)",
    )
    sim.add_argument("--hold", type=float, default=1.0, help="hold phase after [s]")
    sim.add_argument(
        "--timestep",
        type=float,
        default=4e-4,
        help="[robot] MJCF physics step [s] (default 4e-4: one per control cycle)",
    )
    sim.add_argument(
        "--integrator",
        default="implicitfast",
        help="[robot] MuJoCo integrator: implicitfast (default), euler, implicit, rk4 (unstable "
        "with the stiff beams at 4e-4 s)",
    )
    sim.add_argument(
        "--payload",
        type=float,
        default=None,
        metavar="KG",
        help="[robot] payload at the simulated robot's TCP [kg]; the controller "
        "keeps the parameter file's (use --params for both) unless --adaptive",
    )
    sim.add_argument(
        "--adaptive",
        action="store_true",
        help="weigh the payload in the settle phase (its first 0.1 s), plan the file's motion "
        "again for it (from its plans every 0.5 kg, planned before the run and cached; a "
        "mode-aware plan by its rule) and re-arm the controller within 0.25 s, blend in over "
        "0.15 s; the run's meta holds the 'adaptation' record (needs a planned trajectory and "
        "--settle >= 0.51)",
    )
    _adapt_margin(sim)
    _json(sim)

    rep = _cmd(
        sub,
        "reproduce",
        "cmd_study:reproduce",
        "plan the paper's cases, run figs. 5-17, write summary.md / summary.json",
    )
    rep.add_argument(
        "--quick",
        action="store_true",
        help="coarse planning grid (N = 50) and short holds: a smoke run of under a minute",
    )
    _output(rep)
    rep.add_argument(
        "--no-cache", action="store_true", help="plan again instead of using cached trajectories"
    )

    par = _cmd(
        sub,
        "pareto",
        "cmd_study:pareto",
        "time against residual vibration for every planning family -> OUT/pareto",
    )
    par.add_argument(
        "--quick", action="store_true", help="coarse grid (N = 50), fewer points, short holds"
    )
    _output(par)
    par.add_argument(
        "--no-cache", action="store_true", help="plan again instead of using cached trajectories"
    )

    mm = _cmd(
        sub,
        "mismatch",
        "cmd_study:mismatch",
        "Monte Carlo over the real robot's parameters: plans and controller nominal",
    )
    mm.add_argument("--samples", type=int, default=20, help="number of samples (default 20)")
    mm.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    mm.add_argument(
        "--spec",
        type=Path,
        default=None,
        help="uncertainty spec (TOML, default models/mismatch.toml)",
    )
    where = mm.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: one per core)"
    )
    where.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address, tls://host:8786 (with the three --tls options) or "
        "tcp://host:8786 (unencrypted: whoever reaches the port runs code on the workers)",
    )
    mm.add_argument(
        "--cases",
        default=None,
        help="comma-separated subset of pctom_elastic,pctom_none,ptptom_elastic,"
        "ptptom_none,pctom_mode_aware,ptptom_mode_aware (default: the first four)",
    )
    mm.add_argument(
        "--tls-ca-file",
        type=Path,
        default=None,
        help="CA certificate the tls:// scheduler's certificate is checked against",
    )
    mm.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="SECONDS",
        help="how long to wait for the --scheduler to answer (default 10)",
    )
    mm.add_argument("--tls-cert", type=Path, default=None, help="this client's TLS certificate")
    mm.add_argument("--tls-key", type=Path, default=None, help="this client's TLS private key")
    mm.add_argument("--quick", action="store_true", help="plans on N = 50 (default 200)")
    mm.add_argument(
        "--adaptive",
        action="store_true",
        help="every run weighs its payload in a 0.6 s settle phase and plans its motion again "
        "for it (the study goes to OUT/mismatch_adaptive)",
    )
    _adapt_margin(mm)
    mm.add_argument(
        "--wall-tolerance",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="the mode-aware plans' tube-corner bound holds for a wall this much thinner "
        "than the parameter file's (default 0)",
    )
    mm.add_argument(
        "--compare",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="another study's folder to put side by side in the report (repeatable)",
    )
    mm.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        help="output root; the study goes to OUT/mismatch (OUT/mismatch_adaptive with --adaptive)",
    )

    ws = _cmd(
        sub,
        "workspace",
        "cmd_study:workspace",
        "random motions in the workspace, six plans each, one closed-loop run per plan "
        "-> OUT/workspace",
    )
    ws.add_argument(
        "--motions", type=int, default=None, help="number of motions (default 20, --quick 3)"
    )
    ws.add_argument("--seed", type=int, default=0, help="motion seed (default 0)")
    ws.add_argument("--quick", action="store_true", help="3 motions, plans on N = 50 (default 200)")
    ws.add_argument("--grid", type=int, default=None, help="planning grid N (default 200)")
    wwhere = ws.add_mutually_exclusive_group()
    wwhere.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: one per core)"
    )
    wwhere.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address, tls://host:8786 (with the three --tls options) or "
        "tcp://host:8786 (unencrypted: whoever reaches the port runs code on the workers)",
    )
    ws.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="SECONDS",
        help="how long to wait for the --scheduler to answer (default 10)",
    )
    ws.add_argument("--tls-ca-file", type=Path, default=None, help="CA certificate (tls://)")
    ws.add_argument("--tls-cert", type=Path, default=None, help="this client's TLS certificate")
    ws.add_argument("--tls-key", type=Path, default=None, help="this client's TLS private key")
    _output(ws)

    exp = _cmd(
        sub,
        "experiment",
        "cmd_study:experiment",
        "run one paper experiment (figure, .rrd, summary)",
    )
    exp.add_argument(
        "name", choices=EXPERIMENTS, metavar="NAME", help=f"one of: {', '.join(EXPERIMENTS)}"
    )
    exp.add_argument(
        "--quick",
        action="store_true",
        help="coarse planning grid (N = 50) and short holds, as `reproduce --quick`",
    )
    _output(exp)
    _json(exp, "the experiment's summary as JSON")

    caches = _group(
        sub,
        "cache",
        "show or clear the caches (compiled code, planned trajectories)",
        "cache_command",
    )
    ci = _cmd(
        caches,
        "info",
        "cmd_cache:info",
        "where the caches are, their size, and any background compile",
    )
    _json(ci)
    cc = _cmd(
        caches,
        "clear",
        "cmd_cache:clear",
        "delete cached files (a running background compile is left to finish)",
    )
    what = cc.add_mutually_exclusive_group()
    what.add_argument("--plans", action="store_true", help="only the planned trajectories")
    what.add_argument("--codegen", action="store_true", help="only the compiled code")
    return p

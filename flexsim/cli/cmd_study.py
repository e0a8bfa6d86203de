"""``flexsim reproduce``, ``pareto``, ``mismatch`` and ``experiment``."""

from __future__ import annotations

import argparse

from flexsim.cli.output import print_json
from flexsim.cli.report import Reporter
from flexsim.experiments.common import Context
from flexsim.infra.errors import InputError
from flexsim.infra.option_rules import check_options

__all__ = ["experiment", "mismatch", "pareto", "reproduce", "workspace"]


def reproduce(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.experiments.reproduce import reproduce as run_reproduce

    ctx = Context(
        args.out, args.params, quick=args.quick, use_cache=not args.no_cache, progress=report
    )
    run_reproduce(ctx)
    print((args.out / "summary.md").read_text())
    return 0


def pareto(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.experiments.pareto import pareto as run_pareto

    ctx = Context(
        args.out, args.params, quick=args.quick, use_cache=not args.no_cache, progress=report
    )
    run_pareto(ctx)
    print((args.out / "pareto" / "summary.md").read_text())
    return 0


def mismatch(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.adaptive import ADAPTIVE_SETTLE
    from flexsim.experiments.mismatch import StudyConfig, run_study, study_trajectories
    from flexsim.experiments.mismatch_report import compare_studies
    from flexsim.experiments.mismatch_report import report as write_report
    from flexsim.experiments.study_exec import check_connect_timeout
    from flexsim.model.sampling import load_spec
    from flexsim.planners.cases import CASES

    cases = (
        CASES
        if args.cases is None
        else tuple(c for c in map(str.strip, args.cases.split(",")) if c)
    )
    # a study's --wall-tolerance is its mode-aware cases' (StudyConfig checks it against them)
    check_options({k: v for k, v in vars(args).items() if k != "wall_tolerance"}, cli=True)
    security = _security(args)
    config = StudyConfig(
        samples=args.samples,
        seed=args.seed,
        spec=load_spec(args.spec),
        cases=cases,
        grid=50 if args.quick else 200,
        params_path=str(args.params) if args.params is not None else None,
        adaptive=args.adaptive,
        settle=ADAPTIVE_SETTLE if args.adaptive else 0.1,
        wall_tolerance=args.wall_tolerance,
        **({} if args.adapt_margin is None else {"adapt_margin_per_kg": args.adapt_margin}),
    )
    for other in args.compare:
        if not (other / "summary.json").is_file():
            raise InputError(f"--compare {other}: no mismatch study there (summary.json missing)")
    compare_studies(args.compare)  # each one readable, before the study runs
    folder = args.out / ("mismatch_adaptive" if args.adaptive else "mismatch")
    run_study(
        config,
        folder,
        workers=args.workers,
        scheduler=args.scheduler,
        security=security,
        connect_timeout=check_connect_timeout(args.connect_timeout),
        progress=report,
    )
    write_report(config, folder, study_trajectories(config), compare=args.compare)
    report(f"wrote {folder / 'summary.md'}")
    print((folder / "summary.md").read_text())
    return 0


def workspace(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.experiments.study_exec import check_connect_timeout
    from flexsim.experiments.workspace import WorkspaceConfig, run_workspace
    from flexsim.experiments.workspace_report import report as write_report

    motions = args.motions if args.motions is not None else (3 if args.quick else 20)
    grid = args.grid if args.grid is not None else (50 if args.quick else 200)
    params_path = str(args.params) if args.params is not None else None
    config = WorkspaceConfig(motions=motions, seed=args.seed, grid=grid, params_path=params_path)
    security = _security(args)
    folder = args.out / "workspace"
    run_workspace(
        config,
        folder,
        workers=args.workers,
        scheduler=args.scheduler,
        security=security,
        connect_timeout=check_connect_timeout(args.connect_timeout),
        progress=report,
    )
    write_report(config, folder)
    report(f"wrote {folder / 'summary.md'}")
    print((folder / "summary.md").read_text())
    return 0


def experiment(args: argparse.Namespace, report: Reporter) -> int:
    from flexsim.experiments.registry import run_experiment

    ctx = Context(args.out, args.params, quick=args.quick, progress=report)
    summary = run_experiment(args.name, ctx)
    if args.json:
        print_json({k: v for k, v in summary.items() if k != "gains"})
        return 0
    files = summary.get("files", {})
    folder = args.out / next(m for m in _modules() if m.startswith(args.name + "_"))
    print(f"{args.name}: " + ", ".join(f"{k} {folder / v}" for k, v in files.items()))
    print(f"summary: {folder / 'summary.json'}")
    return 0


def _modules() -> tuple[str, ...]:
    from flexsim.experiments.registry import MODE_AWARE_MODULES, MODULES

    return MODULES + MODE_AWARE_MODULES


def _security(args: argparse.Namespace) -> object | None:
    """distributed's ``Security`` from the three --tls options (all or none)."""
    given = {k: getattr(args, k) for k in ("tls_ca_file", "tls_cert", "tls_key")}
    if not any(given.values()):
        return None
    missing = [f"--{k.replace('_', '-')}" for k, v in given.items() if v is None]
    if missing:
        raise InputError(f"TLS needs --tls-ca-file, --tls-cert and --tls-key; missing {missing}")
    for k, v in given.items():
        if not v.is_file():
            raise InputError(f"--{k.replace('_', '-')} {v} is not a file")
    from flexsim.infra.exports import require

    security = require("distributed", "dask", "a TLS Dask cluster").Security
    out: object = security(
        tls_ca_file=str(args.tls_ca_file),
        tls_client_cert=str(args.tls_cert),
        tls_client_key=str(args.tls_key),
        require_encryption=True,
    )
    return out

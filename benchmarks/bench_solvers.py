"""Benchmark: FATROP on the stage-wise NLP against IPOPT + MUMPS (flexsim.planners.stagewise).

Each repeat solves every case once with each solver, in turn, in one process (the NLPs are built
before the first timed solve, so only the solves are compared). Prints JSON per case: the median
solve time of each solver, the median of the pairs' ratios (IPOPT / FATROP: above 1, FATROP is
faster), iterations, where a solve's time went (the derivative callbacks both solvers share, and
the solver itself with its linear algebra), and t_e's relative difference. The mode-aware
(shaped) plans have no stage-wise layout; they are solved with IPOPT whatever is asked.
Run: ``python benchmarks/bench_solvers.py [--repeats 5] [--grid 200] [--mu-init 1.0]``.
"""

from __future__ import annotations

import argparse
import json
import statistics

from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.planners import PlannerOptions
from flexsim.planners.cases import Case, plan_case

CASES = ("pctom_elastic", "ptptom_elastic", "pctom_none", "ptptom_none")


def _split(meta: dict) -> dict[str, float]:
    ev = meta["eval_s"]
    own = ev["ipopt_and_linear_solver"]
    return {"derivatives_s": sum(ev.values()) - own, "solver_s": own}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--grid", type=int, default=200)
    ap.add_argument(
        "--mu-init", type=float, default=None, help="FATROP's mu_init (default: the planner's)"
    )
    args = ap.parse_args()
    model = build_reduced_model(load_params())
    fatrop = {} if args.mu_init is None else {"mu_init": args.mu_init}
    out = {}
    for name in CASES:
        case = Case.parse(name)
        opts = {
            "ipopt": PlannerOptions(N=args.grid),
            "fatrop": PlannerOptions(N=args.grid, solver="fatrop", fatrop=fatrop),
        }
        for o in opts.values():  # builds the NLPs (and compiles what is missing)
            plan_case(model, case, o)
        runs: dict[str, list] = {"ipopt": [], "fatrop": []}
        for _ in range(args.repeats):
            for solver, o in opts.items():
                runs[solver].append(plan_case(model, case, o))
        fallback = [r.trajectory.meta["solver_fallback"] for r in runs["fatrop"]]
        row = {
            solver: {
                "solve_s": statistics.median(r.info.solve_s for r in rs),
                "iterations": statistics.median(r.info.iterations for r in rs),
                **{
                    k: statistics.median(_split(r.trajectory.meta)[k] for r in rs)
                    for k in ("derivatives_s", "solver_s")
                },
            }
            for solver, rs in runs.items()
        }
        row["ipopt_over_fatrop"] = statistics.median(
            a.info.solve_s / b.info.solve_s
            for a, b in zip(runs["ipopt"], runs["fatrop"], strict=True)
        )
        row["solver_only_ratio"] = row["ipopt"]["solver_s"] / row["fatrop"]["solver_s"]
        pairs = zip(runs["ipopt"], runs["fatrop"], strict=True)
        row["t_e_rel_diff"] = max(abs(b.t_e / a.t_e - 1.0) for a, b in pairs)
        row["fatrop_fallbacks"] = sum(f is not None for f in fallback)
        out[name] = row
    print(
        json.dumps(
            {"grid": args.grid, "repeats": args.repeats, "fatrop_options": fatrop, "cases": out},
            indent=1,
        )
    )


if __name__ == "__main__":
    main()

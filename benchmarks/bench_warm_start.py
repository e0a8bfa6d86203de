"""Benchmark: warm start of the time-optimal planners on a changed problem (target: < 1 s).

For PCTOM and PTPTOM (N = 200, elastic bounds): plan with the parameter file's Q_A bound, then
for each changed bound plan it cold (the polynomial guess), warm with every constraint row
("warm_all": primal, multipliers, the warm-start options of
:func:`flexsim.planners.solve.solve`) and warm
with the rows near their bounds only ("warm": the default, ``PlannerOptions.screen_margin``),
interleaved, for each compiled-code level asked for. Prints JSON rows {problem, level, Q_A,
start, iterations, rows, solve_s, wall_s, eval_s, t_e} where ``rows`` is the NLP's constraint
count per round, ``eval_s`` splits the (last round's) solve into the compiled derivative
callbacks (Hessian, Jacobian, constraints) and IPOPT with MUMPS, and ``wall_s`` is the whole
planner call (build, solve, dense re-check).

Run: ``python benchmarks/bench_warm_start.py [Q_A ...] [--levels 0 1]`` (default 184 180 170
190 N m; the parameter file has 185). ``--levels`` sets ``FLEXSIM_CODEGEN_OPT`` for each row, so
the -O0 libraries and the -O1 ones (compiled in the background after a first run, or here in
the foreground if missing) are compared in the same minutes; without it the default lookup
(the most optimised library in the cache) is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable

from flexsim.codegen.library import OPT_ENV
from flexsim.model.params import load_params, with_overrides
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.path import Path
from flexsim.planners.pctom import plan_pctom
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.ptptom import plan_ptptom
from flexsim.planners.results import PlanResult


def main(bounds: list[float], levels: list[str | None]) -> list[dict[str, object]]:
    params = load_params()
    model = build_reduced_model(params)
    line = Path.from_params(params)
    kin = model.kinematics
    q0, q1 = kin.ik(params.path.start), kin.ik(params.path.end)
    starts = {
        "cold": PlannerOptions(),
        "warm_all": PlannerOptions(screen_margin=None),
        "warm": PlannerOptions(),
    }
    planners: dict[str, Callable[..., PlanResult]] = {
        "pctom": lambda m, o, **kw: plan_pctom(m, line, o, **kw),
        "ptptom": lambda m, o, **kw: plan_ptptom(m, o, start_q=q0, end_q=q1, **kw),
    }
    rows: list[dict[str, object]] = []
    for kind, plan in planners.items():
        ref = plan(model, starts["cold"])  # also compiles the point library on a first run
        for qa in bounds:
            changed: ReducedModel = build_reduced_model(
                with_overrides(params, {"limits.Q_A": [qa] * 3})
            )
            for level in levels:
                if level is None:
                    os.environ.pop(OPT_ENV, None)
                else:
                    os.environ[OPT_ENV] = level
                for start, opts in starts.items():
                    t0 = time.perf_counter()
                    res = plan(changed, opts, warm_start=None if start == "cold" else ref)
                    wall = time.perf_counter() - t0
                    row = {
                        "problem": kind,
                        "level": level or "default",
                        "Q_A": qa,
                        "start": start,
                        "iterations": res.info.iterations,
                        "rows": [r["rows"] for r in res.trajectory.meta["screen"]],
                        "solve_s": res.info.solve_s,
                        "wall_s": wall,
                        "eval_s": res.trajectory.meta.get("eval_s", {}),
                        "t_e": res.t_e,
                    }
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bounds", nargs="*", type=float, default=[184.0, 180.0, 170.0, 190.0])
    ap.add_argument("--levels", nargs="+", choices=["0", "1", "2"], default=None)
    a = ap.parse_args()
    main(a.bounds, list(a.levels) if a.levels else [None])

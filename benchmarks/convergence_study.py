"""Grid convergence of the time-optimal planners: t_e for N = 50, 100, 200, 400, 800.

Prints JSON rows {problem, elastic, N, t_e, iterations, solve_s, rel_to_finest} (or the error
of a solve that did not converge). Run: ``python benchmarks/convergence_study.py
[pctom|ptptom] [N ...]``.
"""

from __future__ import annotations

import json
import sys

from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.motion.path import Path
from flexsim.planners.pctom import plan_pctom
from flexsim.planners.problem import PlannerOptions, PlanningError
from flexsim.planners.ptptom import plan_ptptom


def main(kind: str, grids: list[int]) -> list[dict[str, object]]:
    params = load_params()
    model = build_reduced_model(params)
    path = Path.from_params(params)
    q0, q1 = model.kinematics.ik(params.path.start), model.kinematics.ik(params.path.end)
    rows: list[dict[str, object]] = []
    for elastic in (True, False):
        case: list[dict[str, object]] = []
        for N in grids:
            opts = PlannerOptions(N=N, elastic_limits=elastic)
            try:
                r = (
                    plan_pctom(model, path, opts)
                    if kind == "pctom"
                    else plan_ptptom(model, opts, start_q=q0, end_q=q1)
                )
                row: dict[str, object] = {
                    "t_e": r.t_e,
                    "iterations": r.info.iterations,
                    "solve_s": r.info.solve_s,
                }
            except PlanningError as e:
                row = {"error": str(e)}
            case.append({"problem": kind, "elastic": elastic, "N": N, **row})
            print(json.dumps(case[-1]), file=sys.stderr, flush=True)
        finest = [c["t_e"] for c in case if "t_e" in c]
        for c in case:
            if "t_e" in c and finest:
                c["rel_to_finest_pct"] = 100.0 * (float(c["t_e"]) / float(finest[-1]) - 1.0)  # type: ignore[arg-type]
        rows += case
    print(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    kind = sys.argv[1] if len(sys.argv) > 1 else "pctom"
    main(kind, [int(a) for a in sys.argv[2:]] or [50, 100, 200, 400, 800])

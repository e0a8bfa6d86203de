"""Benchmark: time-optimal planners, ours (compiled per-point blocks) against the baseline of
the same transcription evaluated in CasADi's virtual machine, same run, same machine.

Prints JSON rows {problem, elastic, N, variant, t_e, iterations, build_s, solve_s}. The first
run also pays the one-off compilation of each problem's point library (cached afterwards;
``compile_s``). Run: ``python benchmarks/bench_planners.py [N ...]`` (default N = 50 200; the
virtual-machine baseline only at N = 50, where it already takes seconds per solve).
"""

from __future__ import annotations

import json
import sys
import time

from flexsim.params import load_params
from flexsim.path import Path
from flexsim.reduced import build_reduced_model
from planners.pctom import plan_pctom
from planners.ptptom import plan_ptptom
from planners.timeopt import PlannerOptions, PlanningError


def main(grids: list[int]) -> list[dict[str, object]]:
    params = load_params()
    path = Path.from_params(params)
    rows: list[dict[str, object]] = []
    for variant, compiled in (("compiled", True), ("virtual_machine", False)):
        model = build_reduced_model(params, compiled=compiled)
        q0, q1 = model.kinematics.ik(params.path.start), model.kinematics.ik(params.path.end)
        for N in grids:
            if not compiled and N > 50:
                continue
            for kind in ("pctom", "ptptom"):
                for elastic in (True, False):
                    opts = PlannerOptions(N=N, elastic_limits=elastic)
                    t0 = time.perf_counter()
                    try:
                        res = (plan_pctom(model, path, opts) if kind == "pctom"
                               else plan_ptptom(model, q0, q1, opts))  # fmt: skip
                        row = {"t_e": res.t_e, "iterations": res.iterations,
                               "build_s": res.build_s, "solve_s": res.solve_s}  # fmt: skip
                    except PlanningError as e:
                        row = {"error": str(e)}
                    rows.append({"problem": kind, "elastic": elastic, "N": N, "variant": variant,
                                 **row, "wall_s": time.perf_counter() - t0})  # fmt: skip
                    print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [50, 200])

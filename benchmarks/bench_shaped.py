"""Benchmark: planning the mode-aware (shaped) plans against the paper's elastic plans.

For PCTOM and PTPTOM at N = 200, in the same process and interleaved (``--repeats`` times each):
the paper's elastic plan (the baseline), the elastic plan with the mode-aware d2Q_A bound only,
and the mode-aware plan (that bound and the shaper planned in,
:mod:`flexsim.mode_aware`), cold each time (no warm start, the compiled libraries
cached), and the mode-aware plan warm started from its own solution with a 1 N m tighter |Q_A|
bound. The end pose's modes are
computed once, outside the timing. Prints JSON: per problem and variant the median, min and max
of the planner call's wall time (build, solve, dense re-check), its build_s and solve_s, the
IPOPT iterations and t_e, and the median ratio to the baseline.
Run: ``python benchmarks/bench_shaped.py [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

from flexsim.mode_aware import mode_aware_options
from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.planners.cases import plan_case
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.results import PlanResult


def main(repeats: int) -> dict[str, object]:
    model = build_reduced_model(load_params())
    out: dict[str, object] = {}
    for kind in ("pctom", "ptptom"):
        base = PlannerOptions(N=200)
        shaped = mode_aware_options(model, kind, base)
        variants = {
            "elastic": base,
            "d2Q_A bound": dataclasses.replace(base, limits={"ddQ_A": shaped.limits["ddQ_A"]}),
            "mode-aware": shaped,
        }
        rows: dict[str, list[dict[str, float]]] = {v: [] for v in (*variants, "mode-aware warm")}
        prev: PlanResult | None = None
        for _ in range(repeats):
            for name, opts in variants.items():
                t0 = time.perf_counter()
                res = plan_case(model, f"{kind}_elastic", opts)
                rows[name].append(
                    {
                        "wall_s": time.perf_counter() - t0,
                        "build_s": res.info.build_s,
                        "solve_s": res.info.solve_s,
                        "iterations": res.info.iterations,
                        "t_e": res.t_e,
                    }
                )
                if name == "mode-aware":
                    prev = res
            tighter = dataclasses.replace(shaped, limits={**shaped.limits, "Q_A": 184.0})
            t0 = time.perf_counter()
            res = plan_case(model, f"{kind}_elastic", tighter, warm_start=prev)
            wall = time.perf_counter() - t0
            rows["mode-aware warm"].append(
                {
                    "wall_s": wall,
                    "build_s": res.info.build_s,
                    "solve_s": res.info.solve_s,
                    "iterations": res.info.iterations,
                    "t_e": res.t_e,
                }
            )
        base_med = statistics.median(r["wall_s"] for r in rows["elastic"])
        out[kind] = {
            name: {
                "wall_s_median": statistics.median(r["wall_s"] for r in rs),
                "wall_s_min": min(r["wall_s"] for r in rs),
                "wall_s_max": max(r["wall_s"] for r in rs),
                "build_s_median": statistics.median(r["build_s"] for r in rs),
                "solve_s_median": statistics.median(r["solve_s"] for r in rs),
                "iterations": rs[-1]["iterations"],
                "t_e": rs[-1]["t_e"],
                "ratio_to_elastic": statistics.median(r["wall_s"] for r in rs) / base_med,
            }
            for name, rs in rows.items()
        }
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    print(json.dumps(main(ap.parse_args().repeats), indent=1))

"""Optimality cross-check and regularisation study of the time-optimal planners.

For each of the four cases at N (default 200):
* ``t_e`` from the default initial guess (the degree-9 polynomial at its shortest feasible
  duration) and from a second guess family: the optimum of a coarse grid (N / 8), interpolated
  and refined by doubling (``coarse_N``), reaching the same t_e within 0.5 % is the check;
* the control-variation regularisation: ``t_e`` and the chattering count
  (:func:`flexsim.planners.results.chattering`: sign changes of the control's variation on the arcs
  where an elastic bound is active) with rho = 0 ("before") and the default rho ("after").

Writes ``<out>/planners/crosscheck.json`` and ``regularization.png`` (the control, the chain's
fourth derivative, before and after, elastic cases) and prints the JSON.
Run: ``python benchmarks/planner_crosscheck.py [--grid 200] [--out results]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.planners.cases import CASES, Case, plan_case
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.results import PlanResult, chattering


def _solve(model: Any, case: str, opts: PlannerOptions) -> tuple[PlanResult, float]:
    t0 = time.perf_counter()
    res = plan_case(model, case, opts)
    return res, time.perf_counter() - t0


def main(grid: int, out: Path) -> dict[str, Any]:
    model = build_reduced_model(load_params())
    rows: dict[str, Any] = {}
    fig, axes = plt.subplots(2, 1, figsize=(9, 6))
    panels = iter(axes)
    for case in CASES:
        base = PlannerOptions(N=grid)
        ref, wall = _solve(model, case, base)
        refined, wall_r = _solve(model, case, PlannerOptions(N=grid, coarse_N=max(grid // 8, 8)))
        bare, wall_b = _solve(model, case, PlannerOptions(N=grid, regularization=0.0))
        row = {
            "t_e": ref.t_e,
            "t_e_from_coarse_optimum": refined.t_e,
            "guess_families_differ_pct": 100.0 * abs(refined.t_e - ref.t_e) / ref.t_e,
            "t_e_without_regularization": bare.t_e,
            "regularization_cost_pct": 100.0 * (ref.t_e - bare.t_e) / bare.t_e,
            "iterations": {
                "default": ref.info.iterations,
                "coarse_optimum": refined.info.iterations,
                "rho_0": bare.info.iterations,
            },
            "wall_s": {"default": wall, "coarse_optimum": wall_r, "rho_0": wall_b},
        }
        if Case.parse(case).elastic_limits:
            row["chattering_before"] = chattering(model, bare)
            row["chattering_after"] = chattering(model, ref)
            # the peak jump of the control between neighbouring intervals (what excites modes)
            row["max_abs_control_jump_before"] = float(
                np.max(np.abs(np.diff(bare.spline.u, axis=0)))
            )
            row["max_abs_control_jump_after"] = float(np.max(np.abs(np.diff(ref.spline.u, axis=0))))
            ax = next(panels)
            for res, label in ((bare, "rho = 0 (before)"), (ref, f"rho = {base.regularization:g}")):
                spl = res.spline
                t = np.repeat(spl.knots, 2)[1:-1]
                u = np.repeat(spl.u[:, 0], 2)  # first component: sigma'''' or q_A1''''
                ax.plot(t, u, lw=0.9, label=label)
            ax.set_title(f"{case}: control (4th derivative of the chain, component 1)", fontsize=9)
            ax.set_xlabel("t [s]")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        rows[case] = row
    fig.tight_layout()
    folder = out / "planners"
    folder.mkdir(parents=True, exist_ok=True)
    fig.savefig(folder / "regularization.png", dpi=110)
    summary = {"N": grid, "cases": rows}
    (folder / "crosscheck.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=200)
    ap.add_argument("--out", type=Path, default=Path("results"))
    a = ap.parse_args()
    main(a.grid, a.out)

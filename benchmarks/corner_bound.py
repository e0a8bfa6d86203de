"""Measurement: what the tube-corner bound of eq. (34') buys and costs on the MJCF robot.

For the paper's line and the first ``--motions`` workspace motions (``--seed``), plans each
problem mode-aware without the corner bound and with the rule's default one
(``flexsim.mode_aware.CORNER_FRACTION`` of sigma_max), N = ``--grid``, and runs each once in
closed loop (AC, nominal MJCF robot). Prints JSON: per run t_e, the MJCF robot's corner
stress (|M_in| + |M_out|) / W at the beams' first hinges and eq. (34)'s, over sigma_max, and the
residual vibration; per problem the medians and largest values.
Run: ``python benchmarks/corner_bound.py [--motions 8] [--seed 1] [--grid 200]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
from typing import Any

from flexsim.analysis.metrics import case_metrics
from flexsim.controllers.laws import make_controller
from flexsim.mode_aware import CORNER_FRACTION, ModeAwareRule, mode_aware_options
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.motion.workspace import sample_motions
from flexsim.planners.cases import plan_case
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.plants import MjcfPlant
from flexsim.sim.simulation import SimOptions, simulate


def main(motions: int, seed: int, grid: int) -> dict[str, Any]:
    params = load_params()
    nominal = build_reduced_model(params)
    robot = build_robot(params, MjcfOptions(timestep=float(params.sensors.control_cycle)))
    lines = [("paper line", params.path.start, params.path.end)]
    lines += [
        (f"motion {m.id}", m.start, m.end)
        for m in sample_motions(nominal.kinematics, motions, seed)
    ]
    runs = []
    for name, a, b in lines:
        model = nominal.with_path(a, b)
        for kind in ("pctom", "ptptom"):
            for corner in (None, CORNER_FRACTION):
                rule = ModeAwareRule(corner=corner)
                opts = mode_aware_options(model, kind, PlannerOptions(N=grid), rule)
                res = plan_case(model, f"{kind}_elastic", opts)
                run = simulate(
                    MjcfPlant(robot), make_controller("ac", model), res.trajectory, SimOptions()
                )
                m = case_metrics(run, params)
                runs.append(
                    {
                        "motion": name,
                        "problem": kind,
                        "corner_bound": corner,
                        "t_e": res.t_e,
                        "corner": m.max_sigma_b_combined_ratio,
                        "eq34": m.max_sigma_b_ratio,
                        "residual_vibration": m.residual_vibration,
                    }
                )
    summary = {}
    for kind in ("pctom", "ptptom"):
        off = [r for r in runs if r["problem"] == kind and r["corner_bound"] is None]
        on = [r for r in runs if r["problem"] == kind and r["corner_bound"] is not None]
        ratio = [b["t_e"] / a["t_e"] for a, b in zip(off, on, strict=True)]
        summary[kind] = {
            "t_e_ratio_median": statistics.median(ratio),
            "t_e_ratio_max": max(ratio),
            **{
                f"{q}_{tag}_{f.__name__}": f(r[q] for r in rows)
                for tag, rows in (("without", off), ("with", on))
                for q in ("corner", "residual_vibration")
                for f in (statistics.median, max)
            },
        }
    return {"grid": grid, "seed": seed, "runs": runs, "summary": summary}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--motions", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--grid", type=int, default=200)
    args = ap.parse_args()
    print(json.dumps(main(args.motions, args.seed, args.grid), indent=2))

"""Measurement: how well the reduced model predicts the MJCF robot's motion over the workspace.

For ``--motions`` workspace motions (seed 0) and both problems, the paper's elastic plan is
planned on the reduced model with the beams' out-of-plane compliance (``beam``, the default
model) and with the paper's one lumped K (``lumped``), and each plan is run on the nominal MJCF
robot twice: with the motor loop only (feed-forward and motor PD, K_PQ = K_DQ = 0: how well the
feed-forward alone predicts the motion) and with the full AC of eq. (17). Prints JSON: per
model and loop the median and largest, over the motions, of the RMS TCP-acceleration error
during the motion per sensor axis (y: out of the arm plane), of the peak TCP position error,
and of the residual vibration with its slow (< 4 Hz) part.
Run: ``python benchmarks/model_fidelity.py [--motions 8] [--grid 100]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
from typing import Any

import numpy as np

from flexsim.analysis.metrics import case_metrics, tcp_acc_error
from flexsim.controllers.laws import make_controller
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import load_params, with_overrides
from flexsim.model.reduced import build_reduced_model
from flexsim.motion.workspace import sample_motions
from flexsim.planners.cases import cached_plan
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.plants import MjcfPlant
from flexsim.sim.simulation import SimOptions, simulate


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "max": max(values)}


def main(motions: int, grid: int) -> dict[str, Any]:
    params = load_params()
    robot = build_robot(params, MjcfOptions(timestep=float(params.sensors.control_cycle)))
    out: dict[str, Any] = {"motions": motions, "grid": grid}
    for name, beams in (("beam", True), ("lumped", False)):
        model = build_reduced_model(with_overrides(params, {"reduced.beam_compliance": beams}))
        ac = make_controller("ac", model)
        motor = make_controller(
            "ac", model, gains=dataclasses.replace(ac.gains, K_PQ=np.zeros(3), K_DQ=np.zeros(3))
        )
        found: dict[str, dict[str, list[float]]] = {"motor loop": {}, "ac": {}}
        for m in sample_motions(model.kinematics, motions, 0):
            mm = model.with_path(m.start, m.end)
            for kind in ("pctom", "ptptom"):
                traj, _ = cached_plan(mm, f"{kind}_elastic", PlannerOptions(N=grid))
                for loop, law in (("motor loop", motor), ("ac", ac)):
                    run = simulate(
                        MjcfPlant(robot, record_qpos=False),
                        law,
                        traj,
                        SimOptions(settle=0.1, hold=0.6, record_qpos=False),
                    )
                    e = tcp_acc_error(run)[run.phase("motion")]
                    rms = np.sqrt(np.mean(e**2, axis=0))
                    pos = np.linalg.norm(run["tcp"] - run["tcp_des"], axis=1)
                    cm = case_metrics(run, params)
                    rec = found[loop]
                    for k, v in (
                        ("rms_x", rms[0]),
                        ("rms_y", rms[1]),
                        ("rms_z", rms[2]),
                        ("tcp_error_mm", 1e3 * pos.max()),
                        ("residual", cm.residual_vibration),
                        ("residual_low", cm.residual_low),
                    ):
                        rec.setdefault(k, []).append(float(v))
        out[name] = {loop: {k: _stats(v) for k, v in rec.items()} for loop, rec in found.items()}
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--motions", type=int, default=8)
    ap.add_argument("--grid", type=int, default=100)
    a = ap.parse_args()
    print(json.dumps(main(a.motions, a.grid), indent=1))

"""Benchmark: real-time factor of a closed-loop run (fig.-6 trajectory, AC and PD).

Side by side in the same process: the physics alone (``mj_step`` over the same number of
steps, in C; MuJoCo's implicitfast and the plant's single-factorisation step) as the baseline,
the MJCF plant in closed loop with the C loop and with the Python loop, and the reduced-model
plant.
Real-time factor = simulated seconds / wall seconds of the whole ``simulate`` call (and of its
control loop alone); medians of the repeats. Prints JSON.
Run: ``python benchmarks/bench_closed_loop.py``. Target: >= 10x for the default robot.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

import mujoco
import numpy as np

from flexsim.controllers.laws import make_controller
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.motion.path import Path
from flexsim.planners.polynomial import polynomial_trajectory
from flexsim.sim.plants import MjcfPlant, ReducedPlant
from flexsim.sim.simulation import SimOptions, simulate


def _median(metas: list[dict[str, float]], key: str) -> float:
    return float(np.median([m[key] for m in metas]))


def main(repeats: int = 5) -> dict[str, object]:
    params = load_params()
    model = build_reduced_model(params)
    traj = polynomial_trajectory(model, Path.from_params(params), 1.05)
    opts = SimOptions()
    out: dict[str, object] = {
        "trajectory_s": traj.duration,
        "settle_s": opts.settle,
        "hold_s": opts.hold,
        "repeats": repeats,
    }
    for timestep in (4e-4, 2e-4):
        robot = build_robot(params, MjcfOptions(timestep=timestep))
        row: dict[str, object] = {"nv": robot.model.nv}
        for c in ("pd", "ac"):
            law = make_controller(c, model)
            for loop in ("c", "python"):
                o = replace(opts, compiled_loop=loop == "c")
                simulate(MjcfPlant(robot), law, traj, o)  # warm-up (compiles, caches)
            metas: dict[str, list[dict[str, float]]] = {"c": [], "python": []}
            for _ in range(repeats):  # interleaved: the machine's speed drifts
                for loop in ("c", "python"):
                    o = replace(opts, compiled_loop=loop == "c")
                    metas[loop].append(simulate(MjcfPlant(robot), law, traj, o).meta)
            for loop, ms in metas.items():
                sfx = "" if loop == "c" else "_python_loop"
                # the whole simulate() call (references, equilibrium start, loop, results) ...
                row[f"rtf_closed_loop_{c}{sfx}"] = _median(ms, "realtime_factor")
                # ... and its control loop alone
                row[f"rtf_loop_only_{c}{sfx}"] = _median(ms, "loop_realtime_factor")
        n = round((opts.settle + traj.duration + opts.hold) / timestep)
        # MuJoCo's implicitfast step (two factorisations) and the plant's equivalent one
        for key, m in (("", robot.model), ("_single_factorization", MjcfPlant(robot).model)):
            d = mujoco.MjData(m)
            phys = []
            for _ in range(repeats):
                mujoco.mj_resetData(m, d)
                t0 = time.perf_counter()
                mujoco.mj_step(m, d, n)
                phys.append(n * timestep / (time.perf_counter() - t0))
            row[f"rtf_physics_only{key}"] = float(np.median(phys))
            row[f"us_per_physics_step{key}"] = float(timestep / np.median(phys) * 1e6)
        out[f"mjcf_timestep_{timestep:g}"] = row
    law = make_controller("ac", model)
    rtf = [
        simulate(ReducedPlant(model), law, traj, opts).meta["realtime_factor"]
        for _ in range(repeats)
    ]
    out["reduced_rtf_closed_loop_ac"] = float(np.median(rtf))
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()

"""Benchmark: start-up of the command line and of a plan.

Times, in turn, as subprocesses, ``--repeats`` times each (interleaved, so a slow phase of the
machine hits every command):

- ``python -c pass`` (the interpreter alone, the baseline);
- ``flexsim --help`` and ``flexsim plan pctom --help`` (target: under 0.3 s);
- the README's "From Python" imports (target: 1.5 s);
- ``flexsim plan pctom --json`` of the paper's line with its compiled code cached, the way a
  user plans a motion the second time (target: 1.5 s); its own ``build_s`` and ``solve_s`` say
  how much of the wall time is the NLP's build and IPOPT's solve.

The compiled code is made once before the timed runs (not timed). Prints JSON: the median of
each [s] and its ratio to the interpreter's start. Run: ``python benchmarks/bench_cli.py
[--repeats 15]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

README_IMPORTS = """
from flexsim import MjcfOptions, MjcfPlant, build_reduced_model, build_robot, case_metrics
from flexsim import SimOptions, load_params, simulate
from flexsim.controllers import make_controller
from flexsim.motion.path import Path
from flexsim.planners import PlannerOptions, plan_pctom
"""
TARGETS_S = {"flexsim --help": 0.3, "README imports": 1.5, "flexsim plan pctom (cached)": 1.5}


def commands(out: Path) -> dict[str, list[str]]:
    flexsim = [sys.executable, "-m", "flexsim"]
    return {
        "python": [sys.executable, "-c", "pass"],
        "flexsim --help": [*flexsim, "--help"],
        "flexsim plan pctom --help": [*flexsim, "plan", "pctom", "--help"],
        "README imports": [sys.executable, "-c", README_IMPORTS],
        "flexsim plan pctom (cached)": [*flexsim, "plan", "pctom", "--json", "--out", str(out)],
    }


def main(repeats: int) -> dict[str, object]:
    with tempfile.TemporaryDirectory() as tmp:
        cmds = commands(Path(tmp) / "plan.npz")
        subprocess.run(cmds["flexsim plan pctom (cached)"], check=True, capture_output=True)
        times: dict[str, list[float]] = {k: [] for k in cmds}
        phases: dict[str, list[float]] = {"build_s": [], "solve_s": []}
        for _ in range(repeats):
            for name, cmd in cmds.items():
                t0 = time.perf_counter()
                done = subprocess.run(cmd, check=True, capture_output=True, text=True)
                times[name].append(time.perf_counter() - t0)
                if name == "flexsim plan pctom (cached)":
                    plan = json.loads(done.stdout)
                    for k in phases:
                        phases[k].append(float(plan[k]))
    med = {k: statistics.median(v) for k, v in times.items()}
    return {
        "repeats": repeats,
        "median_s": med,
        "over_python": {k: v / med["python"] for k, v in med.items() if k != "python"},
        "plan_pctom_phases_median_s": {k: statistics.median(v) for k, v in phases.items()},
        "target_s": TARGETS_S,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    print(json.dumps(main(ap.parse_args().repeats), indent=1))

"""Benchmark: planning a motion never planned before against the paper's line.

The point libraries take the motion as an input (a line's end points for PCTOM; PTPTOM's rows
do not depend on its rest positions), so a new motion compiles nothing: ``flexsim plan
{pctom,ptptom} --start X,Y,Z --end X,Y,Z`` of a new motion should take as long as the paper's
line (target: within +10 %). Each repeat plans, in turn, the paper's line and a motion of
:func:`flexsim.motion.workspace.sample_motions` that no earlier repeat used (seed 1000 + repeat), as
whole processes; prints JSON with the median wall times, their ratio, and the compiled
libraries the cache gained (target 0). Warm the cache first (one ``flexsim plan`` of each
problem). Run: ``python benchmarks/bench_new_motion.py [--repeats 7] [--grid 200]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from flexsim.infra.cache import cache_dir
from flexsim.model.kinematics import Kinematics
from flexsim.model.params import load_params
from flexsim.motion.workspace import sample_motions


def _plan(problem: str, start: list[float], end: list[float], grid: int, out: str) -> float:
    cmd = [
        sys.executable,
        "-m",
        "flexsim",
        "-q",
        "plan",
        problem,
        "--grid",
        str(grid),
        "--start",
        ",".join(map(repr, start)),
        "--end",
        ",".join(map(repr, end)),
        "--out",
        out,
    ]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def _libraries() -> set[str]:
    return {p.name for p in cache_dir("codegen").glob("*.so")}


def main(repeats: int, grid: int) -> dict[str, object]:
    params = load_params()
    kin = Kinematics.from_params(params)
    paper = (params.path.start.tolist(), params.path.end.tolist())
    result: dict[str, object] = {"repeats": repeats, "grid": grid, "target_ratio": 1.1}
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "plan.npz")
        for problem in ("pctom", "ptptom"):
            _plan(problem, *paper, grid, out)  # the compiled code is there from here on
            before = _libraries()
            times: dict[str, list[float]] = {"paper_line": [], "new_motion": []}
            for r in range(repeats):
                m = sample_motions(kin, 1, 1000 + r)[0]
                times["paper_line"].append(_plan(problem, *paper, grid, out))
                times["new_motion"].append(
                    _plan(problem, m.start.tolist(), m.end.tolist(), grid, out)
                )
            med = {k: statistics.median(v) for k, v in times.items()}
            ratios = [n / c for n, c in zip(times["new_motion"], times["paper_line"], strict=True)]
            result[problem] = {
                "median_s": med,
                "median_ratio_new_over_paper": statistics.median(ratios),
                "libraries_compiled": sorted(_libraries() - before),
            }
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--grid", type=int, default=200)
    a = ap.parse_args()
    print(json.dumps(main(a.repeats, a.grid), indent=1))

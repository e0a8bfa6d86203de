"""Benchmark: mismatch-study throughput (closed-loop runs per second) with 1 and 2 workers.

The same study (default robot, N = 200 plans from the cache, all four cases, ``--samples``
samples) runs inline (1 worker) and on a 2-process pool, each into a fresh folder; the wall
time includes the pool's start-up. Runs/s = samples x cases / wall seconds. Prints JSON.
Run: ``python benchmarks/bench_mismatch.py [--samples 6]``. Target: >= 1 run/s per core.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from flexsim.experiments.mismatch import StudyConfig, run_study, study_trajectories


def main(samples: int = 6) -> dict[str, object]:
    config = StudyConfig(samples=samples, seed=0)
    study_trajectories(config)  # plan once (or load from the cache) outside the timing
    runs = samples * len(config.cases)
    out: dict[str, object] = {
        "samples": samples,
        "runs": runs,
        "grid": config.grid,
        "hold_s": config.hold,
        "settle_s": config.settle,
    }
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_study(config, Path(tmp), workers=workers)
            wall = time.perf_counter() - t0
        out[f"workers_{workers}"] = {
            "wall_s": wall,
            "runs_per_s": runs / wall,
            "runs_per_s_per_worker": runs / wall / workers,
        }
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=6)
    main(ap.parse_args().samples)

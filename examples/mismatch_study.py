"""A small model-mismatch study of one's own: which of two uncertain parameters (the payload and
the gear stiffness) hurts the paper's elastic PTPTOM plan more, on a handful of perturbed robots.

The planner and the controller keep the nominal model; each sample is an MJCF robot built from
perturbed parameters (a seeded Latin hypercube). Run: ``python examples/mismatch_study.py
[--quick] [--samples 4] [--out DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flexsim.experiments.mismatch import StudyConfig, run_study, study_trajectories
from flexsim.experiments.mismatch_report import report
from flexsim.model.sampling import Perturbation


def main(samples: int, quick: bool, out: Path) -> dict[str, object]:
    spec = (
        Perturbation("payload", "payload.mass", "value", "uniform", 0.0, 2.0, "kg"),
        Perturbation("gear_stiffness", "drives.gear_stiffness", "scale", "uniform", 0.8, 1.2),
    )
    config = StudyConfig(
        samples=samples, seed=1, spec=spec, cases=("ptptom_elastic",), grid=50 if quick else 200
    )
    folder = out / "mismatch_example"
    run_study(config, folder, workers=1, progress=print)
    summary = report(config, folder, study_trajectories(config), replay_worst=False)
    print((folder / "summary.md").read_text())
    return summary


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--quick", action="store_true", help="plans on N = 50 (default 200)")
    ap.add_argument("--out", type=Path, default=Path("results/examples"))
    a = ap.parse_args()
    main(a.samples, a.quick, a.out)

"""Benchmark: an adaptive mismatch study's motion times against plans with the payload known.

For every row of an adaptive study's table (``flexsim mismatch --adaptive``), the plan of its
case solved on the nominal model with the sample's payload known (N from the study, from the
plan cache or planned; a mode-aware case by its rule at that payload,
:func:`flexsim.mode_aware_family.rule_options`), and the adapted motion time against it: per
case the 95th percentiles of both, their ratio, and the per-sample ratio's median and maximum.
Run: ``python benchmarks/adaptive_study_times.py STUDY_FOLDER`` (the folder with table.csv and
study.json).
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

from flexsim.mode_aware import MODE_AWARE_CASES, mode_aware_options
from flexsim.mode_aware_family import rule_options
from flexsim.model.params import load_params
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.cases import CASES, cached_plan
from flexsim.planners.problem import PlannerOptions


def known_plan(model: ReducedModel, case: str, payload: float, opts: PlannerOptions) -> Trajectory:
    """The plan of ``case`` on ``model`` with ``payload`` known (cached)."""
    if case in CASES:
        return cached_plan(model.with_payload(payload), case, opts)[0]
    kind = case.split("_")[0]
    ma = mode_aware_options(model, kind, opts)
    nominal = cached_plan(model, f"{kind}_elastic", ma, label=case)[0]
    here, rule, _ = rule_options(model.with_payload(payload), nominal)
    return cached_plan(here, f"{kind}_elastic", rule, label=f"{case}_known")[0]


def main(folder: Path) -> dict[str, Any]:
    config = json.loads((folder / "study.json").read_text())["config"]
    if not config.get("adaptive"):
        raise SystemExit(f"{folder}: not an adaptive study")
    params = load_params(config["params_path"]) if config.get("params_path") else load_params()
    model = build_reduced_model(params)
    with (folder / "table.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if not r["error"]]
    opts = PlannerOptions(N=int(config["grid"]))
    out: dict[str, Any] = {}
    for case in (c for c in config["cases"] if c in (*CASES, *MODE_AWARE_CASES)):
        got = [r for r in rows if r["case"] == case]
        adapted = np.array([float(r["t_e"]) for r in got])
        plans = [known_plan(model, case, float(r["payload"]), opts) for r in got]
        known = np.array([p.duration for p in plans])
        bound = max(plans[0].meta["limits"]["Q_A"])  # the plans' |Q_A| bound [N m]
        ratio = adapted / known
        out[case] = {
            "runs": len(got),
            "p95_t_e_adapted_s": float(np.percentile(adapted, 95)),
            "p95_t_e_known_s": float(np.percentile(known, 95)),
            "p95_ratio": float(np.percentile(adapted, 95) / np.percentile(known, 95)),
            "median_ratio": float(np.median(ratio)),
            "max_ratio": float(ratio.max()),
            "fell_back": sum(int(r["fell_back"]) for r in got),
            "Q_A_bound": bound,
            "over_Q_A_bound": sum(float(r["max_abs_Q_A"]) > 1.001 * bound for r in got),
            "over_sigma_max": sum(float(r["max_sigma_b_ratio"]) > 1.0 for r in got),
        }
    return {
        "date": date.today().isoformat(),
        "machine": f"{platform.node()} ({platform.machine()}, {platform.python_version()})",
        "study": str(folder),
        "adapt_margin_per_kg": config.get("adapt_margin_per_kg"),
        "cases": out,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    print(json.dumps(main(ap.parse_args().folder), indent=1))

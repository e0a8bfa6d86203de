"""Benchmark: the adaptive run's identification error and its wall times inside the run.

For each of the paper's four cases (N = 200, from the plan cache) and each payload of
``--payloads`` on the MJCF robot with accelerometer noise (``--noise-acc``, default
0.05 m/s^2), one adaptive run (:mod:`flexsim.adaptive`, 0.6 s settle phase, no hold): the
identified payload and its error, the wall times the run records (identify, replan = the plan
from the motion's plan family, :mod:`flexsim.planners.family`, or a re-timing, re-arm, the
reference rows, total), and how many libraries were compiled during the run (none may be: every
payload runs on the nominal model's compiled code, looked up in the cache). With ``--known``
also the plan solved with the payload known (from the plan cache) and the adapted plan's
duration against it; ``--margin-per-kg`` sets the elastic margin of the adapted plans
(``AdaptOptions.elastic_margin_per_kg``; 0: the same bounds as the plan with the payload known).
With ``--optimal`` also the time-optimal re-plan for the identified payload, warm-started from
the nominal plan (what the settle phase cannot hold). With ``--mode-aware`` the two mode-aware
plans instead of the four cases: planned again for the identified payload in the run from the
motion's mode-aware plan family (:mod:`flexsim.mode_aware_family`; ``--solve``: solved in full
instead, :func:`flexsim.adaptive.replan_mode_aware`); with ``--known`` against the plan solved
in full with the payload known. The run takes the new plan at the modelled latency, 0.25 s, and
records how much later a real robot would start (late_s). ``--hold S`` runs S seconds after
the motion and reports the residual vibration (:func:`flexsim.analysis.metrics.residual_vibration`).
Prints JSON: per run, and medians and maxima over the runs.
Run: ``python benchmarks/bench_adaptive.py [--payloads 0 1 2 3 4 5] [--optimal | --mode-aware
[--solve]] [--known] [--margin-per-kg 0.03] [--hold 0.6]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from datetime import date
from typing import Any

import flexsim.codegen.library as codegen
from flexsim.adaptive import ADAPTIVE_SETTLE, AdaptOptions, PayloadAdapter, replan_mode_aware
from flexsim.analysis.metrics import residual_vibration
from flexsim.controllers.laws import make_controller
from flexsim.mode_aware import MODE_AWARE_CASES, mode_aware_options
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.planners.cases import CASES, cached_plan, plan_case
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.plants import MjcfPlant
from flexsim.sim.simulation import SensorNoise, SimOptions, simulate

TIMES = ("identify_s", "replan_s", "rearm_s", "references_s", "total_s")


def main(
    payloads: list[float],
    noise_acc: float,
    optimal: bool,
    mode_aware: bool = False,
    known: bool = False,
    margin_per_kg: float = AdaptOptions.elastic_margin_per_kg,
    solve: bool = False,
    hold: float = 0.0,
) -> dict[str, Any]:
    params = load_params()
    model = build_reduced_model(params)
    compiled: list[int] = []
    real = codegen.compile_seconds  # called only on the way to a compile (not on a cache hit)

    def counting(n_bytes: int, opt: str) -> float:
        compiled.append(n_bytes)
        return real(n_bytes, opt)

    codegen.compile_seconds = counting  # type: ignore[assignment]
    runs = []
    opts = SimOptions(
        settle=ADAPTIVE_SETTLE, hold=hold, noise=SensorNoise(acc=noise_acc), record_qpos=False
    )
    cases = MODE_AWARE_CASES if mode_aware else CASES
    for case in cases:
        if mode_aware:
            kind = case.split("_")[0]
            ma = mode_aware_options(model, kind, PlannerOptions(N=200))
            traj, _ = cached_plan(model, f"{kind}_elastic", ma, label=case)
        else:
            traj, _ = cached_plan(model, case, PlannerOptions(N=200))
        law = make_controller("ac", model)
        adapt = AdaptOptions(
            elastic_margin_per_kg=margin_per_kg,
            family_step=None if solve else AdaptOptions.family_step,
        )
        t0 = time.perf_counter()
        adapter = PayloadAdapter(law, traj, adapt)  # the plan family: planned or from the cache
        family_s = time.perf_counter() - t0
        for m in payloads:
            robot = build_robot(params, MjcfOptions(timestep=4e-4, payload=m))
            before = len(compiled)
            run = simulate(MjcfPlant(robot, record_qpos=False), law, traj, opts, adapter=adapter)
            a = run.meta["adaptation"]
            row: dict[str, Any] = {
                "case": case,
                "payload_kg": m,
                "identified_kg": a.get("payload_identified_kg"),
                "sigma_kg": a.get("payload_sigma_kg"),
                "error_kg": None
                if a.get("payload_identified_kg") is None
                else a["payload_identified_kg"] - m,
                "fell_back": a["fell_back"],
                "t_e_nominal": a["t_e_nominal"],
                "t_e_adapted": a["t_e_adapted"],
                "compiles_during_run": len(compiled) - before,
                "late_s": a.get("late_s", 0.0),
                "replan": a["replan"],
                "family_payloads_kg": a.get("family_payloads_kg"),
                "elastic_margin": a.get("elastic_margin"),
                "family_s": family_s,
                **{k: a.get(k) for k in TIMES},
            }
            if hold > 0:
                row["residual_m_s2"] = residual_vibration(run)
            if known:
                if mode_aware:
                    t_known = replan_mode_aware(model.with_payload(m), traj).duration
                else:
                    t_known = cached_plan(model.with_payload(m), case, PlannerOptions(N=200))[
                        0
                    ].duration
                row.update(t_e_known=t_known, adapted_over_known=a["t_e_adapted"] / t_known)
            if optimal and a.get("payload_identified_kg") is not None:
                _, nominal = cached_plan(model, case, PlannerOptions(N=200), use_cache=False)
                t0 = time.perf_counter()
                res = plan_case(
                    model.with_payload(a["payload_identified_kg"]),
                    case,
                    PlannerOptions(N=200),
                    warm_start=nominal,
                )
                row.update(
                    optimal_replan_s=time.perf_counter() - t0,
                    optimal_t_e=res.t_e,
                    optimal_iterations=res.info.iterations,
                )
            runs.append(row)
    codegen.compile_seconds = real  # type: ignore[assignment]
    errors = [abs(r["error_kg"]) for r in runs if r["error_kg"] is not None]
    summary = {
        "max_abs_error_kg": max(errors),
        "max_abs_error_kg_payload_free": max(
            abs(r["error_kg"]) for r in runs if r["payload_kg"] == 0 and r["error_kg"] is not None
        ),
        "fell_back": sum(r["fell_back"] for r in runs),
        "compiles_during_runs": sum(r["compiles_during_run"] for r in runs),
        **{f"median_{k}": statistics.median(r[k] for r in runs if r[k] is not None) for k in TIMES},
        **{f"max_{k}": max(r[k] for r in runs if r[k] is not None) for k in TIMES},
    }
    if hold > 0:
        res = [r["residual_m_s2"] for r in runs]
        summary.update(median_residual_m_s2=statistics.median(res), max_residual_m_s2=max(res))
    if known:
        ratios = [r["adapted_over_known"] for r in runs if not r["fell_back"]]
        summary.update(
            median_adapted_over_known=statistics.median(ratios), max_adapted_over_known=max(ratios)
        )
    if optimal:
        opt = [r["optimal_replan_s"] for r in runs if "optimal_replan_s" in r]
        summary.update(
            median_optimal_replan_s=statistics.median(opt), max_optimal_replan_s=max(opt)
        )
    return {
        "date": date.today().isoformat(),
        "machine": f"{platform.node()} ({platform.machine()}, {platform.python_version()})",
        "noise_acc_m_s2": noise_acc,
        "summary": summary,
        "runs": runs,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payloads", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    ap.add_argument("--noise-acc", type=float, default=0.05)
    ap.add_argument("--optimal", action="store_true", help="also the warm-started re-plan")
    ap.add_argument("--mode-aware", action="store_true", help="the two mode-aware plans")
    ap.add_argument("--known", action="store_true", help="against the plan with the payload known")
    ap.add_argument("--margin-per-kg", type=float, default=AdaptOptions.elastic_margin_per_kg)
    ap.add_argument("--solve", action="store_true", help="mode-aware: solved in full, no family")
    ap.add_argument("--hold", type=float, default=0.0, help="hold after the motion [s]")
    a = ap.parse_args()
    print(
        json.dumps(
            main(
                a.payloads,
                a.noise_acc,
                a.optimal,
                a.mode_aware,
                a.known,
                a.margin_per_kg,
                a.solve,
                a.hold,
            ),
            indent=1,
        )
    )

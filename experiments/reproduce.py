"""``flexsim reproduce``: plan the paper's four cases, run every experiment (figs. 5-17) and write
``<out>/summary.md`` and ``<out>/summary.json``: paper against ours, the per-case metrics of
:mod:`flexsim.analysis.metrics`, each of the paper's claims checked with numbers, and links to every
figure and recording.

The plans come from the disk cache when they were made before with the same parameters,
options and code (:mod:`flexsim.planners.cases`); every figure is made from this run's closed-loop
simulations. All files are written atomically, so an interrupted run leaves only complete files
and running again completes the set.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

from flexsim.analysis.metrics import RESIDUAL_WINDOW, case_metrics
from flexsim.experiments.common import Context
from flexsim.experiments.registry import MODE_AWARE_MODULES, MODULES, run_experiment
from flexsim.infra.atomic import atomic_write_text, clean_stale, undone_on_write_failure
from flexsim.infra.errors import InputError
from flexsim.infra.progress import steps
from flexsim.mode_aware import MODE_AWARE_CASES
from flexsim.planners.cases import CASES, PAPER

__all__ = [
    "ALL_CASES",
    "MODE_AWARE_TARGETS",
    "MUCH_SMALLER",
    "WITHIN",
    "check_claims",
    "check_mode_aware",
    "improvement_pct",
    "reproduce",
]

#: the paper's four cases and the two mode-aware plans
ALL_CASES = CASES + MODE_AWARE_CASES
#: "much smaller vibration": the factor by which a metric must drop to count as a claim met
MUCH_SMALLER = 2.0
#: "within its bound" on the real robot: the plan itself may exceed a bound by up to 1 % between
#: its grid points, and the true torque is sampled at the 400 us cycle
WITHIN = 1.02
#: "roughly the paper's 18.7 %": percentage points of tolerance
IMPROVEMENT_TOLERANCE = 5.0


def _worst(values: list[float], bounds: list[float]) -> tuple[float, int]:
    r = np.asarray(values) / np.asarray(bounds)
    i = int(np.argmax(r))
    return float(r[i]), i


def check_claims(
    cases: dict[str, dict[str, Any]], bounds: dict[str, list[float]]
) -> list[dict[str, Any]]:
    """The paper's claims, each ``{"claim", "holds", "evidence"}`` with the numbers.

    ``cases`` maps the four case names to their metrics
    (:func:`flexsim.analysis.metrics.case_metrics` plus ``t_e`` and the planned ``max_abs_Q_A_des``
    / ``max_abs_dQ_A_des``); ``bounds`` holds the ``Q_A`` and ``dQ_A`` bounds per axis.
    """
    out: list[dict[str, Any]] = []
    for kind in ("pctom", "ptptom"):
        e, n = cases[f"{kind}_elastic"], cases[f"{kind}_none"]
        rv = n["residual_vibration"] / e["residual_vibration"]
        rms = n["rms_tcp_acc_error"] / e["rms_tcp_acc_error"]
        where = ""
        if "residual_vibration_per_axis" in e:
            per = e["residual_vibration_per_axis"]
            i = int(np.argmax(per))
            where = (
                f"; with the bounds the residual is largest on the TCP sensor's "
                f"{'xyz'[i]} axis ({per[i]:.3f} m/s^2; x / y / z "
                f"{' / '.join(f'{v:.3f}' for v in per)})"
            )
        out.append(
            {
                "claim": f"{kind.upper()}: much smaller vibration with the elastic bounds",
                "holds": bool(rv >= MUCH_SMALLER and rms >= MUCH_SMALLER),
                "evidence": (
                    f"residual vibration (peak in the {RESIDUAL_WINDOW} s hold) "
                    f"{e['residual_vibration']:.3f} with vs {n['residual_vibration']:.3f} m/s^2 "
                    f"without ({rv:.1f}x); RMS TCP-acceleration error {e['rms_tcp_acc_error']:.3f} "
                    f"vs {n['rms_tcp_acc_error']:.3f} m/s^2 ({rms:.1f}x); 'much' = >= "
                    f"{MUCH_SMALLER:g}x for both{where}"
                ),
            }
        )
        for q in ("Q_A", "dQ_A"):
            we, ie = _worst(e[f"max_abs_{q}"], bounds[q])
            wn, i_n = _worst(n[f"max_abs_{q}"], bounds[q])
            wd, _ = _worst(e[f"max_abs_{q}_des"], bounds[q])
            within = we <= WITHIN
            why = ""
            if not within:
                why = (
                    f"; the plan keeps it to {100 * wd:.1f} % of the bound, so the excess is the "
                    "real robot's deviation from the reduced model (vibration and model "
                    "mismatch the feedback does not remove)"
                )
            out.append(
                {
                    "claim": f"{kind.upper()}: |{q}| within its bound with the elastic bounds, "
                    "above it without",
                    "holds": bool(within and wn > 1.0),
                    "evidence": (
                        f"true max |{q}| / bound: with {100 * we:.1f} % (axis {ie + 1}), without "
                        f"{100 * wn:.1f} % (axis {i_n + 1}); "
                        f"'within' = <= {100 * WITHIN:.0f} %{why}"
                    ),
                }
            )
    e, n = cases["pctom_elastic"], cases["pctom_none"]
    # eq. (34) takes one bending direction at a time; the tube's corner carries both (eq. 34'):
    # the claim holds only where both do
    eq34 = bool(e["max_sigma_b_ratio"] < 1.0 < n["max_sigma_b_ratio"])
    corner = bool(e["max_sigma_b_combined_ratio"] < 1.0)
    verdict = {
        (True, True): "both hold",
        (True, False): "eq. (34) holds, the corner does not",
        (False, True): "the corner holds, eq. (34) does not",
        (False, False): "neither holds",
    }[(eq34, corner)]
    out.append(
        {
            "claim": "PCTOM: sigma_b below sigma_max with the elastic bounds, above without "
            "(figs. 16/17), per bending direction (eq. 34) and at the tube corner (eq. 34')",
            "holds": eq34 and corner,
            "holds_eq34": eq34,
            "holds_corner": corner,
            "evidence": (
                f"{verdict}. Max sigma_b / sigma_max of eq. (34), one bending direction at a time, "
                f"from the beam moments: with {e['max_sigma_b_ratio']:.3f}, without "
                f"{n['max_sigma_b_ratio']:.3f}; from the IMU-based Q_A (as the paper): with "
                f"{e['max_sigma_b_ratio_est']:.3f}, without {n['max_sigma_b_ratio_est']:.3f}; at "
                f"the tube corner, both directions together ((|M_in| + |M_out|) / W, eq. 34'): "
                f"with {e['max_sigma_b_combined_ratio']:.3f}, without "
                f"{n['max_sigma_b_combined_ratio']:.3f}"
            ),
        }
    )
    imp = improvement_pct(cases)
    out.append(
        {
            "claim": "PTPTOM faster than PCTOM by roughly the paper's "
            f"{PAPER['improvement_pct']} %",
            "holds": bool(abs(imp - PAPER["improvement_pct"]) <= IMPROVEMENT_TOLERANCE),
            "evidence": (
                f"t_e PCTOM {cases['pctom_elastic']['t_e']:.4f} s, PTPTOM "
                f"{cases['ptptom_elastic']['t_e']:.4f} s: {imp:.1f} % faster (paper "
                f"{PAPER['pctom_elastic']} / {PAPER['ptptom_elastic']} s, "
                f"{PAPER['improvement_pct']} %); "
                f"'roughly' = within {IMPROVEMENT_TOLERANCE:g} points"
            ),
        }
    )
    return out


#: the mode-aware plans' targets: residual vibration [m/s^2], its reduction against the plan
#: without the elastic bounds, the time against the paper's elastic plan, the plan's own
#: dense-sample excess over a bound [%], the true |dQ_A| over its bound
MODE_AWARE_TARGETS = {
    "residual_vibration": 0.3,
    "reduction": 10.0,
    "time_ratio": 1.15,
    "plan_excess_pct": 0.5,
    "dQ_A_ratio": 1.2,
    "corner_ratio": 1.0,
}


def check_mode_aware(
    cases: dict[str, dict[str, Any]], bounds: dict[str, list[float]]
) -> list[dict[str, Any]]:
    """Each mode-aware plan against :data:`MODE_AWARE_TARGETS`, ``{"claim", "holds",
    "evidence"}`` with the numbers (what misses, by how much)."""
    T = MODE_AWARE_TARGETS
    out: list[dict[str, Any]] = []
    for kind in ("pctom", "ptptom"):
        ma = cases.get(f"{kind}_mode_aware")
        if ma is None:
            continue
        e, n = cases[f"{kind}_elastic"], cases[f"{kind}_none"]
        rv, red = ma["residual_vibration"], n["residual_vibration"] / ma["residual_vibration"]
        time_ratio = ma["t_e"] / e["t_e"]
        excess = max(ma["planner"].get("violations_pct", {}).values(), default=0.0)
        dq, axis = _worst(ma["max_abs_dQ_A"], bounds["dQ_A"])
        checks = {
            "residual_vibration": rv <= T["residual_vibration"],
            "reduction": red >= T["reduction"],
            "time_ratio": time_ratio <= T["time_ratio"],
            "plan_excess_pct": excess <= T["plan_excess_pct"],
            "dQ_A_ratio": dq <= T["dQ_A_ratio"],
            "corner_ratio": ma["max_sigma_b_combined_ratio"] <= T["corner_ratio"],
        }
        out.append(
            {
                "claim": f"{kind.upper()} mode-aware: residual vibration <= "
                f"{T['residual_vibration']} m/s^2 and >= {T['reduction']:g}x below the plan "
                f"without the elastic bounds, at <= {100 * (T['time_ratio'] - 1):.0f} % more "
                f"time than the elastic plan, its own samples within "
                f"{100 + T['plan_excess_pct']:g} % of every bound, the true |dQ_A| within "
                f"{100 * T['dQ_A_ratio']:.0f} %, the tube-corner stress (eq. 34') within "
                f"{T['corner_ratio']:g} sigma_max",
                "holds": all(checks.values()),
                "checks": checks,
                "evidence": (
                    f"residual vibration {rv:.3f} m/s^2 ({red:.1f}x below "
                    f"{n['residual_vibration']:.3f}"
                    f" without the bounds, elastic plan {e['residual_vibration']:.3f}); t_e "
                    f"{ma['t_e']:.4f} s, {100 * (time_ratio - 1):+.1f} % against the elastic "
                    "plan's "
                    f"{e['t_e']:.4f} s; worst dense-sample excess {excess:+.3f} % of a bound; true "
                    f"max |dQ_A| {100 * dq:.0f} % of its bound (axis {axis + 1}); corner stress "
                    f"{ma['max_sigma_b_combined_ratio']:.3f} sigma_max (eq. 34 per direction "
                    f"{ma['max_sigma_b_ratio']:.3f})"
                ),
            }
        )
    return out


def improvement_pct(cases: dict[str, dict[str, Any]]) -> float:
    """How much faster PTPTOM is than PCTOM with the elastic bounds [%]."""
    a, b = cases["pctom_elastic"]["t_e"], cases["ptptom_elastic"]["t_e"]
    return float(100.0 * (a - b) / a)


def _case_table(ctx: Context) -> dict[str, dict[str, Any]]:
    out = {}
    for case in ALL_CASES:
        run, traj = ctx.case_run(case), ctx.trajectory(case)
        after = ~run.phase("settle")
        out[case] = {
            "t_e": traj.duration,
            **case_metrics(run, ctx.params).as_dict(),
            "max_abs_Q_A_des": np.max(np.abs(run["Q_A_des"][after]), axis=0).tolist(),
            "max_abs_dQ_A_des": np.max(np.abs(run["dQ_A_des"][after]), axis=0).tolist(),
            "planner": {
                k: traj.meta.get(k)
                for k in ("N", "iterations", "violations_pct", "limits", "shaper")
            },
        }
    return out


def _fmt3(v: list[float], fmt: str = ".0f") -> str:
    return " / ".join(format(x, fmt) for x in v)


def _markdown(summary: dict[str, Any]) -> str:
    c = summary["cases"]
    pe, pn, te, tn = (c[k] for k in CASES)
    lines = [
        "# flexsim reproduce: paper vs ours",
        "",
        f"{'Quick run (coarse grid, short holds). ' if summary['quick'] else ''}"
        f"Plans: N = {summary['grid']} intervals; every figure is from this run's closed loop "
        f"(AC on the MJCF robot). Wall time {summary['wall_s']:.0f} s.",
        "",
        "| quantity | paper | ours |",
        "| --- | --- | --- |",
        f"| t_PCTOM, with elastic bounds [s] | {PAPER['pctom_elastic']} | {pe['t_e']:.4f} |",
        f"| t_PTPTOM, with elastic bounds [s] | {PAPER['ptptom_elastic']} | {te['t_e']:.4f} |",
        f"| PTPTOM faster than PCTOM [%] | {PAPER['improvement_pct']} | "
        f"{summary['improvement_pct']:.1f} |",
        f"| t_PCTOM / t_PTPTOM without [s] | - | {pn['t_e']:.4f} / {tn['t_e']:.4f} |",
        f"| max abs Q_A, with (PCTOM / PTPTOM) [N m] | <= 185 | {max(pe['max_abs_Q_A']):.0f} / "
        f"{max(te['max_abs_Q_A']):.0f} |",
        f"| max abs Q_A, without [N m] | above 185 | {max(pn['max_abs_Q_A']):.0f} / "
        f"{max(tn['max_abs_Q_A']):.0f} |",
        f"| max abs dQ_A, with [N m/s] | <= 1200 | {max(pe['max_abs_dQ_A']):.0f} / "
        f"{max(te['max_abs_dQ_A']):.0f} |",
        f"| max abs dQ_A, without [N m/s] | above 1200 | {max(pn['max_abs_dQ_A']):.0f} / "
        f"{max(tn['max_abs_dQ_A']):.0f} |",
        f"| max sigma_b / sigma_max, PCTOM with / without | < 1 / > 1 | "
        f"{pe['max_sigma_b_ratio']:.2f} / {pn['max_sigma_b_ratio']:.2f} (IMU estimate "
        f"{pe['max_sigma_b_ratio_est']:.2f} / {pn['max_sigma_b_ratio_est']:.2f}) |",
        f"| residual TCP vibration, PCTOM with / without [m/s^2] | much smaller with | "
        f"{pe['residual_vibration']:.3f} / {pn['residual_vibration']:.3f} |",
        f"| residual TCP vibration, PTPTOM with / without [m/s^2] | much smaller with | "
        f"{te['residual_vibration']:.3f} / {tn['residual_vibration']:.3f} |",
        "",
        "Q_A, dQ_A and sigma_b are the real robot's (gear spring torques and their rate, beam "
        "first-hinge moments); residual vibration is the peak |a2 - a2_des| in the first "
        f"{RESIDUAL_WINDOW} s after the motion (definitions: `flexsim.analysis.metrics`).",
        "",
        "## Per case",
        "",
        "| case | t_e [s] | RMS TCP acc. error [m/s^2] | residual vibration [m/s^2] | "
        "max abs Q_A [N m] | max abs dQ_A [N m/s] | sigma_b / sigma_max (gauge / IMU / "
        "corner) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for case, m in c.items():
        lines.append(
            f"| {case} | {m['t_e']:.4f} | {m['rms_tcp_acc_error']:.3f} | "
            f"{m['residual_vibration']:.3f} | {_fmt3(m['max_abs_Q_A'])} | "
            f"{_fmt3(m['max_abs_dQ_A'])} | {m['max_sigma_b_ratio']:.2f} / "
            f"{m['max_sigma_b_ratio_est']:.2f} / {m['max_sigma_b_combined_ratio']:.2f} |"
        )
    lines += [
        "",
        "sigma_b / sigma_max: eq. (34) from the beams' first-hinge moments (one bending direction "
        "at a time), from the IMU-based Q_A, and at the tube corner with both directions "
        "together, (|M_in| + |M_out|) / W.",
        "",
        "## The paper's claims on our robot",
        "",
    ]
    for cl in summary["claims"]:
        lines.append(
            f"- **{'holds' if cl['holds'] else 'does not hold'}**: {cl['claim']}. {cl['evidence']}."
        )
    if summary.get("mode_aware"):
        lines += [
            "",
            "## Mode-aware plans (beyond the paper: `flexsim.mode_aware`)",
            "",
        ]
        for cl in summary["mode_aware"]:
            missed = [k for k, ok in cl["checks"].items() if not ok]
            verdict = "meets its targets" if cl["holds"] else f"misses: {', '.join(missed)}"
            lines.append(f"- **{verdict}**: {cl['claim']}. {cl['evidence']}.")
    lines += ["", "## Figures and recordings", ""]
    for name, files in summary["experiments"].items():
        links = ", ".join(f"[{k}]({name}/{v})" for k, v in files.items())
        lines.append(f"- {name}: {links}")
    return "\n".join(lines) + "\n"


def _drop_other_summary(ctx: Context, config: dict[str, Any]) -> None:
    """A folder that holds the summary of a reproduce with another configuration loses it now:
    if this run is interrupted, no old summary.md stands over a mix of old and new figures."""
    old = ctx.out / "summary.json"
    if not old.exists():
        return
    try:
        was = json.loads(old.read_text()).get("config")
    except (OSError, ValueError, AttributeError):
        was = None
    if was != config:
        for f in (old, ctx.out / "summary.md"):
            f.unlink(missing_ok=True)
        ctx.say(
            f"{ctx.out} held a reproduce of another configuration ({was}): its summary is "
            "removed, this run writes every figure again"
        )


def reproduce(ctx: Context) -> dict[str, Any]:
    """Plan the four cases, run figs. 5-17, write ``summary.json`` and ``summary.md`` in
    ``ctx.out``; returns the summary.

    Raises:
        OSError: a file could not be written (a full disk), naming it; every file this run had
            written in ``ctx.out`` is removed, and the folder's summary with them (it would
            describe figures no longer there)."""
    ctx.out.mkdir(parents=True, exist_ok=True)
    summary = (ctx.out / "summary.json", ctx.out / "summary.md")
    with undone_on_write_failure(ctx.out, also=summary, say=ctx.say):
        return _reproduce(ctx)


def _reproduce(ctx: Context) -> dict[str, Any]:
    t0 = time.perf_counter()
    for f in clean_stale(ctx.out):
        ctx.say(f"removed {f}, left by a run that was killed")
    config = {"quick": ctx.quick, "grid": ctx.grid, "params_digest": ctx.params.digest()}
    _drop_other_summary(ctx, config)
    with steps(ctx.progress, "plans", len(ALL_CASES)) as done:
        for case in ALL_CASES:
            ctx.trajectory(case)
            done(case)
    experiments: dict[str, dict[str, str]] = {}
    modules = MODULES + MODE_AWARE_MODULES
    with steps(ctx.progress, "experiments", len(modules)) as done:
        for mod in modules:
            s = run_experiment(mod, ctx)
            experiments[mod] = {**s.get("files", {}), "summary": "summary.json"}
            done(mod)
    for case in ALL_CASES:
        ctx.case_run(case).save(ctx.folder("runs") / f"{case}.npz")
    cases = _case_table(ctx)
    lim = ctx.params.limits
    bounds = {"Q_A": lim.Q_A.tolist(), "dQ_A": lim.dQ_A.tolist()}
    summary: dict[str, Any] = {
        "quick": ctx.quick,
        "grid": ctx.grid,
        "paper": PAPER,
        "improvement_pct": improvement_pct(cases),
        "bounds": bounds,
        "cases": cases,
        "claims": check_claims(cases, bounds),
        "mode_aware": check_mode_aware(cases, bounds),
        "experiments": experiments,
        "runs": {case: f"runs/{case}.npz" for case in ALL_CASES},
        "config": config,
        "wall_s": time.perf_counter() - t0,
    }
    ids = {m: json.loads((ctx.out / m / "summary.json").read_text()).get("run_id") for m in modules}
    stale = [m for m, run_id in ids.items() if run_id != ctx.run_id]
    if stale:  # another process wrote into the folder meanwhile
        raise InputError(
            f"{ctx.out}: {', '.join(stale)} were written by another run while "
            "this one ran; run again into a folder of its own"
        )
    ctx.write_summary(ctx.out, summary)
    atomic_write_text(ctx.out / "summary.md", _markdown(summary))
    ctx.say(f"wrote {ctx.out / 'summary.md'} and summary.json ({summary['wall_s']:.0f} s)")
    out: dict[str, Any] = json.loads(json.dumps(summary, default=str))
    return out

"""What a workspace study says (``summary.json``, ``summary.md``, ``fig_workspace.png``).

The answers, in numbers (:func:`analyse`): per problem, on what share of the motions the
elastic bounds reduce the residual vibration against the plan without them; per problem and
case the median / 95th percentile / largest residual vibration, its slow and fast parts, the
stop error and the corner stress; the time each case costs against the elastic plan of the
same motion (median and largest ratio of t_e); how many plans solved; and for the mode-aware
plans, on how many motions they vibrate no more than the elastic plan.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from flexsim.experiments.common import figure_layout, save_figure, write_summary
from flexsim.experiments.study_table import read_rows
from flexsim.experiments.workspace import CASES, PROBLEMS, WorkspaceConfig
from flexsim.infra.atomic import atomic_write_text
from flexsim.motion.workspace import sample_motions

__all__ = ["analyse", "report"]

#: the run fields of summary.json (the table's, typed)
RUN_FIELDS = (
    "t_e",
    "residual_vibration",
    "residual_low",
    "residual_high",
    "residual_share_x",
    "residual_share_y",
    "residual_share_z",
    "stop_error",
    "rms_tcp_acc_error",
    "max_sigma_b_ratio",
    "max_sigma_b_combined_ratio",
    "max_abs_Q_A",
    "max_abs_dQ_A",
    "end_mode_hz",
    "end_mode_zeta",
)
#: the quantities whose distribution per case summary.md gives
DISTRIBUTIONS = (
    "residual_vibration",
    "residual_low",
    "residual_high",
    "stop_error",
    "max_sigma_b_ratio",
    "max_sigma_b_combined_ratio",
)
#: the vibration target the mode-aware plans are judged against [m/s^2]
TARGET = 0.3


def _runs(rows: list[dict[str, str]]) -> list[dict[str, Any]]:
    out = []
    for r in rows:
        run: dict[str, Any] = {
            "motion": int(r["motion"]),
            "problem": r["problem"],
            "case": r["case"],
        }
        run.update({k: float(r[k]) for k in RUN_FIELDS})
        run.update(iterations=int(float(r["iterations"] or 0)), run=r["run"], error=r["error"])
        out.append(run)
    return out


def _quantiles(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {"n": 0}
    return {
        "n": int(x.size),
        "p50": float(np.percentile(x, 50)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
    }


def analyse(runs: list[dict[str, Any]], n_motions: int) -> dict[str, Any]:
    """The study's answers (module doc)."""
    by = {(r["problem"], r["case"], r["motion"]): r for r in runs}
    out: dict[str, Any] = {}
    for problem in PROBLEMS:
        ok = {
            c: [
                m
                for m in range(n_motions)
                if (problem, c, m) in by and not by[problem, c, m]["error"]
            ]
            for c in CASES
        }
        entry: dict[str, Any] = {"solved": {c: len(ok[c]) for c in CASES}}
        for c in CASES:
            entry[c] = {
                q: _quantiles(np.array([by[problem, c, m][q] for m in ok[c]]))
                for q in DISTRIBUTIONS
            }
        both = [m for m in ok["elastic"] if m in ok["none"]]
        less = [
            m
            for m in both
            if by[problem, "elastic", m]["residual_vibration"]
            < by[problem, "none", m]["residual_vibration"]
        ]
        entry["elastic_reduces_vibration"] = {
            "motions": len(both),
            "share": (len(less) / len(both) if both else math.nan),
        }
        times: dict[str, Any] = {}
        for c in ("none", "mode_aware"):
            pair = [m for m in ok["elastic"] if m in ok[c]]
            ratio = np.array(
                [by[problem, c, m]["t_e"] / by[problem, "elastic", m]["t_e"] for m in pair]
            )
            times[c] = {
                "n": len(pair),
                "median": float(np.median(ratio)) if pair else math.nan,
                "max": float(np.max(ratio)) if pair else math.nan,
            }
        entry["t_e_over_elastic"] = times
        pair = [m for m in ok["elastic"] if m in ok["mode_aware"]]
        worse = [
            m
            for m in pair
            if by[problem, "mode_aware", m]["residual_vibration"]
            > by[problem, "elastic", m]["residual_vibration"]
        ]
        within = [
            m
            for m in ok["mode_aware"]
            if by[problem, "mode_aware", m]["residual_vibration"] <= TARGET
        ]
        entry["mode_aware_summary"] = {
            "worse_than_elastic": worse,
            "within_target": len(within),
            "target": TARGET,
        }
        out[problem] = entry
    return out


def _figure(runs: list[dict[str, Any]], n_motions: int, config: WorkspaceConfig) -> Any:
    fig, axes = plt.subplots(2, 2, figsize=(14, 8), sharex=True)
    by = {(r["problem"], r["case"], r["motion"]): r for r in runs}
    x = np.arange(n_motions)
    width = 0.27
    colors = {"elastic": "tab:blue", "none": "tab:orange", "mode_aware": "tab:green"}
    for col, (problem, kind) in enumerate(PROBLEMS.items()):
        ax = axes[0, col]
        for k, c in enumerate(CASES):
            y = [
                by.get((problem, c, m), {}).get("residual_vibration", math.nan)
                for m in range(n_motions)
            ]
            ax.bar(x + (k - 1) * width, y, width, color=colors[c], label=c.replace("_", "-"))
        ax.axhline(TARGET, color="k", ls="--", lw=0.8, label=f"{TARGET} m/s^2")
        ax.set_yscale("log")
        ax.set_ylabel("residual vibration [m/s^2]")
        ax.set_title(f"{kind.upper()} ({problem}): residual vibration per motion")
        ax.legend(fontsize=8, ncol=2)
        ax.grid(alpha=0.3, which="both")
        ax = axes[1, col]
        for c in ("none", "mode_aware"):
            y = [
                by.get((problem, c, m), {}).get("t_e", math.nan)
                / by.get((problem, "elastic", m), {}).get("t_e", math.nan)
                for m in range(n_motions)
            ]
            ax.plot(x, y, "o-", color=colors[c], label=f"{c.replace('_', '-')} / elastic")
        ax.axhline(1.0, color="tab:blue", lw=0.8)
        ax.set_ylabel("t_e / t_e of the elastic plan")
        ax.set_xlabel("motion")
        ax.set_title(f"{kind.upper()} ({problem}): motion time against the elastic plan")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"Workspace study: {n_motions} motions (seed {config.seed}), N = "
        f"{config.grid}, AC on the MJCF robot"
    )
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return fig


def _markdown(config: WorkspaceConfig, summary: dict[str, Any]) -> str:
    a = summary["analysis"]
    n = len(summary["motions"])
    lines = [
        "# Workspace study",
        "",
        f"{n} motions (seed {config.seed}; straight lines of {config.region.min_length:g} m or "
        f"more in the region of flexsim.motion.workspace) x 2 problems x 3 cases, plans N = "
        f"{config.grid} on the nominal reduced model, each one closed-loop AC run on the "
        "nominal MJCF robot.",
        "",
        "## Do the elastic bounds reduce the vibration?",
        "",
    ]
    for problem, kind in PROBLEMS.items():
        e = a[problem]["elastic_reduces_vibration"]
        lines.append(
            f"- {kind.upper()}: on {100 * e['share']:.0f} % of {e['motions']} motions "
            "the elastic plan vibrates less than the plan without the bounds."
        )
    lines += [
        "",
        "## Residual vibration per case [m/s^2] (p50 / p95 / max)",
        "",
        "| problem | case | solved | residual | slow (< 4 Hz) | fast | stop error | "
        "sigma_b / sigma_max, eq. (34) | corner stress / sigma_max, eq. (34') |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for problem, kind in PROBLEMS.items():
        for c in CASES:
            st = a[problem][c]
            cells = []
            for q in DISTRIBUTIONS:
                s = st[q]
                cells.append(f"{s['p50']:.3f} / {s['p95']:.3f} / {s['max']:.3f}" if s["n"] else "-")
            lines.append(
                f"| {kind.upper()} | {c} | {a[problem]['solved'][c]} of {n} | "
                + " | ".join(cells)
                + " |"
            )
    lines += [
        "",
        "## Time against the elastic plan of the same motion (median / max of t_e ratios)",
        "",
    ]
    for problem, kind in PROBLEMS.items():
        t = a[problem]["t_e_over_elastic"]
        lines.append(
            f"- {kind.upper()}: without the bounds {t['none']['median']:.3f} / "
            f"{t['none']['max']:.3f}; mode-aware {t['mode_aware']['median']:.3f} / "
            f"{t['mode_aware']['max']:.3f}"
        )
    lines += ["", "## Mode-aware plans", ""]
    for problem, kind in PROBLEMS.items():
        m = a[problem]["mode_aware_summary"]
        worse = ", ".join(map(str, m["worse_than_elastic"])) or "none"
        lines.append(
            f"- {kind.upper()}: {m['within_target']} of {n} motions within "
            f"{m['target']} m/s^2; vibrating more than the elastic plan: {worse}"
        )
    files = summary["files"]
    lines += [
        "",
        f"Table: [{files['table']}]({files['table']}), figure: "
        f"[{files['png']}]({files['png']}), run logs in runs/.",
    ]
    return "\n".join(lines) + "\n"


def report(config: WorkspaceConfig, folder: Path) -> dict[str, Any]:
    """Write ``fig_workspace.png``, ``summary.json`` and ``summary.md`` from the table in
    ``folder``; returns the summary."""
    from flexsim.model.kinematics import Kinematics
    from flexsim.model.params import load_params

    kin = Kinematics.from_params(load_params(config.params_path))
    motions = sample_motions(kin, config.motions, config.seed, config.region)
    runs = _runs(read_rows(folder / "table.csv"))
    analysis = analyse(runs, config.motions)
    fig = _figure(runs, config.motions, config)
    layout = figure_layout(fig)
    png = save_figure(fig, folder / "fig_workspace.png")
    files = {"table": "table.csv", "png": Path(png).name}
    summary = {
        "config": config.describe(),
        "motions": [m.describe() for m in motions],
        "runs": runs,
        "analysis": analysis,
        "files": files,
        "layout": layout,
    }
    write_summary(folder, summary)
    atomic_write_text(folder / "summary.md", _markdown(config, summary))
    return summary

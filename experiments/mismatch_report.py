"""What a mismatch study says: distributions of each metric with vs without the elastic bounds,
a sensitivity ranking of the parameters (Spearman rank correlation), the worst case replayed as
a rerun recording, ``summary.json`` and ``summary.md``.

The headline answer (``robustness``): for each planner, the 95th percentile of the residual
vibration and of sigma_b / sigma_max over the samples, with against without the elastic bounds,
and the share of samples whose true bending stress exceeds sigma_max.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from scipy.stats import spearmanr

from flexsim.analysis.rerun_log import write_rrd
from flexsim.experiments.common import figure_layout, save_figure, write_summary
from flexsim.experiments.mismatch import METRICS, SampleTask, StudyConfig, run_case
from flexsim.experiments.study_table import read_rows
from flexsim.infra.atomic import atomic_write_text
from flexsim.infra.errors import InputError
from flexsim.infra.files import read_json
from flexsim.motion.trajectory import Trajectory

__all__ = ["analyse", "compare_studies", "report", "study_label"]

#: metrics drawn and ranked, with their units
SHOWN = {
    "residual_vibration": "m/s^2",
    "rms_tcp_acc_error": "m/s^2",
    "max_sigma_b_ratio": "1",
    "max_sigma_b_combined_ratio": "1",
    "max_abs_dQ_A": "N m/s",
    "max_abs_Q_A": "N m",
    "max_tcp_error": "m",
}
#: what the figure calls each metric
TITLES = {
    "residual_vibration": "residual TCP vibration",
    "rms_tcp_acc_error": "RMS TCP-acceleration error",
    "max_sigma_b_ratio": "max bending stress / sigma_max, eq. (34)",
    "max_sigma_b_combined_ratio": "max tube-corner stress / sigma_max, eq. (34')",
    "max_abs_dQ_A": "max |dQ_A/dt|",
    "max_abs_Q_A": "max |Q_A|",
    "max_tcp_error": "max TCP position error",
}


def _case_label(case: str) -> str:
    kind, elastic = case.split("_", 1)
    return f"{kind.upper()}\n{'with' if elastic == 'elastic' else 'without'} bounds"


def _noise_band(n: int) -> float:
    """|rho| a Spearman rank correlation reaches by chance (no relation, two-sided 95 %) with n
    samples: t / sqrt(n - 2 + t^2), t the Student-t quantile with n - 2 degrees of freedom
    (about 1.96 / sqrt(n - 1) for many samples, and below 1 for few, where that one is not);
    1 for n <= 3, where no rank correlation is beyond chance."""
    if n <= 3:
        return 1.0
    from scipy.stats import t as student

    q = float(student.ppf(0.975, n - 2))
    return q / math.sqrt(n - 2 + q * q)


def _columns(rows: list[dict[str, str]], case: str, names: list[str]) -> dict[str, np.ndarray]:
    sel = [r for r in rows if r["case"] == case and not r["error"]]
    return {n: np.array([float(r[n]) for r in sel]) for n in names}


def _quantiles(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {"n": 0}
    return {
        "n": int(x.size),
        "p50": float(np.percentile(x, 50)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
        "mean": float(np.mean(x)),
    }


def analyse(rows: list[dict[str, str]], config: StudyConfig) -> dict[str, Any]:
    """Quantiles per case and metric, robustness with vs without, sensitivity ranking."""
    pnames = [p.name for p in config.spec]
    cols = {c: _columns(rows, c, pnames + list(METRICS)) for c in config.cases}
    stats = {c: {m: _quantiles(cols[c][m]) for m in METRICS} for c in config.cases}
    failed = {c: sum(1 for r in rows if r["case"] == c and r["error"]) for c in config.cases}
    robustness: dict[str, Any] = {}
    for kind in ("pctom", "ptptom"):
        e, n = f"{kind}_elastic", f"{kind}_none"
        if e not in cols or n not in cols:
            continue
        entry: dict[str, Any] = {}
        for m in (
            "residual_vibration",
            "max_sigma_b_ratio",
            "max_sigma_b_combined_ratio",
            "rms_tcp_acc_error",
        ):
            pe, pn = stats[e][m].get("p95", math.nan), stats[n][m].get("p95", math.nan)
            entry[m] = {"p95_with": pe, "p95_without": pn, "ratio_without_over_with": pn / pe}
        entry["share_sigma_b_above_max"] = {
            "with": float(np.mean(cols[e]["max_sigma_b_ratio"] > 1.0)),
            "without": float(np.mean(cols[n]["max_sigma_b_ratio"] > 1.0)),
        }
        entry["share_corner_above_max"] = {
            "with": float(np.mean(cols[e]["max_sigma_b_combined_ratio"] > 1.0)),
            "without": float(np.mean(cols[n]["max_sigma_b_combined_ratio"] > 1.0)),
        }
        robustness[kind] = entry
    for kind in ("pctom", "ptptom"):
        ma = f"{kind}_mode_aware"
        if ma in cols:
            robustness.setdefault(kind, {})["mode_aware"] = {
                "residual_vibration_p95": stats[ma]["residual_vibration"].get("p95", math.nan),
                "share_sigma_b_above_max": float(np.mean(cols[ma]["max_sigma_b_ratio"] > 1.0)),
                "corner_p95": stats[ma]["max_sigma_b_combined_ratio"].get("p95", math.nan),
                "share_corner_above_max": float(
                    np.mean(cols[ma]["max_sigma_b_combined_ratio"] > 1.0)
                ),
            }
    sensitivity: dict[str, dict[str, float]] = {}
    for m in ("residual_vibration", "max_sigma_b_ratio"):
        rho: dict[str, list[float]] = {p: [] for p in pnames}
        for c in config.cases:
            y = cols[c][m]
            for p in pnames:
                x = cols[c][p]
                if y.size >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0:
                    rho[p].append(float(spearmanr(x, y).statistic))
        mean = {p: float(np.mean(v)) if v else math.nan for p, v in rho.items()}
        sensitivity[m] = dict(sorted(mean.items(), key=lambda kv: -abs(np.nan_to_num(kv[1]))))
    fell_back = None
    if config.adaptive:
        ok = [r for r in rows if not r["error"]]
        fell_back = float(np.mean([float(r["fell_back"]) for r in ok])) if ok else math.nan
    return {
        "stats": stats,
        "failed": failed,
        "robustness": robustness,
        "sensitivity": sensitivity,
        "rows": len(rows),
        "fell_back_share": fell_back,
    }


def _figure(rows: list[dict[str, str]], config: StudyConfig, analysis: dict[str, Any]) -> Any:
    metrics = list(SHOWN)
    fig, axes = plt.subplots(3, 3, figsize=(15, 11))
    flat = axes.ravel()
    for ax, m in zip(flat[: len(metrics)], metrics, strict=True):
        data = [_columns(rows, c, [m])[m] for c in config.cases]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(
            range(1, len(config.cases) + 1), [_case_label(c) for c in config.cases], fontsize=7
        )
        if m in ("max_sigma_b_ratio", "max_sigma_b_combined_ratio"):
            ax.axhline(1.0, color="r", ls="--", lw=0.8, label="sigma_max")
        ax.set_title(f"{TITLES[m]} [{SHOWN[m]}]", fontsize=9)
        ax.grid(alpha=0.3)
    band = _noise_band(config.samples)
    labels = {p.name: f"{p.name.replace('_', ' ')} ({p.key})" for p in config.spec}
    for ax, m in zip(
        flat[len(metrics) :], ("residual_vibration", "max_sigma_b_ratio"), strict=True
    ):
        s = analysis["sensitivity"][m]
        names = list(s)
        ax.barh([labels.get(n, n) for n in names[::-1]], [s[n] for n in names][::-1])
        ax.axvline(0.0, color="k", lw=0.6)
        ax.axvspan(-band, band, color="0.9", zorder=0, label=f"chance level, |rho| < {band:.2f}")
        ax.set_xlim(-1, 1)
        # short enough for the panel beside its long tick labels (the full title was cut)
        short = {"residual_vibration": "residual vibration", "max_sigma_b_ratio": "bending stress"}
        ax.set_title(f"rank correlation: {short[m]}", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.legend(loc="lower right", fontsize=7)
    fig.suptitle(
        f"Model mismatch: {config.samples} samples (seed {config.seed}), AC on the "
        "perturbed MJCF robot, plans and controller nominal"
    )
    fig.text(
        0.5,
        0.005,
        f"{config.samples} samples per case: a box's whiskers and a p95 rest on "
        f"the few largest samples, and a rank correlation inside +-{band:.2f} is within "
        "chance (95 %); more samples (--samples) narrow both",
        ha="center",
        fontsize=8,
        color="tab:red",
    )
    fig.tight_layout(rect=(0, 0.03, 1, 0.96))
    return fig


def _worst(rows: list[dict[str, str]]) -> dict[str, str] | None:
    ok = [r for r in rows if not r["error"]]
    return max(ok, key=lambda r: float(r["residual_vibration"])) if ok else None


def _markdown(config: StudyConfig, summary: dict[str, Any]) -> str:
    a = summary["analysis"]
    lines = [
        "# Model-mismatch study",
        "",
        f"{config.samples} samples (Latin hypercube, seed {config.seed}) x {len(config.cases)} "
        f"cases = {a['rows']} runs; failed runs: {sum(a['failed'].values())}. Plans N = "
        f"{config.grid}, nominal; the MJCF robot perturbed per sample"
        + (
            "; every run adaptive (payload identified in the settle phase, the motion planned "
            "again for it from its plans every 0.5 kg, a mode-aware one from its rule's; elastic "
            f"margin {config.adapt_margin_per_kg:g} per kg of payload change)."
            if config.adaptive
            else "."
        ),
        "",
        "## Robustness: 95th percentile over the samples, with / without the elastic bounds",
    ]
    paired = {k: r for k, r in a["robustness"].items() if "residual_vibration" in r}
    if paired:
        lines += [
            "",
            "| planner | residual vibration [m/s^2] | sigma_b / sigma_max (eq. 34) | "
            "corner stress / sigma_max (eq. 34') | RMS TCP acc. error [m/s^2] | share "
            "with sigma_b > sigma_max (eq. 34 / corner) |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
    else:
        lines += [
            "",
            "(no planner with both cases, with and without the elastic bounds, in this study)",
        ]
    for kind, r in paired.items():
        rv, sb, rms = r["residual_vibration"], r["max_sigma_b_ratio"], r["rms_tcp_acc_error"]
        sh, shc = r["share_sigma_b_above_max"], r["share_corner_above_max"]
        sc = r["max_sigma_b_combined_ratio"]
        lines.append(
            f"| {kind.upper()} | {rv['p95_with']:.3f} / {rv['p95_without']:.3f} | "
            f"{sb['p95_with']:.3f} / {sb['p95_without']:.3f} | {sc['p95_with']:.3f} / "
            f"{sc['p95_without']:.3f} | {rms['p95_with']:.3f} / {rms['p95_without']:.3f} | "
            f"{100 * sh['with']:.0f} % / {100 * sh['without']:.0f} % (eq. 34), "
            f"{100 * shc['with']:.0f} % / {100 * shc['without']:.0f} % (corner) |"
        )
    ma = {k: r["mode_aware"] for k, r in a["robustness"].items() if "mode_aware" in r}
    if ma:
        lines += [
            "",
            "Mode-aware plans: 95th percentile of the residual vibration "
            + ", ".join(
                f"{k.upper()} {v['residual_vibration_p95']:.3f} m/s^2 "
                f"({100 * v['share_sigma_b_above_max']:.0f} % with sigma_b > "
                f"sigma_max by eq. (34), corner stress p95 {v['corner_p95']:.3f} "
                f"sigma_max, {100 * v['share_corner_above_max']:.0f} % over it)"
                for k, v in ma.items()
            )
            + ".",
        ]
    lines += ["", "## Sensitivity (mean Spearman rank correlation over the cases)", ""]
    for m, s in a["sensitivity"].items():
        ranked = ", ".join(f"{p} {v:+.2f}" for p, v in s.items())
        lines.append(f"- {m}: {ranked}")
    lines += [
        "",
        "## Per case (median / 95th percentile)",
        "",
        "| case | " + " | ".join(f"{m} [{u}]" for m, u in SHOWN.items()) + " |",
        "| --- |" + " --- |" * len(SHOWN),
    ]
    for c, st in a["stats"].items():
        cells = [
            f"{st[m]['p50']:.3g} / {st[m]['p95']:.3g}" if st[m].get("n") else "-" for m in SHOWN
        ]
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    w, files = summary.get("worst"), summary["files"]
    if w:
        rrd = files.get("worst_rrd")
        lines += [
            "",
            f"Worst case (largest residual vibration): sample {w['sample']}, "
            f"{w['case']}, {float(w['residual_vibration']):.3f} m/s^2"
            + (f", replayed in [{rrd}]({rrd})." if rrd else "."),
        ]
    if "comparison" in summary:
        lines += _comparison_markdown(summary["comparison"])
    lines += [
        "",
        f"Table: [{files['table']}]({files['table']}), figure: [{files['png']}]({files['png']}).",
    ]
    return "\n".join(lines) + "\n"


def study_label(config: dict[str, Any]) -> str:
    """What a study is, in the comparison's words: adaptive, payload known or unknown."""
    if config.get("adaptive"):
        return "payload unknown, adaptive"
    keys = {p["key"] for p in config.get("spec", [])}
    return "payload unknown" if "payload.mass" in keys else "payload known"


def compare_studies(folders: Sequence[Path]) -> dict[str, Any]:
    """Side by side (``summary.json`` of each study folder): per planner, the elastic case's
    p95 residual vibration and share of samples with sigma_b > sigma_max, and for an adaptive
    study the share that fell back to the nominal plan."""
    out: dict[str, Any] = {}
    for f in folders:
        file = Path(f) / "summary.json"
        summ = read_json(file, "mismatch summary", ValueError)
        entry: dict[str, Any] = {"folder": str(f)}
        try:
            for kind, r in summ["analysis"]["robustness"].items():
                if "residual_vibration" in r:
                    entry[kind] = {
                        "residual_vibration_p95": float(r["residual_vibration"]["p95_with"]),
                        "share_sigma_b_above_max": float(r["share_sigma_b_above_max"]["with"]),
                    }
            entry["fell_back_share"] = summ["analysis"].get("fell_back_share")
            out[study_label(summ["config"])] = entry
        except (KeyError, TypeError, AttributeError, ValueError) as e:
            why = f"{type(e).__name__}: {e}"
            raise InputError(
                f"{file} is not the summary of a flexsim mismatch study ({why}); "
                "run the study again"
            ) from None
    return out


def _comparison_markdown(comparison: dict[str, Any]) -> list[str]:
    kinds = sorted({k for e in comparison.values() for k in e if k in ("pctom", "ptptom")})
    lines = [
        "",
        "## The studies side by side (plans with the elastic bounds)",
        "",
        "| study | "
        + " | ".join(
            f"{k.upper()} residual p95 [m/s^2] | {k.upper()} share sigma_b > sigma_max"
            for k in kinds
        )
        + " | fell back |",
        "| --- |" + " --- | --- |" * len(kinds) + " --- |",
    ]
    for label, e in comparison.items():
        cells = []
        for k in kinds:
            r = e.get(k)
            cells += (
                [
                    f"{r['residual_vibration_p95']:.3f}",
                    f"{100 * r['share_sigma_b_above_max']:.0f} %",
                ]
                if r
                else ["-", "-"]
            )
        fb = e.get("fell_back_share")
        cells.append("-" if fb is None else f"{100 * fb:.0f} %")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def report(
    config: StudyConfig,
    folder: Path,
    trajectories: dict[str, Trajectory],
    *,
    replay_worst: bool = True,
    compare: Sequence[Path] = (),
) -> dict[str, Any]:
    """Write ``mismatch.png``, ``worst_case.rrd``, ``summary.json`` and ``summary.md`` from the
    study table in ``folder``, with the studies in ``compare`` (their folders) side by side;
    returns the summary."""
    rows = read_rows(folder / "table.csv")
    analysis = analyse(rows, config)
    fig = _figure(rows, config, analysis)
    layout = figure_layout(fig)
    png = save_figure(fig, folder / "mismatch.png")
    files = {"table": "table.csv", "png": Path(png).name}
    worst = _worst(rows)
    if worst is not None and replay_worst:
        pnames = [p.name for p in config.spec]
        task = SampleTask(int(worst["sample"]), {p: float(worst[p]) for p in pnames}, config)
        run, real = run_case(task, trajectories[worst["case"]], record_qpos=True)
        rrd = write_rrd(
            folder / "worst_case.rrd",
            {f"sample{task.index}": (run, real.robot)},
            params=real.params,
            stress=True,
            name="mismatch_worst_case",
        )
        files["worst_rrd"] = Path(rrd).name
    summary = {
        "config": config.describe(),
        "analysis": analysis,
        "worst": worst,
        "files": files,
        "layout": layout,
    }
    write_summary(folder, summary)
    if compare:
        summary["comparison"] = compare_studies([folder, *compare])
        write_summary(folder, summary)
    atomic_write_text(folder / "summary.md", _markdown(config, summary))
    return summary

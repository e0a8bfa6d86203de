"""The three kinds of figure the paper draws for a planned case (figs. 8-17), each from the
case's closed-loop run (AC on the MJCF robot, :meth:`Context.case_run`):

* :func:`acceleration_figure` (figs. 8-11): accelerations at the third joint 2a1 and at the TCP
  3a2 (sensor frames), measured against desired, per axis;
* :func:`torque_figure` (figs. 12-15): Q_A and dQ_A per axis (and the planned d2Q_A of a plan
  bounding it): desired (eq. 18 along the plan),
  estimated from the IMUs (eq. 20, dQ_A through the derivative filter) and the true gear spring
  torque of the real robot (and its rate), with the bounds drawn;
* :func:`stress_figure` (figs. 16/17): bending stresses sigma_b,1..3 of eq. (34) against
  sigma_max (35), from the accelerometer-based Q_A (as the paper computes them) and from the
  beams' own first-hinge moments (the strain-gauge comparison the paper wished for).

Each writes ``<name>.png`` and ``.pdf`` and ``summary.json`` in its folder, links the case's
recording (``runs/<kind>[_mode_aware].rrd``: the case with the ones it is compared with,
:meth:`Context.case_recording`), and returns the summary (the
case's metrics of :mod:`flexsim.analysis.metrics` plus the figure's own). The figures of a kind
(with, without the elastic bounds, mode-aware) share their y limits, so their heights compare.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from flexsim.analysis.metrics import case_metrics, dQ_A_true, sigma_b_combined, sigma_b_est
from flexsim.experiments.common import Context, figure_canvas, figure_layout, save_figure
from flexsim.mode_aware import MODE_AWARE_CASES
from flexsim.planners.cases import Case
from flexsim.sim.runlog import RunLog

__all__ = ["acceleration_figure", "case_title", "stress_figure", "torque_figure"]

AXES = ("x", "y", "z")
MPA = 1e-6  # Pa -> N/mm^2


def case_title(case: str) -> str:
    if case in MODE_AWARE_CASES:
        return f"{case.split('_')[0].upper()} mode-aware (elastic bounds, d2Q_A bound, shaper)"
    c = Case.parse(case)
    return f"{c.kind.upper()} {'with' if c.elastic_limits else 'without'} additional constraints"


def _partners(ctx: Context, case: str) -> list[str]:
    """The cases whose figures of a kind share y limits: the kind's plans with and without the
    elastic bounds (and the mode-aware one when this is it), so "higher without" shows."""
    kind = case.split("_")[0]
    return [f"{kind}_elastic", f"{kind}_none"] + ([case] if case in MODE_AWARE_CASES else [])


def _limits(ctx: Context, case: str, signal: Any) -> list[tuple[float, float]]:
    """Per-panel y limits over every partner case's run: ``signal(run)`` is (n, panels)."""
    values = [np.asarray(signal(ctx.case_run(c))) for c in _partners(ctx, case)]
    lo = np.min([v.min(axis=0) for v in values], axis=0)
    hi = np.max([v.max(axis=0) for v in values], axis=0)
    pad = 0.05 * np.maximum(hi - lo, 1e-9)
    return [(float(a), float(b)) for a, b in zip(lo - pad, hi + pad, strict=True)]


def _motion(ax: Any, run: RunLog, first: bool) -> None:
    ax.axvspan(
        0.0,
        run.duration,
        color="0.92",
        zorder=0,
        label="motion, $0 \\leq t \\leq t_e$" if first else None,
    )


def _legend(fig: Any, axes: Any, ncol: int = 5) -> None:
    """One legend for the figure, above the panels (it covers no curve): the first panel's
    entries and any other panel's that it lacks."""
    handles, labels = [], []
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(
        handles,
        labels,
        loc="upper center",
        ncol=ncol,
        fontsize=8,
        bbox_to_anchor=(0.5, 0.925),
        frameon=False,
    )


def _finish(
    ctx: Context, name: str, case: str, figure: int | str, fig: Any, extra: dict[str, Any]
) -> dict[str, Any]:
    """Save the figure, link the case's recording, write and return the summary."""
    folder = ctx.folder(name)
    run = ctx.case_run(case)
    traj = ctx.trajectory(case)
    ctx.quick_mark(fig)
    layout = figure_layout(fig)
    canvas = figure_canvas(fig)
    png = save_figure(fig, folder / f"{name}.png", pdf=True)
    rrd = ctx.case_recording(case, _partners(ctx, case))
    planner = {k: traj.meta.get(k) for k in ("kind", "N", "iterations", "violations_pct")}
    summary = {
        "experiment": name,
        "figure": figure,
        "case": case,
        "title": case_title(case),
        "quick": ctx.quick,
        "t_e": traj.duration,
        "planner": planner,
        **case_metrics(run, ctx.params).as_dict(),
        **extra,
        "units": {
            "t_e": "s",
            "rms_tcp_acc_error": "m/s^2",
            "residual_vibration": "m/s^2",
            "max_abs_Q_A": "N m",
            "max_abs_dQ_A": "N m/s",
            "max_sigma_b_ratio": "1",
        },
        "layout": layout,
        "canvas": canvas,
        "y_limits_shared_with": _partners(ctx, case),
        "files": {"png": Path(png).name, "pdf": f"{name}.pdf", "rrd": os.path.relpath(rrd, folder)},
    }
    ctx.write_summary(folder, summary)
    return summary


def _rms(x: np.ndarray, mask: np.ndarray) -> list[float]:
    return [float(v) for v in np.sqrt(np.mean(x[mask] ** 2, axis=0))]


def acceleration_figure(ctx: Context, name: str, case: str, figure: int | str) -> dict[str, Any]:
    """Figs. 8-11: 2a1 and 3a2, measured vs desired, per axis (y limits shared with the
    kind's other case)."""
    run = ctx.case_run(case)
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    # the paper's notation: 2a1 at the third joint (frame 2), 3a2 at the TCP (frame 3)
    for col, (sensor, label) in enumerate(
        (("a1", "{{}}_2{}_{{1,{}}}"), ("a2", "{{}}_3{}_{{2,{}}}"))
    ):
        lims = _limits(ctx, case, lambda r, s=sensor: np.vstack([r[s], r[f"{s}_des"]]))
        for i, ax in enumerate(axes[:, col]):
            ax.plot(run.t, run[f"{sensor}_des"][:, i], "k", lw=1, label="desired")
            ax.plot(
                run.t, run[sensor][:, i], color="tab:blue", lw=0.9, label="measured (MJCF robot)"
            )
            _motion(ax, run, i == 0)
            ax.set_ylim(lims[i])
            ax.set_ylabel(f"${label.format('a', AXES[i])}$ [m/s$^2$]")
            ax.grid(alpha=0.3)
        axes[0, col].set_title(
            "third joint ${}_2\\mathbf{a}_1$" if sensor == "a1" else "TCP ${}_3\\mathbf{a}_2$"
        )
        axes[-1, col].set_xlabel("t [s]")
    m = case_metrics(run, ctx.params)
    fig.suptitle(
        f"Fig. {figure}: accelerations, {case_title(case)} ($t_e$ = {run.duration:.3f} s)\n"
        f"TCP RMS error {m.rms_tcp_acc_error:.2f}, residual vibration "
        f"{m.residual_vibration:.2f} m/s$^2$",
        fontsize=10,
    )
    _legend(fig, axes)
    fig.tight_layout(rect=(0, 0.02, 1, 0.9))
    motion = run.phase("motion")
    extra = {
        "rms_a1_error_per_axis": _rms(run["a1"] - run["a1_des"], motion),
        "rms_a2_error_per_axis": _rms(run["a2"] - run["a2_des"], motion),
    }
    return _finish(ctx, name, case, figure, fig, extra)


def torque_figure(ctx: Context, name: str, case: str, figure: int | str) -> dict[str, Any]:
    """Figs. 12-15: Q_A and dQ_A per axis, desired / estimated / true, with the bounds (y
    limits shared with the kind's other case); a plan with a d2Q_A bound (the mode-aware ones)
    has a third column, its planned d2Q_A/dt2 against that bound."""
    run = ctx.case_run(case)
    lim = ctx.params.limits
    dtrue = dQ_A_true(run)
    traj = ctx.trajectory(case)
    ddQ_bound = (traj.meta.get("limits") or {}).get("ddQ_A")
    cols = 2 if ddQ_bound is None else 3
    fig, axes = plt.subplots(3, cols, figsize=(11 if cols == 2 else 15, 7.5), sharex=True)
    series = (
        (
            "Q_{{A{}}}",
            "N m",
            run["Q_A_des"],
            run["Q_A_est"],
            run["Q_A_true"],
            lim.Q_A,
            lambda r: np.vstack([r["Q_A_true"], r["Q_A_est"], r["Q_A_des"]]),
        ),
        (
            "\\dot{{Q}}_{{A{}}}",
            "N m/s",
            run["dQ_A_des"],
            run["dQ_A_est"],
            dtrue,
            lim.dQ_A,
            lambda r: np.vstack([dQ_A_true(r), r["dQ_A_est"], r["dQ_A_des"]]),
        ),
    )
    for col, (sym, unit, des, est, true, bound, signal) in enumerate(series):
        lims = _limits(ctx, case, signal)
        for i, ax in enumerate(axes[:, col]):
            ax.plot(run.t, des[:, i], "k", lw=1, label="desired (eq. 18)")
            ax.plot(run.t, est[:, i], color="tab:blue", lw=0.9, label="estimated (IMU, eq. 20)")
            # on top: the quantity the bound is about
            ax.plot(
                run.t, true[:, i], color="tab:orange", lw=0.9, label="true (gear spring)", zorder=3
            )
            for s in (-1, 1):
                ax.axhline(
                    s * bound[i],
                    color="r",
                    ls="--",
                    lw=0.8,
                    label=f"$\\pm$bound ({lim.Q_A[0]:g} N m, {lim.dQ_A[0]:g} N m/s)"
                    if s > 0 and i == 0 and col == 0
                    else None,
                )
            _motion(ax, run, i == 0 and col == 0)
            lo, hi = lims[i]
            ax.set_ylim(min(lo, -1.15 * bound[i]), max(hi, 1.15 * bound[i]))
            ax.set_ylabel(f"${sym.format(i + 1)}$ [{unit}]")
            ax.grid(alpha=0.3)
        axes[-1, col].set_xlabel("t [s]")
    after = ~run.phase("settle")
    peak_Q = float(np.max(np.max(np.abs(run["Q_A_true"][after]), axis=0) / lim.Q_A))
    peak_dQ = float(np.max(np.max(np.abs(dtrue[after]), axis=0) / lim.dQ_A))
    ddQ_note, peak_ddQ = "", None
    if ddQ_bound is not None:
        # the plan's own d2Q_A (eq. 16's derivative) on the run's cycles: what the bound is on;
        # the true one, a second difference of the gear torque, is the gear's 100 Hz ringing
        z = traj.flat_output_at(np.clip(run.t, 0.0, traj.duration), kinematics=ctx.model.kinematics)
        planned = ctx.model.flat_outputs(z)["ddQ_A"]
        planned[~run.phase("motion")] = 0.0
        b = np.asarray(ddQ_bound, dtype=float)
        peak_ddQ = float(np.max(np.max(np.abs(planned), axis=0) / b))
        for i, ax in enumerate(axes[:, 2]):
            ax.plot(run.t, planned[:, i], "k", lw=1, label="planned (derivative of eq. 16)")
            for s in (-1, 1):
                ax.axhline(
                    s * b[i],
                    color="tab:purple",
                    ls="--",
                    lw=0.8,
                    label=f"$\\pm\\ddot{{Q}}_A$ bound ({b[0]:.3g} N m/s$^2$)"
                    if s > 0 and i == 0
                    else None,
                )
            _motion(ax, run, False)
            ax.set_ylim(-1.15 * b[i], 1.15 * b[i])
            ax.set_ylabel(f"$\\ddot{{Q}}_{{A{i + 1}}}$ [N m/s$^2$]")
            ax.grid(alpha=0.3)
        axes[-1, 2].set_xlabel("t [s]")
        ddQ_note = f"; planned $\\ddot{{Q}}_A$ peak / bound {peak_ddQ:.2f}"
    shown = "$Q_A$ and $\\dot{Q}_A$" if cols == 2 else "$Q_A$, $\\dot{Q}_A$ and $\\ddot{Q}_A$"
    fig.suptitle(
        f"Fig. {figure}: {shown}, {case_title(case)} ($t_e$ = "
        f"{run.duration:.3f} s)\ntrue peak / bound: $Q_A$ {peak_Q:.2f}, "
        f"$\\dot{{Q}}_A$ {peak_dQ:.2f}{ddQ_note}",
        fontsize=10,
    )
    _legend(fig, axes)
    fig.tight_layout(rect=(0, 0.02, 1, 0.9))
    extra = {
        "bounds": {"Q_A": lim.Q_A.tolist(), "dQ_A": lim.dQ_A.tolist(), "ddQ_A": ddQ_bound},
        "peak_ddQ_A_planned_ratio": peak_ddQ,
        "peak_Q_A_ratio": peak_Q,
        "peak_dQ_A_ratio": peak_dQ,
        "max_abs_Q_A_des": np.max(np.abs(run["Q_A_des"][after]), axis=0).tolist(),
        "max_abs_dQ_A_des": np.max(np.abs(run["dQ_A_des"][after]), axis=0).tolist(),
        "rms_Q_A_estimate_error": _rms(run["Q_A_est"] - run["Q_A_true"], after),
        "time_above_Q_A_bound_s": _time_above(run, run["Q_A_true"], lim.Q_A),
        "time_above_dQ_A_bound_s": _time_above(run, dtrue, lim.dQ_A),
    }
    return _finish(ctx, name, case, figure, fig, extra)


def _time_above(run: RunLog, x: np.ndarray, bound: np.ndarray) -> list[float]:
    dt = float(run.t[1] - run.t[0])
    return [float(v) * dt for v in np.sum(np.abs(x) > bound, axis=0)]


def stress_figure(ctx: Context, name: str, case: str, figure: int) -> dict[str, Any]:
    """Figs. 16/17: sigma_b,1..3 (eq. 34) from the IMU estimate and from the beam moments, and
    the stress at the tube corner with both bending directions together (y limits shared
    with the kind's other case)."""
    run = ctx.case_run(case)
    smax = ctx.params.tube.sigma_max
    est = sigma_b_est(run, ctx.params)
    gauge = run["sigma_b"]
    corner = sigma_b_combined(run, ctx.params)
    where = ("beam 1, out of plane", "beam 1, in plane", "beam 2, in plane")
    lims = _limits(ctx, case, lambda r: np.vstack([r["sigma_b"], sigma_b_est(r, ctx.params)]))
    clim = _limits(ctx, case, lambda r: sigma_b_combined(r, ctx.params).max(axis=1)[:, None])[0]
    fig, axes = plt.subplots(4, 1, figsize=(8, 9.5), sharex=True)
    for i, ax in enumerate(axes[:3]):
        ax.plot(
            run.t,
            gauge[:, i] * MPA,
            color="tab:orange",
            lw=0.9,
            label="from the simulated beam moment, eq. (34)",
        )
        ax.plot(run.t, est[:, i] * MPA, color="tab:blue", lw=1, label="from IMUs, eqs. (20), (34)")
        ax.set_ylabel(f"$\\sigma_{{b,{i + 1}}}$ [N/mm$^2$]")
        ax.set_title(where[i], fontsize=8, loc="left")
        lo, hi = lims[i]
        ax.set_ylim(min(lo * MPA, -1.05 * smax * MPA), max(hi * MPA, 1.05 * smax * MPA))
    for b in range(corner.shape[1]):
        axes[3].plot(
            run.t,
            corner[:, b] * MPA,
            lw=1,
            color=("tab:green", "tab:purple")[b % 2],
            label=f"corner, beam {b + 1} first hinge",
        )
    axes[3].set_ylabel("$\\sigma_{corner}$ [N/mm$^2$]")
    axes[3].set_title(
        "tube corner, both bending directions: (|M_in| + |M_out|) / W", fontsize=8, loc="left"
    )
    axes[3].set_ylim(min(0.0, clim[0] * MPA), max(clim[1] * MPA, 1.05 * smax * MPA))
    for j, ax in enumerate(axes):
        for sgn in (-1, 1):
            ax.axhline(
                sgn * smax * MPA,
                color="r",
                ls="--",
                lw=0.9,
                label=f"$\\pm\\sigma_{{max}}$ = {smax * MPA:.1f} N/mm$^2$ (eq. 35)"
                if sgn > 0 and j == 0
                else None,
            )
        _motion(ax, run, j == 0)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    after = ~run.phase("settle")
    peak_34 = float(np.max(np.abs(gauge[after])) / smax)
    peak_corner = float(np.max(corner[after]) / smax) if corner.shape[1] else float("nan")
    fig.suptitle(
        f"Fig. {figure}: bending stresses, {case_title(case)}\npeak / "
        f"$\\sigma_{{max}}$: eq. (34) {peak_34:.2f}, corner {peak_corner:.2f}",
        fontsize=10,
    )
    _legend(fig, axes, ncol=3)
    fig.tight_layout(rect=(0, 0.02, 1, 0.9))
    extra = {
        "sigma_max_N_mm2": smax * MPA,
        "max_abs_sigma_b_N_mm2": (np.max(np.abs(gauge[after]), axis=0) * MPA).tolist(),
        "max_abs_sigma_b_est_N_mm2": (np.max(np.abs(est[after]), axis=0) * MPA).tolist(),
        "max_sigma_b_combined_N_mm2": (np.max(corner[after], axis=0) * MPA).tolist(),
        "rms_est_minus_gauge_N_mm2": [v * MPA for v in _rms(est - gauge, after)],
    }
    return _finish(ctx, name, case, figure, fig, extra)

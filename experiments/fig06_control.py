"""Figure 6: control verification. PD (motor joint PD, no feed-forward) vs AC (flatness-based
feed-forward + the feedback of eq. (17) with the eq.-(20) accelerometer estimate) on the MJCF
robot, along the degree-9 line, T = 1.05 s: TCP accelerations 3a_2 against the desired ones.

Summary: ``rms_tcp_acc_error`` and ``residual_vibration`` (:mod:`flexsim.analysis.metrics`: RMS of
|a2 - a2_des| over the motion, its peak in the first 0.5 s of the hold), each ``{"pd", "ac"}``
in m/s^2; and the RMS error of the eq.-(20) estimate against the true gear spring torque per
axis.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from flexsim.analysis.metrics import residual_vibration, rms_tcp_acc_error, tcp_acc_error
from flexsim.analysis.rerun_log import write_rrd
from flexsim.experiments.common import Context, figure_canvas, figure_layout, save_figure

NAME = "fig06_control"


def run(ctx: Context) -> dict[str, Any]:
    folder = ctx.folder(NAME)
    traj = ctx.reference
    runs = {name: ctx.run("mjcf", name, traj) for name in ("pd", "ac")}
    tcp = traj.tcp if traj.tcp is not None else ctx.model.kinematics.fk(traj.q_A)[1]
    acc = np.gradient(np.gradient(tcp, traj.t, axis=0), traj.t, axis=0)
    err, resid, q_err, peak = {}, {}, {}, {}
    for name, r in runs.items():
        err[name] = rms_tcp_acc_error(r)
        resid[name] = residual_vibration(r)
        peak[name] = float(np.max(np.linalg.norm(tcp_acc_error(r), axis=1)))
        dq = (r["Q_A_est"] - r["Q_A_true"])[~r.phase("settle")]
        q_err[name] = np.sqrt(np.mean(dq**2, axis=0))
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    ref = runs["ac"]
    for i, ax in enumerate(axes):
        ax.plot(ref.t, ref["a2_des"][:, i], "k", lw=1, label="desired")
        ax.plot(runs["pd"].t, runs["pd"]["a2"][:, i], color="tab:orange", lw=1, label="PD")
        ax.plot(
            ref.t,
            ref["a2"][:, i],
            "--",
            color="tab:blue",
            lw=1,
            label="AC (flatness feed-forward + eq. 17)",
        )
        ax.set_ylabel(f"$a_{{{'xyz'[i]},2}}$ [m/s$^2$]")
        ax.grid(alpha=0.3)
    axes[0].set_title(
        f"RMS error PD {err['pd']:.3f}, AC {err['ac']:.3f} m/s$^2$; residual "
        f"vibration PD {resid['pd']:.3f}, AC {resid['ac']:.4f} m/s$^2$",
        fontsize=9,
    )
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Fig. 6: TCP accelerations, PD vs acceleration control (AC), MJCF robot")
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="upper center",
        ncol=3,
        fontsize=8,
        bbox_to_anchor=(0.5, 0.95),
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0.02, 1, 0.91))
    ctx.quick_mark(fig, planned=False)
    layout = figure_layout(fig)
    canvas = figure_canvas(fig)
    png = save_figure(fig, folder / f"{NAME}.png", pdf=True)
    rrd = write_rrd(
        folder / f"{NAME}.rrd",
        {"ac": (runs["ac"], ctx.robot), "pd": (runs["pd"], ctx.robot)},
        kinematics=ctx.model.kinematics,
        params=ctx.params,
        name=NAME,
    )
    summary = {
        "experiment": NAME,
        "trajectory": {
            "kind": "polynomial",
            "degree": 9,
            "duration_s": traj.duration,
            "peak_tcp_acceleration_m_s2": float(np.max(np.linalg.norm(acc, axis=1))),
        },
        "rms_tcp_acc_error": err,
        "residual_vibration": resid,
        "units": {"rms_tcp_acc_error": "m/s^2", "residual_vibration": "m/s^2"},
        "improvement_factor": {
            "rms_tcp_acc_error": err["pd"] / err["ac"],
            "residual_vibration": resid["pd"] / resid["ac"],
        },
        "peak_tcp_acc_error_m_s2": peak,
        "Q_A_estimate_rms_error_Nm": q_err,
        "hold_s": ref.meta["hold_s"],
        "sensor_delay_s": ref.meta["sensor_delay_s"],
        "gains": ref.meta["controller"]["gains"],
        "realtime_factor": {k: r.meta["realtime_factor"] for k, r in runs.items()},
        "layout": layout,
        "canvas": canvas,
        "files": {"png": Path(png).name, "pdf": f"{NAME}.pdf", "rrd": Path(rrd).name},
    }
    ctx.write_summary(folder, summary)
    return summary

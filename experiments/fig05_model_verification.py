"""Figure 5: model verification. TCP accelerations 3a_2 under PD control, reduced model ("sim")
vs the MJCF robot ("meas"), same trajectory (the fig.-6 degree-9 line, 1.05 s) and gains.

Summary: the normalised RMS difference per axis (:func:`flexsim.experiments.common.nrms`, over the
motion and hold phases) and the peak accelerations of both.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt

from flexsim.analysis.rerun_log import write_rrd
from flexsim.experiments.common import Context, figure_canvas, figure_layout, nrms, save_figure

NAME = "fig05_model_verification"


def run(ctx: Context) -> dict[str, Any]:
    folder = ctx.folder(NAME)
    traj = ctx.reference
    meas = ctx.run("mjcf", "pd", traj)
    sim = ctx.run("reduced", "pd", traj)
    after = ~meas.phase("settle")
    diff = nrms(meas["a2"][after], sim["a2"][after])
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(sim.t, sim["a2"][:, i], color="0.35", lw=1.2, label="sim (reduced model)")
        ax.plot(meas.t, meas["a2"][:, i], "--", color="tab:blue", lw=1, label="meas (MJCF robot)")
        ax.set_ylabel(f"$a_{{{'xyz'[i]},2}}$ [m/s$^2$]")
        ax.grid(alpha=0.3)
        ax.set_title(f"normalised RMS difference {100 * diff[i]:.1f} %", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Fig. 5: TCP accelerations under PD control, sim vs meas")
    # one legend above the panels, where it covers no curve
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="upper center",
        ncol=2,
        fontsize=8,
        bbox_to_anchor=(0.5, 0.95),
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0.02, 1, 0.92))
    ctx.quick_mark(fig, planned=False)
    layout = figure_layout(fig)
    canvas = figure_canvas(fig)
    png = save_figure(fig, folder / f"{NAME}.png", pdf=True)
    rrd = write_rrd(
        folder / f"{NAME}.rrd",
        {"meas": (meas, ctx.robot), "sim": (sim, None)},
        kinematics=ctx.model.kinematics,
        params=ctx.params,
        name=NAME,
    )
    summary = {
        "experiment": NAME,
        "trajectory": {"kind": "polynomial", "degree": 9, "duration_s": traj.duration},
        "controller": "pd",
        "nrms_a2_difference": {"x": diff[0], "y": diff[1], "z": diff[2]},
        "peak_abs_a2_m_s2": {
            "sim": abs(sim["a2"] - sim["a2"][0]).max(axis=0),
            "meas": abs(meas["a2"] - meas["a2"][0]).max(axis=0),
        },
        "realtime_factor_mjcf": meas.meta["realtime_factor"],
        "layout": layout,
        "canvas": canvas,
        "files": {"png": Path(png).name, "pdf": f"{NAME}.pdf", "rrd": Path(rrd).name},
    }
    ctx.write_summary(folder, summary)
    return summary

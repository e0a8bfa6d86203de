"""Figure 7: the straight line in space (eq. 32) with the robot at its start and end.

matplotlib 3D: the line, the link skeleton (shoulder, elbow, TCP) and axis 1 at sigma = 0 and 1 and
the IMU positions; rerun: the MJCF robot's geometry at both poses (undeformed) and the line.
Summary: end points, length, the link angles at both ends (analytic IK, elbow up) and how much
of the reach the path uses.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import mujoco
import numpy as np

from flexsim.analysis.rerun_log import write_scene_rrd
from flexsim.experiments.common import Context, figure_canvas, figure_layout, save_figure

NAME = "fig07_path"


def run(ctx: Context) -> dict[str, Any]:
    folder = ctx.folder(NAME)
    kin = ctx.model.kinematics
    sigma = np.linspace(0.0, 1.0, 201)
    pts = ctx.path.points(sigma)
    q = kin.ik(pts)
    elbow, tcp = kin.fk(q)
    dist = np.linalg.norm(tcp - kin.shoulder, axis=1)
    r_min, r_max = kin.reach
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*pts.T, "g", lw=2, label="path r($\\sigma$), eq. (32)")
    s0 = kin.shoulder
    ax.plot([s0[0]] * 2, [s0[1]] * 2, [s0[2] - 1.0, s0[2] + 0.5], "k:", lw=1, label="axis 1")
    for k, (label, style) in zip((0, -1), (("start", "b"), ("end", "m")), strict=True):
        chain = np.stack([s0, elbow[k], tcp[k]])
        ax.plot(*chain.T, f"{style}-o", lw=3, ms=4, label=f"robot at {label}")
        ax.scatter(*elbow[k], color="k", marker="s", s=25)
        ax.scatter(*tcp[k], color="k", marker="^", s=30)
        # below the start and beside the end, away from the arm and the path
        ax.text(
            *(tcp[k] + np.array([0.0, 0.0, -0.2] if k == 0 else [0.0, 0.0, 0.1])),
            f"{label} ($\\sigma$ = {abs(k)})",
            fontsize=8,
            ha="center" if k == 0 else "right",
        )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_box_aspect((1, 1, 1))
    lim = 1.6
    ax.set_xlim(-0.2, lim)
    ax.set_ylim(-lim / 2 - 0.2, lim / 2 + 0.2)
    ax.set_zlim(-1.0, 1.0)
    # a tick every 0.4 m: the default 0.2 m ones run into each other in the 3D projection
    ax.set_xticks(np.arange(0.0, lim + 1e-9, 0.4))
    ax.set_yticks(np.arange(-0.8, 0.81, 0.4))
    ax.set_zticks(np.arange(-1.0, 1.01, 0.5))
    # the legend beside the title, outside the 3D box (inside it covered the box's far edges)
    fig.legend(
        *ax.get_legend_handles_labels(),
        loc="upper center",
        ncol=4,
        fontsize=8,
        bbox_to_anchor=(0.5, 0.93),
        frameon=False,
    )
    fig.suptitle(
        "Fig. 7: straight line trajectory in space (IMUs: square elbow, triangle TCP)", fontsize=10
    )
    layout = figure_layout(fig)
    canvas = figure_canvas(fig)
    png = save_figure(fig, folder / f"{NAME}.png", pdf=True)
    robot = ctx.robot
    data = mujoco.MjData(robot.model)
    poses = {}
    for label, qk in (("start", q[0]), ("end", q[-1])):
        robot.set_pose(data, qk)
        poses[label] = data.qpos.copy()
    rrd = write_scene_rrd(folder / f"{NAME}.rrd", robot, poses, pts, name=NAME)
    summary = {
        "experiment": NAME,
        "figure": 7,
        "start_m": pts[0].tolist(),
        "end_m": pts[-1].tolist(),
        "length_m": float(np.linalg.norm(pts[-1] - pts[0])),
        "q_A_start_rad": q[0].tolist(),
        "q_A_end_rad": q[-1].tolist(),
        "shoulder_distance_m": {"min": float(dist.min()), "max": float(dist.max())},
        "reach_m": {"min": r_min, "max": r_max},
        "layout": layout,
        "canvas": canvas,
        "files": {"png": Path(png).name, "pdf": f"{NAME}.pdf", "rrd": Path(rrd).name},
    }
    ctx.write_summary(folder, summary)
    return summary

"""Figure 14, mode-aware: Q_A and dQ_A (desired, estimated, true), PCTOM with the paper's
bounds, a d2Q_A bound and an input shaper planned in (:mod:`flexsim.mode_aware`).

The planned trajectory run with AC on the MJCF robot; see :mod:`flexsim.experiments.case_figures`.
"""

from __future__ import annotations

from typing import Any

from flexsim.experiments.case_figures import torque_figure
from flexsim.experiments.common import Context

NAME = "fig14ma_pctom_torque_mode_aware"
CASE = "pctom_mode_aware"


def run(ctx: Context) -> dict[str, Any]:
    return torque_figure(ctx, NAME, CASE, figure="14 (mode-aware)")

"""Figure 10, mode-aware: accelerations at the third joint (2a1) and at the TCP (3a2) against
the desired ones, PCTOM with the paper's bounds, a d2Q_A bound and an input shaper planned in
(:mod:`flexsim.mode_aware`).

The planned trajectory run with AC on the MJCF robot; see :mod:`flexsim.experiments.case_figures`.
"""

from __future__ import annotations

from typing import Any

from flexsim.experiments.case_figures import acceleration_figure
from flexsim.experiments.common import Context

NAME = "fig10ma_pctom_acc_mode_aware"
CASE = "pctom_mode_aware"


def run(ctx: Context) -> dict[str, Any]:
    return acceleration_figure(ctx, NAME, CASE, figure="10 (mode-aware)")

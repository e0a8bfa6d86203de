"""Post-hoc input shaping of a solved plan: the practitioner's baseline.

A plan is shaped after it was made (:mod:`flexsim.motion.shaping`): a PCTOM plan in its path
parameter (sigma(t) shaped, so the TCP stays on the path), a PTPTOM plan in its link angles. Nothing
re-checks the bounds during shaping; :func:`shape_plan` reports by how much the shaped trajectory
exceeds each of them (the reason :func:`flexsim.planners.stages.solve_shaped` plans the shaped
trajectory instead).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from flexsim.model.reduced import ReducedModel
from flexsim.motion.shaping import ShapedChain, Shaper
from flexsim.motion.trajectory import Trajectory, sample_trajectory
from flexsim.planners.bounds import dense_check, plan_limits
from flexsim.planners.results import PlanResult

__all__ = ["ShapedPlanSource", "shape_plan"]


class ShapedPlanSource:
    """A solved plan's chain shaped, as a :class:`~flexsim.motion.trajectory.FlatOutputSource`."""

    def __init__(self, result: PlanResult, shaper: Shaper) -> None:
        self.result = result
        self.shaper = shaper
        self.chain = ShapedChain(result.spline.derivatives, result.spline.T, shaper)

    @property
    def duration(self) -> float:
        return self.chain.duration

    def flat_output(self, t: np.ndarray) -> np.ndarray:
        return self.result.problem.z_numeric(self.chain.derivatives(t))

    def describe(self) -> dict[str, Any]:
        return {
            **self.result.trajectory.meta,
            "t_e": self.duration,
            "posthoc_shaper": self.shaper.describe(),
        }


def shape_plan(
    model: ReducedModel,
    result: PlanResult,
    shaper: Shaper,
    *,
    names: Sequence[str] = ("Q_M_motor", "dq_M", "d3q_A", "Q_A", "dQ_A"),
    dt: float | None = None,
) -> Trajectory:
    """The plan ``result`` shaped after planning, sampled every ``dt`` (default the 400 us
    cycle); ``meta["posthoc_violations_pct"]``: its worst excess over each bound in ``names``
    (the paper's, elastic ones included), % of the bound."""
    source = ShapedPlanSource(result, shaper)
    traj = sample_trajectory(model, source, dt=dt)
    viol = dense_check(model, traj.z, names, plan_limits(model, result.options))
    sigma = None
    if result.kind == "pctom":  # the shaped path parameter and its derivatives 1..3
        sigma = source.chain.derivatives(traj.t)[:4, :, 0].T
    return dataclasses.replace(
        traj, sigma=sigma, meta={**traj.meta, "posthoc_violations_pct": viol}
    )

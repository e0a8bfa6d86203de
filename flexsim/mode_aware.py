"""The mode-aware elastic plans: the paper's bounds, plus what the vibration the reduced model does
not know asks for.

On the MJCF robot the paper's elastic plans leave a residual vibration that is mostly the
lightly damped closed-loop modes of the motion's end pose (the second out-of-plane mode: beam 2
bending against beam 1's bending and torsion, 6-14 Hz over the workspace, damping ratios
0.02-0.2 with AC, ``flexsim modes``), excited by plans that switch dQ_A between 0 and its bound
within a few milliseconds. A mode-aware plan keeps every bound of the paper and adds, by rule
(:class:`ModeAwareRule`), from the modal analysis at the end pose:

* a bound on d2Q_A/dt2 (``ddQ_A``): dQ_A may go from 0 to its bound only over
  ``ramp_periods`` periods of the lowest lightly damped mode, ddQ_A = dQ_A,max f_1 /
  ramp_periods. A ramp of duration tau in dQ_A is a step filtered by a boxcar of length tau,
  whose spectrum |sinc(f tau)| is zero at f = 1 / tau and falls as 1 / (pi f tau) above: at
  one period the ramp puts a zero on the mode and damps everything above it (the real gear's
  ringing near 100 Hz included);
* an input shaper planned into the problem (:func:`flexsim.planners.stages.solve_shaped`) at
  the end pose's lightly damped modes, robust over the frequency uncertainty the user states
  (``band``: the SI shaper over f (1 -+ band), :mod:`flexsim.motion.shaping`): every bound holds on
  the shaped trajectory the robot receives.

:data:`DEFAULT_BAND` is the end-pose mode's frequency spread over the ranges of the
known-payload mismatch spec (:func:`frequency_band`, measured by
``python benchmarks/mode_band.py``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexsim.analysis.metrics import RESIDUAL_BAND_EDGE
from flexsim.controllers.laws import make_controller
from flexsim.infra.errors import InputError
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import RobotParams
from flexsim.model.reduced import ReducedModel
from flexsim.model.sampling import Perturbation, apply_sample
from flexsim.motion.shaping import Shaper, make_shaper
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.modes import Mode, closed_loop_modes

__all__ = [
    "DEFAULT_BAND",
    "LIGHT_DAMPING",
    "MODE_AWARE_CASES",
    "PROBLEMS",
    "RAMP_PERIODS",
    "ModeAwareRule",
    "end_pose_modes",
    "frequency_band",
    "mode_aware_options",
    "mode_shaper",
]

#: the mode-aware cases of ``flexsim reproduce``, beside the paper's four
MODE_AWARE_CASES = ("pctom_mode_aware", "ptptom_mode_aware")
#: closed-loop modes below this damping ratio are the ones a shaper must not excite
LIGHT_DAMPING = 0.2


#: the problems a mode-aware plan exists for
PROBLEMS = ("pctom", "ptptom")
#: the frequency uncertainty of the end-pose modes the shaper covers by default (fraction):
#: the end-pose mode moves by 3.8-5.1 % (wall thickness 3.5-3.8 % of it) over the ranges of
#: models/mismatch_known_payload.toml at the paper's end pose and six workspace end poses
#: (``python benchmarks/mode_band.py``, 2026-12-18)
DEFAULT_BAND = 0.05
#: dQ_A's ramp from 0 to its bound, in periods of the lowest lightly damped end-pose mode
RAMP_PERIODS = 1.0
#: the tube corners' stress bound of eq. (34') a mode-aware plan keeps, a fraction of sigma_max
CORNER_FRACTION = 1.0


@dataclass(frozen=True)
class ModeAwareRule:
    """How a mode-aware plan's d2Q_A bound and shaper follow from the end-pose modes."""

    band: float = DEFAULT_BAND  # frequency uncertainty of the modes (fraction), SI shaper
    ramp_periods: float = RAMP_PERIODS  # dQ_A ramps over this many periods of f_1
    #: the corner stress bound (eq. 34', a fraction of sigma_max); None: none
    corner: float | None = CORNER_FRACTION

    def __post_init__(self) -> None:
        if self.corner is not None and not (
            isinstance(self.corner, float | int) and 0 < self.corner < math.inf
        ):
            raise InputError(
                f"the corner bound must be a positive fraction of sigma_max or "
                f"None, got {self.corner!r}"
            )
        if not (isinstance(self.band, float | int) and 0 < self.band < 1):
            raise InputError(f"the shaper band must be a fraction in (0, 1), got {self.band!r}")
        if not (isinstance(self.ramp_periods, float | int) and 0 < self.ramp_periods <= 10):
            raise InputError(f"ramp_periods must be in (0, 10], got {self.ramp_periods!r}")

    def settings(
        self,
        model: ReducedModel,
        dQ_A_bound: np.ndarray,
        *,
        modes: Sequence[tuple[float, float]] | None = None,
    ) -> tuple[np.ndarray, Shaper]:
        """(ddQ_A bound per axis [N m/s^2], shaper) at the model's end-pose modes, or at
        ``modes`` ((frequency [Hz], damping ratio) each) where given."""
        if modes is None:
            modes = [(m.frequency_hz, m.damping_ratio) for m in end_pose_modes(model)]
        if not modes:
            raise InputError(
                "the closed loop has no lightly damped mode at the end pose: no "
                "frequency to shape; give one with --shaper-freq"
            )
        f1 = min(f for f, _ in modes)
        ddQ = np.asarray(dQ_A_bound, dtype=float) * f1 / self.ramp_periods
        shaper = make_shaper("si", [f for f, _ in modes], [z for _, z in modes], band=self.band)
        return ddQ, shaper


def end_pose_modes(model: ReducedModel, *, controller: str = "ac") -> list[Mode]:
    """The lightly damped (zeta < :data:`LIGHT_DAMPING`) oscillating closed-loop modes of the
    MJCF robot at the end of the configured path (where both problems stop), with the
    ``controller`` law of ``model`` and the parameter file's sensor delay. Where none is that
    lightly damped (a few poses of the workspace), the least damped one above
    :data:`~flexsim.analysis.metrics.RESIDUAL_BAND_EDGE` (the arm's first pair, which the motor and
    torque loops damp well, is below it): what rings longest after the stop."""

    def build() -> tuple[Mode, ...]:
        p = model.params
        robot = build_robot(p, MjcfOptions(timestep=float(p.sensors.control_cycle)))
        q = model.kinematics.ik(p.path.end)
        modes = closed_loop_modes(robot, make_controller(controller, model), q)
        light = tuple(m for m in modes if m.damping_ratio < LIGHT_DAMPING)
        fast = [m for m in modes if m.frequency_hz > RESIDUAL_BAND_EDGE]
        if light or not fast:
            return light
        return (min(fast, key=lambda m: m.damping_ratio),)

    return list(model.derived(("end_pose_modes", controller), build))


def mode_shaper(model: ReducedModel, kind: str) -> Shaper:
    """The ``kind`` shaper at the end pose's lightly damped closed-loop modes."""
    modes = end_pose_modes(model)
    if not modes:
        raise InputError(
            "the closed loop has no lightly damped mode at the end pose: no "
            "frequency to shape; give one with --shaper-freq"
        )
    return make_shaper(kind, [m.frequency_hz for m in modes], [m.damping_ratio for m in modes])


def mode_aware_options(
    model: ReducedModel,
    kind: str,
    base: PlannerOptions | None = None,
    rule: ModeAwareRule | None = None,
    *,
    modes: Sequence[tuple[float, float]] | None = None,
) -> PlannerOptions:
    """``base`` (default options) with the elastic bounds, and the d2Q_A bound and shaper of
    ``rule`` at the end-pose modes (or ``modes``, :meth:`ModeAwareRule.settings`), for problem
    ``kind`` ("pctom" or "ptptom"; the rule is the same for both), and the rule's corner bound
    (``sigma_corner``, at ``base``'s wall tolerance). A d2Q_A or corner bound in
    ``base.limits`` is kept."""
    if kind not in PROBLEMS:
        raise InputError(f"unknown problem {kind!r}; valid: {', '.join(PROBLEMS)}")
    base = base or PlannerOptions()
    rule = rule or ModeAwareRule()
    dQ = np.asarray(base.limits.get("dQ_A", model.params.limits.dQ_A), dtype=float)
    ddQ, shaper = rule.settings(model, dQ, modes=modes)
    limits: dict[str, Any] = {"ddQ_A": ddQ.tolist(), **base.limits}
    if rule.corner is not None and not {"sigma_corner", "M_corner"} & set(base.limits):
        limits["sigma_corner"] = rule.corner
    given = {k: list(v) for k, v in base.limits.items()}
    origin = {
        "mode_aware": {
            "band": rule.band,
            "ramp_periods": rule.ramp_periods,
            "corner": rule.corner,
            "wall_tolerance": base.wall_tolerance,
            "N": base.N,
            "limits": given,
        }
    }
    return dataclasses.replace(
        base, elastic_limits=True, limits=limits, shaper=shaper, origin={**base.origin, **origin}
    )


def frequency_band(
    model: ReducedModel,
    spec: Sequence[Perturbation],
    q_A: np.ndarray,
    *,
    controller: str = "ac",
) -> dict[str, Any]:
    """How far the lightly damped closed-loop modes at the pose q_A move over a mismatch
    spec's ranges: for each parameter at its low and high end (the others nominal), the
    largest relative shift of any of the nominal robot's lightly damped modes (matched to the
    perturbed robot's nearest); ``band`` is their sum (the ranges' corners, to first order).
    The controller is the nominal one throughout, as in the mismatch study."""
    p = model.params
    law = make_controller(controller, model)

    def light(params: RobotParams, delay: float | None) -> list[Mode]:
        robot = build_robot(params, MjcfOptions(timestep=float(p.sensors.control_cycle)))
        modes = closed_loop_modes(robot, law, q_A, sensor_delay=delay)
        return [m for m in modes if m.damping_ratio < LIGHT_DAMPING]

    nominal = light(p, None)
    if not nominal:
        raise InputError(f"no lightly damped closed-loop mode at q_A = {np.round(q_A, 4).tolist()}")
    shifts: dict[str, float] = {}
    for par in spec:
        worst = 0.0
        for end in (par.low, par.high):
            perturbed, sim = apply_sample(p, [par], {par.name: end})
            modes = light(perturbed, sim.get("sim.sensor_delay"))
            if not modes:
                continue
            for m in nominal:
                near = min(modes, key=lambda o: abs(o.frequency_hz - m.frequency_hz))
                worst = max(worst, abs(near.frequency_hz / m.frequency_hz - 1.0))
        shifts[par.name] = worst
    return {
        "modes_hz": [m.frequency_hz for m in nominal],
        "shifts": shifts,
        "band": float(sum(shifts.values())),
    }

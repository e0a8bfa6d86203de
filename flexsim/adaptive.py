"""The adaptive run: weigh the payload in the settle phase, re-time the plan, re-arm the controller.

:class:`PayloadAdapter` is the :class:`flexsim.sim.handover.Adapter` of ``flexsim simulate
--adaptive`` and ``flexsim mismatch --adaptive``. Called by :func:`flexsim.sim.simulation.simulate`
``window`` seconds into the settle phase, it

1. identifies the payload (mass, and its offset along the tip axis where identifiable) from
   the motor angles, speeds and commands the controller has (:mod:`flexsim.controllers.payload`);
2. plans the motion again for the identified model, every bound it was planned with holding,
   the elastic ones with a margin that grows with the payload change: from the motion's plans
   at payloads around it, planned before the run (:mod:`flexsim.planners.family`; a
   warm-started re-solve takes seconds, see docs/adaptive.md), else by re-timing the nominal
   plan (:mod:`flexsim.planners.rescale`); a mode-aware plan, whose shaper re-timing would
   detune, is made by the rule it was made with (its meta's ``origin``), shaped at the
   identified model's end-pose modes, from the motion's mode-aware plans at payloads around
   it (:mod:`flexsim.mode_aware_family`), else solved in full (:func:`replan_mode_aware`),
   re-timed only if both fail;
3. re-arms the controller: the identified model's feed-forward (eqs. 15-16), its lumped masses
   for eq. (20) and its gains (the compiled step takes them as inputs: nothing is compiled).

Every step runs on the payload-parametric compiled code of the nominal model
(:meth:`flexsim.model.reduced.ReducedModel.with_payload`). An unidentifiable payload gives no
controller: nothing is known to be wrong with the nominal one, which runs its plan, and the
record says why (``fell_back``). A payload identified but with no plan safe for it (beyond the
robot's rating, no feasible re-plan or re-timing) never starts the nominal plan, whose bounds
are known not to hold: the arm is held at the start by the controller re-armed for the
identified payload, the motion is not started (``held``, and why).

The adaptation's time is modelled, not measured (``AdaptOptions.latency``, default the budget):
the new references take effect that long after the call whatever the machine, so the same
inputs give the same run anywhere. The measured compute time is recorded beside it, and a run
whose compute time exceeds the latency says so (``late_s``): a real robot would wait that much
longer at rest before the motion, which changes nothing of the motion itself.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.controllers.estimator import fit_lumped_masses
from flexsim.controllers.gains import design_gains
from flexsim.controllers.laws import ControlLaw
from flexsim.controllers.payload import IdentificationError, identify_payload
from flexsim.infra.errors import InputError
from flexsim.mode_aware_family import ModeAwareFamily, check_rule, mode_aware_family, rule_options
from flexsim.model.reduced import ReducedModel
from flexsim.motion.trajectory import Trajectory, trajectory_from_samples
from flexsim.planners.family import FAMILY_STEP, PlanFamily, motion_family
from flexsim.planners.plan_meta import PlanMeta
from flexsim.planners.problem import InfeasibleProblemError, PlanningError
from flexsim.planners.rescale import Retimed, check_retimable, retime
from flexsim.sim.handover import Adaptation, AdaptationRecord

__all__ = [
    "ADAPTIVE_SETTLE",
    "AdaptOptions",
    "PayloadAdapter",
    "check_replannable",
    "replan_mode_aware",
]

#: the settle phase of an adaptive run [s]: the default options' window, budget and blend, and
#: 0.1 s for the arm to come to rest on the new references before the motion
ADAPTIVE_SETTLE = 0.6

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AdaptOptions:
    """Times in s. With the adaptive runs' 0.6 s settle phase (:data:`ADAPTIVE_SETTLE`):
    identify on [-0.6, -0.5) s, compute for up to 0.25 s, blend in over [-0.25, -0.1) s,
    0.1 s for the arm to settle before the motion starts at 0."""

    window: float = 0.1  # of the settle phase the identification uses, from its start
    budget: float = 0.25  # the time the adaptation may take (identify, replan, re-arm)
    #: the modelled time from the call to the new references (default: the budget)
    latency: float | None = None
    blend: float = 0.15  # from the nominal references and parameters to the new ones
    max_stretch: float = 4.0  # the longest re-timed plan, x the nominal duration
    identify_offset: bool = True  # try the centre-of-mass offset too (else the file's)
    #: the elastic bounds are tightened for the re-timed plan by this fraction per kg of payload
    #: change, up to ``elastic_margin_max``: the identified model is an effective one, and
    #: without a margin the true |Q_A| of re-timed plans overshoots their bound by about 1 % per
    #: kg on the mismatch study's robots (docs/adaptive.md); dropped where the payload leaves no
    #: room for it
    elastic_margin_per_kg: float = 0.03
    elastic_margin_max: float = 0.1
    #: the payload spacing of the plans planned before the run that the re-plan starts from
    #: [kg] (:mod:`flexsim.planners.family`); None: re-time the nominal plan instead
    family_step: float | None = FAMILY_STEP

    def __post_init__(self) -> None:
        for k in ("window", "budget", "blend"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"adaptation {k} must be a finite time > 0 s, got {v}")
        if self.latency is not None and not (math.isfinite(self.latency) and self.latency > 0):
            raise InputError(f"adaptation latency must be a finite time > 0 s, got {self.latency}")
        if not (math.isfinite(self.max_stretch) and self.max_stretch >= 1):
            raise InputError(f"max_stretch must be >= 1, got {self.max_stretch}")
        if self.family_step is not None and not (
            math.isfinite(self.family_step) and self.family_step > 0
        ):
            raise InputError(
                f"adaptation family_step must be a finite mass > 0 kg or None, got "
                f"{self.family_step}"
            )
        if not (self.elastic_margin_per_kg >= 0 and 0 <= self.elastic_margin_max < 0.5):
            raise InputError(
                f"elastic margins must be >= 0 and < 0.5, got "
                f"{self.elastic_margin_per_kg} /kg, {self.elastic_margin_max}"
            )

    @property
    def modelled_latency(self) -> float:
        """When the new references take effect, after the call [s]."""
        return self.budget if self.latency is None else self.latency

    @property
    def settle_needed(self) -> float:
        """The shortest settle phase these options fit in [s]."""
        return self.window + self.modelled_latency + self.blend + 0.004


class PayloadAdapter:
    """Identify, plan again, re-arm (module doc) for ``law`` running ``trajectory``."""

    def __init__(
        self,
        law: ControlLaw,
        trajectory: Trajectory,
        options: AdaptOptions | None = None,
        *,
        family: PlanFamily | ModeAwareFamily | None = None,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        """``family``: the motion's plans over the payload range (default: planned here, from
        the plan cache where it has them, every ``options.family_step`` kg; mode-aware ones
        for a mode-aware plan; a plan the family cannot re-plan, or ``family_step`` None, gives
        none: the nominal plan is re-timed, a mode-aware one planned again in full)."""
        self.law = law
        self.trajectory = trajectory
        self.options = options or AdaptOptions()
        # what the call evaluates is built here (the plan family, the static torques' library,
        # the path's chain rule), so the call in the settle phase builds no more than the
        # identification's small regressors
        self.replans = bool(trajectory.meta.get("shaper"))
        self.family = family
        #: why there is no family (None: there is one, or the plan is planned again by its rule)
        self.no_family: str | None = None
        if self.replans:
            check_replannable(trajectory)
        else:
            check_retimable(trajectory)
        step = self.options.family_step
        if family is None and step is None:
            self.no_family = "no plan family asked for (family_step None)"
        elif family is None and step is not None:
            make = mode_aware_family if self.replans else motion_family
            try:
                self.family = make(law.model, trajectory, step=step, progress=progress)
            except ValueError as e:
                self.no_family = str(e)
        law.model.static_torque(trajectory.q_A[:1])
        if trajectory.chain is not None:
            trajectory.chain.flat_output(trajectory.t[:1], law.model.kinematics)

    @property
    def window(self) -> float:
        return self.options.window

    @property
    def budget(self) -> float:
        return self.options.budget

    @property
    def latency(self) -> float:
        return self.options.modelled_latency

    @property
    def max_stretch(self) -> float:
        return self.options.max_stretch

    @property
    def blend(self) -> float:
        return self.options.blend

    def __call__(
        self, q_M: FloatArray, dq_M: FloatArray, u_motor: FloatArray, cycle: float
    ) -> Adaptation:
        nominal = self.law.model
        t0 = time.perf_counter()
        if self.replans and self.family is not None:
            how = (
                "planned again by its mode-aware rule from the mode-aware plan family "
                "(flexsim.mode_aware_family)"
            )
        elif self.replans:
            how = "planned again by its mode-aware rule (flexsim.mode_aware)"
        elif self.family is not None:
            how = "planned again from the plan family (flexsim.planners.family)"
        else:
            how = "re-timed plan (flexsim.planners.rescale)"
        record: dict[str, Any] = {"replan": how}
        if self.no_family is not None:
            record["no_family"] = self.no_family
        try:
            tol = 0.01 if self.options.identify_offset else 0.0
            est = identify_payload(nominal, q_M, dq_M, u_motor, cycle, com_tolerance=tol)
        except IdentificationError as e:
            record.update(
                identify_s=time.perf_counter() - t0,
                reason=str(e),
                held=False,
                payload_identified_kg=None,
                payload_sigma_kg=None,
            )
            return Adaptation(None, None, AdaptationRecord.from_dict(record))
        t1 = time.perf_counter()
        record.update(est.as_dict(), identify_s=t1 - t0)
        rated = float(nominal.params.payload_max_mass)
        model = nominal.with_payload(min(est.mass, rated), est.com_offset)
        if est.mass > rated + 3 * est.mass_sigma:
            record["reason"] = (
                f"identified payload {est.mass:.3f} +- {est.mass_sigma:.3f} kg "
                f"is beyond the robot's rated {rated:g} kg"
            )
            record["replan_s"] = 0.0
            return self._hold(model, est.mass, record, t1)
        plan: Retimed | None = None
        # the margin is kept where the payload leaves room for it, else dropped (a heavy payload
        # whose static torque is near the elastic bound)
        o = self.options
        change = abs(min(est.mass, rated) - float(nominal.params.payload_mass))
        wanted = min(o.elastic_margin_max, o.elastic_margin_per_kg * change)
        new: Trajectory | None = None
        if self.family is not None:
            plan = self._from_family(model, wanted, record)
        if self.replans and plan is None:
            if self.family is not None:
                record["replan"] = "planned again by its mode-aware rule (the family gave none)"
            for margin in dict.fromkeys((wanted, 0.0)):
                try:
                    new = replan_mode_aware(model, self.trajectory, elastic_margin=margin)
                    record.update(elastic_margin=margin, t_e_replanned=new.duration)
                    break
                except (InfeasibleProblemError, PlanningError, ValueError) as e:
                    record["reason"] = f"re-plan failed: {e}"
        for margin in dict.fromkeys((wanted, 0.0)) if new is None and plan is None else ():
            try:
                plan = retime(
                    model,
                    self.trajectory,
                    max_stretch=o.max_stretch,
                    elastic_margin=margin,
                    allow_shaped=self.replans,
                )
                record["elastic_margin"] = margin
                if self.replans:  # the safe fallback: the shaper detuned by the stretch
                    record["replan"] = "re-timed plan (the mode-aware re-plan failed)"
                elif self.family is not None:
                    record["replan"] = "re-timed plan (the plan family gave none)"
                break
            except InfeasibleProblemError as e:
                record["reason"] = str(e)
            except ValueError as e:
                record["reason"] = str(e)
                break
        if plan is None and new is None:
            record["replan_s"] = time.perf_counter() - t1
            return self._hold(model, est.mass, record, time.perf_counter())
        record.pop("reason", None)
        t2 = time.perf_counter()
        record["replan_s"] = t2 - t1
        if plan is not None:
            new = plan.trajectory
            record.update(
                stretch=new.duration / self.trajectory.duration,
                retime_stretch=plan.stretch,
                bounds_lifted=plan.lifted,
                worst_bound_pct=plan.worst_pct,
            )
        else:
            assert new is not None
            record["stretch"] = new.duration / self.trajectory.duration
        law = self._rearmed(model, est.mass)
        record.update(held=False, rearm_s=time.perf_counter() - t2)
        return Adaptation(law, new, AdaptationRecord.from_dict(record))

    def _rearmed(self, model: ReducedModel, mass: float) -> ControlLaw:
        """The nominal controller re-armed for ``model``: its feed-forward, lumped masses and
        gains (the compiled step takes them as inputs)."""
        base = self.law
        gains = design_gains(model)
        if base.name == "pd":
            gains = gains.without_torque_feedback()
        return ControlLaw(
            name=base.name,
            model=model,
            gains=gains,
            masses=fit_lumped_masses(model),
            dQ_filter=base.dQ_filter,
            gravity_compensation=base.gravity_compensation,
            torque_reference=base.torque_reference,
            elbow_cutoff_hz=base.elbow_cutoff_hz,
            info={**base.info, "adapted_payload_kg": mass},
        )

    def _hold(
        self, model: ReducedModel, mass: float, record: dict[str, Any], t2: float
    ) -> Adaptation:
        """No plan is safe for the identified payload: hold the start, re-armed for it, for the
        nominal plan's duration; the motion is not started (``held``, ``reason``)."""
        q0 = self.trajectory.q_A[0]
        n = len(self.trajectory.t)
        z = np.zeros((5, n, 3))
        z[0] = q0
        meta = {"kind": "hold", "held_for": record.get("reason")}
        hold = trajectory_from_samples(model, self.trajectory.t - self.trajectory.t[0], z, meta)
        law = self._rearmed(model, mass)
        record.update(held=True, stretch=1.0, rearm_s=time.perf_counter() - t2)
        return Adaptation(law, hold, AdaptationRecord.from_dict(record))

    def _from_family(
        self, model: ReducedModel, wanted: float, record: dict[str, Any]
    ) -> Retimed | None:
        """The plan from the family for ``model`` with the elastic margin ``wanted`` (else
        none); None, with the reason recorded, where no re-timing of it meets the bounds."""
        assert self.family is not None
        for margin in dict.fromkeys((wanted, 0.0)):
            try:
                longest = self.options.max_stretch * self.trajectory.duration
                plan = self.family.plan_for(model, max_duration=longest, elastic_margin=margin)
            except InfeasibleProblemError as e:
                record["reason"] = f"plan family: {e}"
                continue
            record.update(
                elastic_margin=margin, family_payloads_kg=plan.trajectory.meta["family"]["payloads"]
            )
            return plan
        return None


def check_replannable(trajectory: Trajectory) -> None:
    """Raise ValueError unless ``trajectory`` is a mode-aware plan :func:`replan_mode_aware`
    can plan again (:func:`flexsim.mode_aware_family.check_rule`)."""
    check_rule(trajectory)


def replan_mode_aware(
    model: ReducedModel, trajectory: Trajectory, *, elastic_margin: float = 0.0
) -> Trajectory:
    """The mode-aware plan of ``trajectory``'s motion solved again on ``model`` (an identified
    one) by its rule (:func:`flexsim.mode_aware_family.rule_options`).

    Raises:
        ValueError: a trajectory without its rule (:func:`check_replannable`).
        PlanningError, InfeasibleProblemError: the planner's."""
    from flexsim.motion.path import Path
    from flexsim.planners.pctom import plan_pctom
    from flexsim.planners.ptptom import plan_ptptom

    here, opts, line = rule_options(model, trajectory, elastic_margin=elastic_margin)
    if PlanMeta.of(trajectory).kind == "pctom":
        return plan_pctom(here, Path.line(line[0], line[1], here.kinematics), opts).trajectory
    q0, q1 = trajectory.q_A[0], trajectory.q_A[-1]
    return plan_ptptom(here, opts, start_q=q0, end_q=q1).trajectory

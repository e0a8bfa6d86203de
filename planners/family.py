"""A motion's plans over the payload range, and the plan for any payload between them.

The adaptive run needs the time-optimal plan (eq. 29 or 31, every bound) for a payload known
only in the settle phase, 0.25 s before the motion; a warm-started IPOPT re-solve takes
0.5-15 s (docs/adaptive.md). So the motion is planned beforehand at payloads m_0 < ... < m_n
(:func:`motion_family`, each plan cached like any other), and the plan for an identified
payload m is made from the two around it (:meth:`PlanFamily.plan_for`):

* In normalised time tau = t / t_e the transcription's dynamics and rest conditions are linear
  and do not depend on t_e (:mod:`flexsim.planners.transcription`): the normalised chain
  (s_j = x^(j) t_e^j at the nodes, v = x'''' t_e^4 on the intervals) of any affine combination
  of two plans of the same motion and grid is again a chain of that motion, at rest at both
  ends, with dsigma >= 0 where both have it. The combination is taken linear in the payload,
  t_e with it.
* Its path constraints hold only approximately, so it is then re-timed on the identified model
  (:func:`flexsim.planners.rescale.retime`): the smallest stretch whose worst excess over every
  bound is no more than the two plans' own. The result is feasible exactly as a re-timed plan
  is; how close it is to the optimum depends on the spacing (benchmarks/bench_adaptive.py
  measures it against a plan solved with the payload known).

Shaped (mode-aware) plans are not interpolated: their shaper delays are whole intervals of a
grid each plan chooses, so two plans' chains do not share one grid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.model.reduced import ReducedModel
from flexsim.motion.chain import ChainSpline, PlanChain
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.cases import Case, cached_plan
from flexsim.planners.plan_meta import PlanMeta
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.rescale import Retimed, chain_trajectory, check_retimable, retime

__all__ = ["FAMILY_STEP", "PlanFamily", "check_family_motion", "motion_family", "neighbours"]

FloatArray = NDArray[np.float64]

#: the payload spacing of a family [kg]: at 0.5 kg the interpolated, re-timed plans of the
#: paper's elastic cases were within 0.5 % of the plan solved with the payload known, at 1 kg
#: within 2.7 % (docs/adaptive.md)
FAMILY_STEP = 0.5


@dataclass(frozen=True)
class PlanFamily:
    """Plans of one motion, grid and bounds at the payloads ``payloads`` (increasing, kg)."""

    payloads: FloatArray
    plans: tuple[Trajectory, ...]

    def __post_init__(self) -> None:
        m = np.asarray(self.payloads, dtype=float)
        if m.ndim != 1 or m.size != len(self.plans) or m.size < 1 or np.any(np.diff(m) <= 0):
            raise InputError(
                f"a plan family needs increasing payloads, one plan each; got "
                f"{m.tolist()} and {len(self.plans)} plans"
            )
        shapes = {
            (p.chain.variable, p.chain.spline.u.shape) if p.chain else None for p in self.plans
        }
        if None in shapes or len(shapes) != 1:
            raise InputError(
                "a plan family's plans must all keep their chain, of one variable and grid"
            )

    def neighbours(self, mass: float) -> tuple[int, int, float]:
        """(i, j, a): the plans around ``mass`` and the weight of j (clamped to the range)."""
        return neighbours(self.payloads, mass)

    def chain_for(self, mass: float) -> PlanChain:
        """The chain between the two plans around ``mass``, linear in the payload, in
        normalised time (module doc)."""
        i, j, a = self.neighbours(mass)
        parts = [_normalised(self.plans[k].chain) for k in (i, j)]  # type: ignore[arg-type]
        T = (1 - a) * parts[0][0] + a * parts[1][0]
        nodes = (1 - a) * parts[0][1] + a * parts[1][1]
        u = (1 - a) * parts[0][2] + a * parts[1][2]
        base = self.plans[i].chain
        assert base is not None
        spline = ChainSpline(T, nodes / _powers(T)[None, :, None], u / T**4)
        return PlanChain(spline, base.variable, base.line, 0.0, base._paths)

    def own_excess_pct(self, mass: float) -> dict[str, float]:
        """The excess over each bound [%] of the two plans around ``mass`` on their own models
        (the larger of their dense-sample checks, >= 0): what the plan for ``mass`` may have."""
        i, j, _ = self.neighbours(mass)
        pcts = [PlanMeta.of(self.plans[k]).violations_pct or {} for k in (i, j)]
        return {n: max(0.0, *(p[n] for p in pcts)) for n in pcts[0]}

    def plan_for(
        self,
        model: ReducedModel,
        *,
        max_duration: float | None = None,
        elastic_margin: float = 0.0,
    ) -> Retimed:
        """The plan for ``model`` (an identified payload): the chain between the two plans
        around its payload, re-timed so every bound they were planned with holds on ``model``
        (``elastic_margin``: the elastic bounds tightened by that fraction) within
        ``max_duration`` [s] (default: 4x the chain's).

        Raises:
            InfeasibleProblemError: no re-timing meets the bounds (:func:`retime`)."""
        mass = float(model.params.payload_mass)
        i, j, a = self.neighbours(mass)
        meta = {
            **self.plans[i].meta,
            "family": {"payloads": [float(self.payloads[i]), float(self.payloads[j])], "weight": a},
        }
        chain = self.chain_for(mass)
        stretch = 4.0 if max_duration is None else max(1.0, max_duration / chain.spline.T)
        traj = chain_trajectory(model, chain, meta)
        return retime(
            model,
            traj,
            max_stretch=stretch,
            elastic_margin=elastic_margin,
            allowed_pct=self.own_excess_pct(mass),
        )


def neighbours(payloads: FloatArray, mass: float) -> tuple[int, int, float]:
    """(i, j, a): the members of increasing ``payloads`` around ``mass`` and the weight of j
    (a family's plan for ``mass`` is (1 - a) of plan i and a of plan j; clamped to the range)."""
    m = payloads
    if m.size == 1 or mass <= m[0]:
        return 0, 0, 0.0
    if mass >= m[-1]:
        return m.size - 1, m.size - 1, 0.0
    j = int(np.searchsorted(m, mass, side="right"))
    a = (mass - m[j - 1]) / (m[j] - m[j - 1])
    return (j - 1, j, float(a)) if a > 0 else (j - 1, j - 1, 0.0)


def _powers(T: float) -> FloatArray:
    return np.asarray(T ** np.arange(4.0))


def _normalised(chain: PlanChain) -> tuple[float, FloatArray, FloatArray]:
    s = chain.spline
    return float(s.T), s.nodes * _powers(s.T)[None, :, None], s.u * s.T**4


def check_family_motion(model: ReducedModel, trajectory: Trajectory) -> tuple[Case, FloatArray]:
    """(the case, the line's end points (2, 3)) of a plan :func:`motion_family` can plan
    again at other payloads: an unshaped PCTOM plan along its line, or a PTPTOM plan between
    the IK of two TCP points; else ValueError saying what is missing."""
    check_retimable(trajectory)
    meta = PlanMeta.of(trajectory)
    kind, c = meta.kind, trajectory.chain
    if kind not in ("pctom", "ptptom") or c is None:
        raise InputError(
            "a plan family re-plans a PCTOM or PTPTOM plan from its chain: the "
            f"trajectory's meta has kind {kind!r} and it keeps "
            f"{'a' if c else 'no'} chain"
        )
    kin = model.kinematics
    if kind == "pctom":
        if c.line is None:
            raise InputError("a PCTOM plan family needs the plan's line (chain_line)")
        line = np.asarray(c.line, dtype=float)
    else:
        q = trajectory.q_A[[0, -1]]
        _, (a, b) = kin.fk(q)
        line = np.stack([a, b])
        if not np.allclose(kin.ik(line), q, atol=1e-8):
            raise InputError(
                "a PTPTOM plan family re-plans between the IK of the plan's end "
                "points; this plan's joint angles are another IK branch"
            )
    return Case(kind, meta.elastic_limits), line


def motion_family(
    model: ReducedModel,
    trajectory: Trajectory,
    *,
    step: float = FAMILY_STEP,
    progress: Callable[[str], None] | None = None,
) -> PlanFamily:
    """The plans of ``trajectory``'s motion (:func:`check_family_motion`), grid (``meta.N``)
    and bounds (``meta.limits``) on ``model``'s robot at payloads 0, step, ... up to its rated
    ``payload.max_mass`` (each from the plan cache, else planned and cached). A payload where
    the motion cannot be planned ends the family below it.

    Raises:
        ValueError: a trajectory the family cannot re-plan, a step that is not > 0."""
    if not (np.isfinite(step) and step > 0):
        raise InputError(f"a plan family's payload step must be a finite mass > 0 kg, got {step}")
    from flexsim.planners.problem import InfeasibleProblemError, PlanningError

    case, line = check_family_motion(model, trajectory)
    meta = PlanMeta.of(trajectory)
    if meta.N is None or meta.regularization is None:
        raise InputError(
            "a plan family re-plans on the plan's grid and regularization: this plan's meta "
            "holds no 'N' / 'regularization'"
        )
    rated = float(model.params.payload_max_mass)
    payloads = np.linspace(0.0, rated, int(np.ceil(rated / step - 1e-9)) + 1)
    opts = PlannerOptions(N=meta.N, regularization=meta.regularization, limits=dict(meta.limits))
    here = model.with_path(line[0], line[1])
    kept: list[float] = []
    plans: list[Trajectory] = []
    say = progress or (lambda msg: None)
    for m in payloads:
        try:
            plan, _ = cached_plan(
                here.with_payload(float(m)),
                case.name,
                opts,
                progress=say,
                label=f"{case.name}_family",
            )
        except (InfeasibleProblemError, PlanningError) as e:
            say(
                f"plan family: no plan at {m:g} kg ({e}); the family ends at {kept[-1]:g} kg"
                if kept
                else f"plan family: no plan at {m:g} kg ({e})"
            )
            break
        kept.append(float(m))
        plans.append(plan)
    if not plans:
        raise InputError("no payload of the family could be planned on this motion")
    return PlanFamily(np.asarray(kept), tuple(plans))

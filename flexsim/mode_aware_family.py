"""A mode-aware plan's motion over the payload range, and the plan for any payload between.

The adaptive run plans a mode-aware plan again for the identified payload: the same rule, the
shaper at the identified robot's modes. Solved in full that takes seconds (docs/adaptive.md),
and an IPOPT warm start from the plan at a neighbouring payload took more iterations than a
cold solve (127-220 against 77-81, PCTOM at 3.0 -> 3.2 / 2.75 kg, N = 200, 2026-12-18). So, as
for the unshaped plans (:mod:`flexsim.planners.family`), the motion is planned before the run
at the payloads 0, step, ... (:func:`mode_aware_family`, each plan cached) and the plan for the
identified payload m is made from the two around it (:meth:`ModeAwareFamily.plan_for`):

* the two plans' chains (each the shaped chain the robot receives, on a grid of its own: the
  shaper's delays are whole intervals of it), taken in normalised time tau = t / t_e, are
  combined linearly in m (:class:`BlendedChains`): a motion at rest at both ends, shaped for
  modes between the two plans' (each plan's shaper is insensitive over its rule's band, wider
  than the modes move over one payload step);
* it is re-timed (:func:`flexsim.planners.rescale.retime`): the smallest stretch lambda for
  which every bound of the rule on the identified model (its d2Q_A and corner bounds at that
  model's modes included) holds no worse than on the two plans themselves. A stretch moves the
  shaped frequencies by 1 / lambda; the plan records how far they then are from the
  identified robot's first mode (``shaper.frequency_error``).

Shaping the plans' chains before shaping again at the identified modes does not work: the
optimum of a shaped problem is a chain whose fourth derivative cancels under its own shaper
(on the paper's PCTOM line the d2Q_A bound was exceeded by 172 % under the shaper quantised
otherwise).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.mode_aware import ModeAwareRule, mode_aware_options
from flexsim.model.reduced import ReducedModel
from flexsim.motion.chain import ChainSpline
from flexsim.motion.trajectory import Trajectory, sample_trajectory
from flexsim.planners.bounds import bound_names, plan_limits
from flexsim.planners.cases import cached_plan
from flexsim.planners.family import FAMILY_STEP, neighbours
from flexsim.planners.plan_meta import PlanMeta
from flexsim.planners.problem import InfeasibleProblemError, PlannerOptions, PlanningError
from flexsim.planners.rescale import Retimed, retime

__all__ = [
    "BlendedChains",
    "ModeAwareFamily",
    "check_rule",
    "mode_aware_family",
    "rule_options",
]

FloatArray = NDArray[np.float64]


def check_rule(trajectory: Trajectory) -> None:
    """Raise ValueError unless ``trajectory`` is a mode-aware plan whose meta records the rule
    that made it (``origin.mode_aware``) and keeps its chain."""
    origin = trajectory.meta.get("origin", {}).get("mode_aware")
    if not trajectory.meta.get("shaper") or origin is None:
        raise InputError(
            "a shaped plan can be adapted only when planned by the mode-aware rule "
            "(flexsim plan --mode-aware): its meta must hold origin.mode_aware; a "
            "shaper of your own would be detuned by re-timing"
        )
    if (
        trajectory.meta.get("kind") not in ("pctom", "ptptom")
        or trajectory.chain is None
        or (trajectory.meta["kind"] == "pctom" and trajectory.chain.line is None)
    ):
        raise InputError(
            "a mode-aware plan is planned again from its chain (a PCTOM plan along "
            "its line): the file must keep its chain (and chain_line)"
        )


def _shaper(plan: Trajectory) -> dict[str, Any]:
    """A family member's shaper record (every member is a shaped plan)."""
    shaper = PlanMeta.of(plan).shaper
    if shaper is None:
        raise InputError("a mode-aware plan family holds an unshaped plan")
    return shaper


def rule_options(
    model: ReducedModel,
    trajectory: Trajectory,
    *,
    elastic_margin: float = 0.0,
    modes: Sequence[tuple[float, float]] | None = None,
) -> tuple[ReducedModel, PlannerOptions, FloatArray]:
    """(``model`` on the plan's line, the options of ``trajectory``'s mode-aware rule on it,
    the line (2, 3)): the same rule (band, ramp, corner bound), grid and bounds, the elastic
    ones tightened by ``elastic_margin``, the shaper and d2Q_A bound at ``model``'s end-pose
    modes, or at ``modes`` (:func:`flexsim.mode_aware.mode_aware_options`)."""
    check_rule(trajectory)
    meta = PlanMeta.of(trajectory, purpose="a mode-aware re-plan")
    origin = meta.mode_aware
    assert origin is not None  # check_rule
    limits = {k: np.asarray(v, dtype=float) for k, v in origin.get("limits", {}).items()}
    for name in ("Q_A", "dQ_A"):
        bound = np.asarray(limits.get(name, meta.limits[name]), dtype=float)
        limits[name] = bound * (1.0 - elastic_margin)
    base = PlannerOptions(
        N=int(origin["N"]),
        limits={k: v.tolist() for k, v in limits.items()},
        wall_tolerance=float(origin.get("wall_tolerance", 0.0)),
    )
    corner = origin.get("corner")
    rule = ModeAwareRule(
        float(origin["band"]),
        float(origin["ramp_periods"]),
        None if corner is None else float(corner),
    )
    if meta.kind == "pctom":
        assert trajectory.chain is not None and trajectory.chain.line is not None
        line = np.asarray(trajectory.chain.line, dtype=float)
    else:
        _, (a, b) = model.kinematics.fk(np.stack([trajectory.q_A[0], trajectory.q_A[-1]]))
        line = np.stack([a, b])
    here = model.with_path(line[0], line[1])
    return here, mode_aware_options(here, meta.kind, base, rule, modes=modes), line


@dataclass(frozen=True)
class BlendedChains:
    """(1 - a) y_0 + a y_1 in normalised time tau = t / T (two chains of one motion, each on a
    grid of its own), re-timed by ``stretch``; a flat-output source
    (:func:`flexsim.motion.trajectory.sample_trajectory`). A sigma chain (PCTOM) goes to q_A through
    ``path`` (:meth:`flexsim.motion.path.Path.joint_derivatives`)."""

    parts: tuple[ChainSpline, ChainSpline]
    weight: float
    path: Any = None
    stretch: float = 1.0

    @property
    def duration(self) -> float:
        a = self.weight
        return self.stretch * ((1 - a) * self.parts[0].T + a * self.parts[1].T)

    def chain_derivatives(self, t: FloatArray) -> FloatArray:
        """(5, n, d): the chain and its derivatives 1..4 at times t."""
        T = self.duration
        tau = np.asarray(t, dtype=float) / T
        y = np.zeros((5, tau.size, self.parts[0].nodes.shape[2]))
        for w, s in zip((1 - self.weight, self.weight), self.parts, strict=True):
            if w != 0.0:
                powers = (s.T / T) ** np.arange(5.0)
                y += w * s.derivatives(tau * s.T) * powers[:, None, None]
        return y

    def flat_output(self, t: FloatArray) -> FloatArray:
        y = self.chain_derivatives(t)
        if self.path is None:
            return y
        return np.asarray(self.path.joint_derivatives(y[:, :, 0]))

    def retimed(self, stretch: float) -> BlendedChains:
        return dataclasses.replace(self, stretch=stretch)

    def describe(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class ModeAwareFamily:
    """Mode-aware plans of one motion, grid and rule at the payloads ``payloads`` (increasing,
    kg)."""

    payloads: FloatArray
    plans: tuple[Trajectory, ...]

    def __post_init__(self) -> None:
        m = np.asarray(self.payloads, dtype=float)
        if m.ndim != 1 or m.size < 1 or m.size != len(self.plans) or np.any(np.diff(m) <= 0):
            raise InputError(
                f"a plan family needs increasing payloads, one plan each; got "
                f"{m.tolist()} and {len(self.plans)} plans"
            )
        for p in self.plans:
            check_rule(p)

    def neighbours(self, mass: float) -> tuple[int, int, float]:
        """(i, j, a): the plans around ``mass`` and the weight of j (clamped to the range)."""
        return neighbours(self.payloads, mass)

    def plan_for(
        self,
        model: ReducedModel,
        *,
        max_duration: float | None = None,
        elastic_margin: float = 0.0,
    ) -> Retimed:
        """The mode-aware plan for ``model`` (an identified payload) from the two plans around
        its payload (module doc), re-timed so that every bound of the rule on ``model``
        (``elastic_margin``: the elastic bounds tightened by that fraction) holds within
        ``max_duration`` [s] (default: 4x the combined plan's).

        Raises:
            InfeasibleProblemError: no re-timing meets the bounds (:func:`retime`).
            ValueError: the identified robot has no mode to shape (:func:`rule_options`)."""
        mass = float(model.params.payload_mass)
        i, j, a = self.neighbours(mass)
        base = self.plans[i]
        here, opts, _ = rule_options(
            model, base, elastic_margin=elastic_margin, modes=self.modes_for(mass)
        )
        assert opts.shaper is not None
        limits = plan_limits(here, opts)
        names = bound_names(opts, limits)
        chains = [self.plans[k].chain for k in (i, j)]
        assert chains[0] is not None and chains[1] is not None
        path = chains[0].path(here.kinematics) if chains[0].variable == "sigma" else None
        motion = BlendedChains((chains[0].spline, chains[1].spline), a, path)
        shapers = [_shaper(self.plans[k]) for k in (i, j)]
        requested = opts.shaper.describe()
        f_m = min(f for _, f, _ in opts.shaper.modes)
        f_ij = [min(md["frequency_hz"] for md in sh["modes"]) for sh in shapers]
        meta = {
            **base.meta,
            "limits": {n: np.asarray(limits[n]).tolist() for n in names},
            "family": {"payloads": [float(self.payloads[i]), float(self.payloads[j])], "weight": a},
        }
        for k in ("violations_pct", "t_e"):
            meta.pop(k, None)
        # re-timed, the blend is z(t / lambda) exactly: the search scales these samples
        traj = sample_trajectory(here, motion, meta=meta)
        own = [PlanMeta.of(self.plans[k]).violations_pct or {} for k in (i, j)]
        allowed = {n: max(0.0, *(p.get(n, 0.0) for p in own)) for n in names}
        stretch = 4.0 if max_duration is None else max(1.0, max_duration / motion.duration)

        def trajectory(lam: float) -> Trajectory:
            shaper = {
                "requested": requested,
                "from_family": shapers,
                "weight": a,
                # the plans' first modes moved by the stretch, against the identified robot's
                "frequency_error": max(abs(f / lam / f_m - 1.0) for f in f_ij),
            }
            out = {
                **meta,
                "shaper": shaper,
                "retimed": {"stretch": lam, "from_t_e": motion.duration},
            }
            return sample_trajectory(here, motion.retimed(lam), meta=out)

        return retime(
            here,
            traj,
            max_stretch=stretch,
            allow_shaped=True,
            allowed_pct=allowed,
            retimed=trajectory,
        )

    def modes_for(self, mass: float) -> list[tuple[float, float]]:
        """The end-pose modes ((frequency [Hz], damping ratio) each) at ``mass``, linear between
        the two plans around it (each plan's meta holds those its shaper was asked for)."""
        i, j, a = self.neighbours(mass)
        ms = [_shaper(self.plans[k])["requested"]["modes"] for k in (i, j)]
        if len(ms[0]) != len(ms[1]):
            ms[1] = ms[0]
        return [
            (
                (1 - a) * p["frequency_hz"] + a * q["frequency_hz"],
                (1 - a) * p["damping_ratio"] + a * q["damping_ratio"],
            )
            for p, q in zip(ms[0], ms[1], strict=True)
        ]


def mode_aware_family(
    model: ReducedModel,
    trajectory: Trajectory,
    *,
    step: float = FAMILY_STEP,
    progress: Callable[[str], None] | None = None,
) -> ModeAwareFamily:
    """The mode-aware plans of ``trajectory``'s motion, grid and rule (:func:`rule_options`)
    on ``model``'s robot at payloads 0, step, ... up to its rated ``payload.max_mass`` (each
    from the plan cache, else planned and cached). A payload where the motion cannot be
    planned ends the family below it.

    Raises:
        ValueError: a trajectory without its rule or chain, a step that is not > 0."""
    if not (np.isfinite(step) and step > 0):
        raise InputError(f"a plan family's payload step must be a finite mass > 0 kg, got {step}")
    check_rule(trajectory)
    kind = PlanMeta.of(trajectory).kind
    if kind == "ptptom":  # the family plans between the IK of the end points, as the case does
        kin = model.kinematics
        q = trajectory.q_A[[0, -1]]
        if not np.allclose(kin.ik(np.asarray(kin.fk(q)[1])), q, atol=1e-8):
            raise InputError(
                "a PTPTOM plan family re-plans between the IK of the plan's end "
                "points; this plan's joint angles are another IK branch"
            )
    rated = float(model.params.payload_max_mass)
    payloads = np.linspace(0.0, rated, int(np.ceil(rated / step - 1e-9)) + 1)
    say = progress or (lambda msg: None)
    kept: list[float] = []
    plans: list[Trajectory] = []
    for m in payloads:
        try:
            here, opts, _ = rule_options(model.with_payload(float(m)), trajectory)
            plan, _ = cached_plan(
                here, f"{kind}_elastic", opts, progress=say, label=f"{kind}_mode_aware_family"
            )
        except (InfeasibleProblemError, PlanningError, ValueError) as e:
            say(f"mode-aware plan family: no plan at {m:g} kg ({e})")
            break
        kept.append(float(m))
        plans.append(plan)
    if not plans:
        raise InputError("no payload of the mode-aware family could be planned on this motion")
    return ModeAwareFamily(np.asarray(kept), tuple(plans))

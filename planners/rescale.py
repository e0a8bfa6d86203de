"""A plan re-timed for another payload: the fast replan of the adaptive run.

A time-optimal plan's warm-started re-solve for a changed payload takes 2-15 s on this
machine (60-345 IPOPT iterations, docs/adaptive.md), far beyond the settle phase. Within it,
the plan is re-timed instead: z(t) -> z(t / lambda), the path and the shape of the motion
kept, every derivative scaled by lambda^-k. The smallest lambda for which every bound the plan
was planned with holds on the identified model is found by bisection over the exact scaled
samples (z_k(lambda t_j) = lambda^-k z_k(t_j)); the new trajectory is then sampled from the
plan's chain re-timed the same way, so it is exact between samples too. It is feasible, not
time-optimal: for a heavier payload the re-timed plan is slower than a re-solve would be
(``flexsim plan --payload`` gives the optimum).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.model.reduced import ReducedModel
from flexsim.motion.chain import ChainSpline, PlanChain
from flexsim.motion.trajectory import Trajectory, sample_trajectory, trajectory_from_samples
from flexsim.planners.bounds import dense_check, excess_pct
from flexsim.planners.plan_meta import PlanMeta
from flexsim.planners.points import BOUND_NAMES, ELASTIC
from flexsim.planners.problem import InfeasibleProblemError

if TYPE_CHECKING:
    from flexsim.model.kinematics import Kinematics

__all__ = ["Retimed", "chain_trajectory", "check_retimable", "retime", "retimed_trajectory"]

FloatArray = NDArray[np.float64]

#: every this many samples in the bisection (then refined on every sample)
SEARCH_STRIDE = 4
#: re-samplings of the result at most, each stretched by what it still exceeds a bound by
FINAL_ROUNDS = 3
#: the first step of the bracket around lambda = 1 (relative; then doubled)
BRACKET_STEP = 1e-3
#: the bisection ends with lambda within this (relative) of the smallest feasible one
TOLERANCE = 1e-4


@dataclass(frozen=True)
class Retimed:
    """A re-timed plan: the trajectory, its stretch lambda and the worst bound excess [%]."""

    trajectory: Trajectory
    stretch: float
    worst_pct: float
    bounds: tuple[str, ...]
    #: bounds raised to the static need of the payload (name -> per-axis value)
    lifted: dict[str, list[float]]
    #: the bounds it was re-timed against (margin and lifts applied)
    limits: dict[str, FloatArray]


def _scales(lam: float) -> FloatArray:
    return np.asarray(lam ** -np.arange(5.0))


class _RetimedChain:
    """A plan chain re-timed by lambda as a flat-output source (:func:`sample_trajectory`)."""

    def __init__(self, chain: PlanChain, lam: float, kinematics: Kinematics) -> None:
        s = chain.spline
        nodes = s.nodes * _scales(lam)[:4, None]
        spline = ChainSpline(s.T * lam, nodes, s.u * lam**-4)
        # the path (its IK chain rule) does not change with the timing: shared with the plan's
        self.chain = PlanChain(spline, chain.variable, chain.line, chain.t0 * lam, chain._paths)
        self.kinematics = kinematics

    @property
    def duration(self) -> float:
        return float(self.chain.spline.T)

    def flat_output(self, t: FloatArray) -> FloatArray:
        return self.chain.flat_output(np.asarray(t) + self.chain.t0, self.kinematics)

    def describe(self) -> dict[str, Any]:
        return {}


def retimed_trajectory(model: ReducedModel, trajectory: Trajectory, lam: float) -> Trajectory:
    """``trajectory`` re-timed by ``lam`` (> 0) and filled from ``model``'s flatness maps; from
    its chain where it has one (exact), else from its samples re-timed."""
    if not (math.isfinite(lam) and lam > 0):
        raise InputError(f"the stretch must be a finite number > 0, got {lam}")
    meta = {**trajectory.meta, "retimed": {"stretch": lam, "from_t_e": trajectory.duration}}
    c = trajectory.chain
    if c is None:
        z = trajectory.z * _scales(lam)[:, None, None]
        return trajectory_from_samples(model, trajectory.t * lam, z, meta)
    return chain_trajectory(model, _RetimedChain(c, lam, model.kinematics).chain, meta)


def chain_trajectory(model: ReducedModel, chain: PlanChain, meta: dict[str, Any]) -> Trajectory:
    """The trajectory of a plan ``chain`` on ``model`` (its flatness maps), sampled every
    0.4 ms from the chain's start, with ``meta``; it keeps the chain, so it is exact between
    samples too."""
    src = _RetimedChain(chain, 1.0, model.kinematics)
    out = sample_trajectory(model, src, meta=meta)
    return Trajectory(**{**out.arrays(), "t": out.t + chain.t0}, meta=out.meta, chain=chain)


def check_retimable(trajectory: Trajectory, *, allow_shaped: bool = False) -> None:
    """Raise ValueError unless ``trajectory`` is a plan :func:`retime` can re-time (a shaped
    plan only with ``allow_shaped``: re-timed, its bounds hold, its shaper is detuned)."""
    if PlanMeta.of(trajectory, purpose="re-timing").shaper and not allow_shaped:
        raise InputError(
            "a shaped (mode-aware) plan cannot be re-timed: its shaper is tuned "
            "to the mode's period, which re-timing would stretch"
        )


def retime(
    model: ReducedModel,
    trajectory: Trajectory,
    *,
    max_stretch: float = 4.0,
    elastic_margin: float = 0.0,
    allow_shaped: bool = False,
    allowed_pct: Mapping[str, float] | None = None,
    retimed: Callable[[float], Trajectory] | None = None,
) -> Retimed:
    """The fastest re-timing of a planned ``trajectory`` that meets the bounds it was planned
    with (its ``meta``: ``limits``, ``elastic_limits``) on ``model`` (the identified one):
    the smallest lambda in [1 / max_stretch, max_stretch] whose excess over each bound is no
    more than the plan's own over it on its model (module doc; ``allowed_pct``, when given, is
    that excess per bound in % of the bound, for a trajectory whose samples are not those of a
    solved plan).
    ``elastic_margin``: the elastic bounds (Q_A, dQ_A) tightened by this fraction, for a model
    known less well than the nominal one.
    ``retimed``: the trajectory re-timed by a lambda, sampled on the control cycle (default
    :func:`retimed_trajectory`: from the plan's chain, or its samples re-timed).

    Raises:
        ValueError: a trajectory without its plan's bounds, or a shaped (mode-aware) plan.
        InfeasibleProblemError: no lambda up to ``max_stretch`` meets the bounds (names them).
    """
    check_retimable(trajectory, allow_shaped=allow_shaped)
    meta = PlanMeta.of(trajectory, purpose="re-timing")
    if not (math.isfinite(max_stretch) and max_stretch >= 1):
        raise InputError(f"max_stretch must be a finite number >= 1, got {max_stretch}")
    if not 0.0 <= elastic_margin < 0.5:
        raise InputError(f"elastic_margin must be in [0, 0.5), got {elastic_margin}")
    limits = meta.bounds()
    names = tuple(
        n
        for n in BOUND_NAMES
        if n in limits
        and np.all(np.isfinite(limits[n]))
        and (meta.elastic_limits or n not in ELASTIC)
    )
    # no worse than the plan on its own model (its samples hold that model's flat outputs)
    own = {
        "Q_M_motor": trajectory.Q_M / np.asarray(model.params.drives.gear_ratio),
        "dq_M": trajectory.dq_M,
        "d3q_A": trajectory.d3q_A,
        "Q_A": trajectory.Q_A,
        "dQ_A": trajectory.dQ_A,
    }
    if allowed_pct is None:
        allowed_pct = {n: excess_pct(own[n], limits[n]) for n in names if n in own}
    allowed = {n: 1e-3 + max(0.0, allowed_pct.get(n, 0.0)) for n in names}
    for n in ELASTIC:
        if n in names:
            limits[n] = limits[n] * (1.0 - elastic_margin)
    # at rest only gravity acts: a static Q_M beyond the drive cannot be moved at all; a static
    # Q_A beyond the elastic bound is met by no plan on this path, so that bound is lifted to
    # the static need (the dynamic part stays bounded) and the result says so
    Q_static = np.abs(model.static_torque(trajectory.q_A[::SEARCH_STRIDE]))
    need_motor = Q_static.max(axis=0) / np.asarray(model.params.drives.gear_ratio, dtype=float)
    if np.any(need_motor > limits["Q_M_motor"]):
        raise InfeasibleProblemError(
            f"payload {model.params.payload_mass:g} kg: holding the path at rest needs "
            f"{need_motor.round(3).tolist()} N m motor side, beyond the drives' "
            f"{limits['Q_M_motor'].tolist()} N m; no plan can move it"
        )
    lifted: dict[str, list[float]] = {}
    if "Q_A" in names and np.any(Q_static.max(axis=0) > limits["Q_A"]):
        limits["Q_A"] = np.maximum(limits["Q_A"], Q_static.max(axis=0) * (1 + 1e-3))
        lifted["Q_A"] = limits["Q_A"].tolist()
    z = trajectory.z

    def worst(lam: float, stride: int = SEARCH_STRIDE) -> dict[str, float]:
        zs = z[:, ::stride] * _scales(lam)[:, None, None]
        return dense_check(model, zs, names, limits)

    def holds(lam: float, stride: int = SEARCH_STRIDE) -> bool:
        return all(v <= allowed[n] for n, v in worst(lam, stride).items())

    lo, hi = 1.0 / max_stretch, max_stretch
    at_hi = worst(hi)
    if any(v > allowed[n] for n, v in at_hi.items()):
        bad = ", ".join(f"{k} by {v:.1f} %" for k, v in at_hi.items() if v > allowed[k])
        raise InfeasibleProblemError(
            f"no re-timing up to {max_stretch:g}x the plan's {trajectory.duration:.4g} s meets "
            f"the bounds with payload {model.params.payload_mass:g} kg ({bad})"
        )
    # a plan for a neighbouring model needs a stretch near 1: bracket it from there
    # (doubling steps), then bisect
    step = BRACKET_STEP
    if holds(1.0):
        hi = 1.0
        while hi > lo:
            below = max(hi / (1.0 + step), lo)
            if not holds(below):
                lo = below
                break
            hi, step = below, 2.0 * step
    else:
        lo = 1.0
        while True:
            above = min(lo * (1.0 + step), hi)
            if above >= hi or holds(above):
                hi = above
                break
            lo, step = above, 2.0 * step
    while hi / lo - 1.0 > TOLERANCE:
        mid = math.sqrt(lo * hi)
        if not holds(mid):
            lo = mid
        else:
            hi = mid
    # the search saw every SEARCH_STRIDE-th sample: where a peak fell between them, go up to
    # the smallest stretch that holds on every sample (doubling steps, then bisection)
    if hi < max_stretch and not holds(hi, 1):
        lo, step = hi, 1e-4
        while True:
            hi = min(lo * (1.0 + step), max_stretch)
            if hi >= max_stretch or holds(hi, 1):
                break
            lo, step = hi, 2.0 * step
        while hi / lo - 1.0 > TOLERANCE:
            mid = math.sqrt(lo * hi)
            if not holds(mid, 1):
                lo = mid
            else:
                hi = mid
    lam = hi
    # the trajectory's own samples (the control cycle) fall elsewhere than the scaled ones the
    # search saw: where a peak between those exceeds a bound, stretch by the excess (the
    # dynamic part of a bound shrinks at least as fast as 1 / lambda)
    for _ in range(FINAL_ROUNDS):
        traj = retimed_trajectory(model, trajectory, lam) if retimed is None else retimed(lam)
        final = dense_check(model, traj.z, names, limits)
        over = max(final[n] - allowed[n] for n in names)
        if over <= 0.0 or lam >= max_stretch:
            break
        lam = min(lam * (1.0 + over / 100.0), max_stretch)
    return Retimed(traj, lam, max(final.values()), names, lifted, limits)

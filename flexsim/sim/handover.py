"""An adaptation in the settle phase of :func:`flexsim.sim.simulation.simulate`: what the adapter
is handed, and the rows the loop runs after it.

The loop stops ``adapter.window`` seconds into the settle phase and hands the :class:`Adapter`
the samples the controller has received (with their noise) and the commands it gave. If it
returns a controller and a trajectory, they take over ``adapter.latency`` seconds (simulated)
later, blended in over ``adapter.blend`` seconds by a quintic smooth step, all before the motion
starts: :func:`hand_over` gives the reference rows and the gain schedule (the controller's
runtime parameters: gains, lumped masses) of every cycle from the switch on, which the loop
(:class:`flexsim.sim.closed_loop.ClosedLoop`, in C where it can) runs as it runs the rest. The
compiled step stays the nominal controller's. If the adapter returns none (a failed
identification or re-plan) the nominal rows stay and the record says why (``fell_back``).

The run is deterministic: the wall time the adaptation took (with the reference rows) is
recorded (``total_s``), and where it exceeds the modelled latency by ``late_s``, a real robot
would wait that much longer at rest before the motion.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.motion.trajectory import Trajectory
from flexsim.sim.closed_loop import ClosedLoop, motion_cycles, reference_rows
from flexsim.sim.loop_interface import CONTROL_LOG, MEASUREMENT, Controller
from flexsim.sim.runlog import RunLog

__all__ = [
    "Adaptation",
    "AdaptationRecord",
    "Adapter",
    "HandOver",
    "HandOverCycles",
    "hand_over",
]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AdaptationRecord:
    """What an adaptation did: the run meta's ``adaptation`` (:meth:`as_dict`; read back with
    :meth:`of`). The adapter fills the first part (:class:`flexsim.adaptive.PayloadAdapter`:
    the identified payload, how the motion was planned again, why not), :func:`hand_over` the
    second (when, how long it took, what the loop ran). SI units; None: does not apply."""

    # -- the adapter: the identification (flexsim.controllers.payload.PayloadEstimate)
    payload_identified_kg: float | None = None
    payload_sigma_kg: float | None = None
    payload_raw_kg: float | None = None
    com_offset_m: float | None = None
    com_offset_sigma_m: float | None = None
    com_offset_identified: bool | None = None
    residual_rms_Nm: float | None = None
    n_samples: int | None = None
    method: str | None = None
    identify_s: float | None = None
    # -- the adapter: the plan for the identified robot
    replan: str | None = None  # how the motion was planned again
    no_family: str | None = None  # why there is no plan family
    reason: str | None = None  # why there is no new plan (or the one that was not used)
    held: bool | None = None  # no plan safe for the payload: the start is held
    elastic_margin: float | None = None  # of the elastic bounds, as a fraction
    family_payloads_kg: list[float] | None = None  # the family's plans between which it is
    t_e_replanned: float | None = None  # a mode-aware plan solved again
    stretch: float | None = None  # the new plan's duration over the nominal one
    retime_stretch: float | None = None  # of the re-timing alone
    bounds_lifted: dict[str, list[float]] | None = None  # bounds no re-timing can meet
    worst_bound_pct: float | None = None  # the worst excess over a bound, % of it
    replan_s: float | None = None
    rearm_s: float | None = None
    # -- the hand-over
    t_e_nominal: float | None = None
    identify_at_s: float | None = None  # the call, from the start of the motion
    switch_at_s: float | None = None  # the new rows from here on
    references_s: float | None = None  # computing the new reference rows
    total_s: float | None = None  # the whole adaptation, wall time
    latency_s: float | None = None  # the modelled one, which the run follows
    budget_s: float | None = None
    late_s: float | None = None  # total_s beyond latency_s
    fell_back: bool | None = None  # the nominal controller and trajectory ran
    t_e_adapted: float | None = None
    blend_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """The fields that apply (not None), for JSON."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AdaptationRecord:
        """The record of :meth:`as_dict` (missing fields None).

        Raises:
            InputError: a key that is not a field."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InputError(
                f"adaptation record: unknown field(s) {', '.join(unknown)}; "
                f"valid: {', '.join(sorted(names))}"
            )
        return cls(**d)

    @classmethod
    def of(cls, run: RunLog) -> AdaptationRecord | None:
        """The record of an adaptive run (None for a run without an adapter)."""
        d = run.meta.get("adaptation")
        return None if d is None else cls.from_dict(d)


@dataclass(frozen=True)
class Adaptation:
    """What an :class:`Adapter` gives back: the re-armed controller and its trajectory (both
    None: keep the nominal ones) and its part of the record."""

    law: Controller | None
    trajectory: Trajectory | None
    record: AdaptationRecord


class Adapter(Protocol):
    """Called once in the settle phase with what the controller measured and commanded
    (:func:`hand_over`); :class:`flexsim.adaptive.PayloadAdapter` is one."""

    @property
    def window(self) -> float:
        """Seconds of the settle phase (from its start) it needs before it is called."""
        ...

    @property
    def budget(self) -> float:
        """Seconds it may take (what a real-time controller would allow it)."""
        ...

    @property
    def latency(self) -> float:
        """Seconds (simulated) from the call to the new references: the modelled compute time,
        so the run does not depend on the machine; the measured one is recorded beside it."""
        ...

    @property
    def max_stretch(self) -> float:
        """The longest adapted trajectory, as a multiple of the nominal one."""
        ...

    @property
    def blend(self) -> float:
        """Seconds over which the references and the controller's runtime parameters go from
        the nominal ones to the new ones (a smooth step, so taking over excites no vibration)."""
        ...

    def __call__(
        self, q_M: FloatArray, dq_M: FloatArray, u_motor: FloatArray, cycle: float
    ) -> Adaptation: ...


@dataclass(frozen=True)
class HandOverCycles:
    """The cycles of an adaptation: the call (``identify``, after ``window``), the switch to the
    new rows (``latency`` later) and the end of the blend (``blend`` after that)."""

    identify: int
    switch: int
    blended: int

    @classmethod
    def of(cls, adapter: Adapter, cycle: float, *, delay: int, n_settle: int) -> HandOverCycles:
        """The cycles of ``adapter`` at the control cycle ``cycle``.

        Raises:
            InputError: a settle phase of ``n_settle`` cycles too short for them."""
        identify = round(adapter.window / cycle)
        switch = identify + math.ceil(adapter.latency / cycle - 1e-9)
        blended = switch + round(adapter.blend / cycle)
        if identify <= delay or blended >= n_settle:
            raise InputError(
                f"the adaptation needs a settle phase longer than its window, "
                f"latency and blend ({adapter.window:g} + {adapter.latency:g} + "
                f"{adapter.blend:g} s), got {n_settle * cycle:g} s"
            )
        return cls(identify, switch, blended)


@dataclass(frozen=True)
class HandOver:
    """What the loop runs after an adaptation: ``references`` and ``gains`` are the rows of
    cycles [``cycles.switch``, ``n_used``) (None: the nominal rows stay), ``law`` and
    ``trajectory`` the ones in charge from there (the nominal ones where it fell back), ``z``
    and ``flat`` the flat output and its map over the first ``n_used`` cycles, ``record`` what
    the adaptation did (the run meta's ``adaptation``)."""

    cycles: HandOverCycles
    law: Controller
    trajectory: Trajectory
    references: FloatArray | None
    gains: FloatArray | None
    z: FloatArray | None
    flat: dict[str, FloatArray] | None
    n_used: int
    record: AdaptationRecord


def hand_over(
    adapter: Adapter,
    loop: ClosedLoop,
    law: Controller,
    trajectory: Trajectory,
    t: FloatArray,
    cycles: HandOverCycles,
    *,
    n_settle: int,
    n_hold: int,
    n_nominal: int,
    midpoint_feedforward: bool,
    delay_matched: bool,
) -> HandOver:
    """Call ``adapter`` with what ``loop`` has run up to ``cycles.identify`` and give the rows
    from the switch on: the nominal ones (of ``law`` along ``trajectory``, in ``loop``) blended
    into the new ones by a quintic smooth step over [switch, blended), the new ones after that.
    ``t`` are the cycle times of the loop's rows (from the start of the nominal motion), the
    run has ``n_settle`` cycles before the motion and ``n_hold`` after it, ``n_nominal`` in all
    with the nominal trajectory.

    Raises:
        InputError: an adapted trajectory longer than the loop's rows."""
    d, T = loop.delay, loop.plant.cycle
    n = len(loop.references)
    got = cycles.identify - d  # the samples the controller has received (t_0 .. t_(got-1))
    # the sample from t_j reached the controller at cycle j + d, with that cycle's noise
    S, noise = loop.plant.samples, loop.noise
    meas = S[:got, : MEASUREMENT.size] + (noise[d : got + d] if noise is not None else 0.0)
    call = time.perf_counter()
    res = adapter(
        meas[:, MEASUREMENT["q_M"]],
        meas[:, MEASUREMENT["dq_M"]],
        loop.log[:got, CONTROL_LOG["u_motor"]],
        T,
    )
    record = dataclasses.replace(
        res.record,
        t_e_nominal=trajectory.duration,
        identify_at_s=float(t[cycles.identify]),
        switch_at_s=float(t[cycles.switch]),
    )
    new_rows = None
    if res.law is not None and res.trajectory is not None:
        n_new = n_settle + motion_cycles(res.trajectory.duration, T) + n_hold
        if n_new > n:
            raise InputError(
                f"the adapted trajectory ({res.trajectory.duration:.4g} s) is "
                "longer than the adapter's max_stretch allows"
            )
        ref0 = time.perf_counter()
        new_rows = reference_rows(
            res.law,
            res.trajectory,
            t[:n_new],
            cycle=T,
            delay=d,
            midpoint_feedforward=midpoint_feedforward,
            delay_matched=delay_matched,
        )
        record = dataclasses.replace(record, references_s=time.perf_counter() - ref0)
    total = time.perf_counter() - call  # as a real-time controller would spend it
    record = dataclasses.replace(
        record, total_s=total, latency_s=adapter.latency, budget_s=adapter.budget
    )
    if total > adapter.latency:
        record = dataclasses.replace(record, late_s=total - adapter.latency)
        log.warning(
            "the adaptation took %.3f s, %.3f s more than its modelled latency of "
            "%g s: a real robot would wait that much longer before the motion",
            total,
            total - adapter.latency,
            adapter.latency,
        )
    if new_rows is None:
        record = dataclasses.replace(record, fell_back=True, t_e_adapted=trajectory.duration)
        return HandOver(cycles, law, trajectory, None, None, None, None, n_nominal, record)
    assert res.law is not None and res.trajectory is not None
    R_new, z, flat = new_rows
    n_used = len(R_new)
    k0, k1 = cycles.switch, cycles.blended
    # a quintic smooth step from the nominal to the new references and parameters
    s = np.linspace(0.0, 1.0, k1 - k0 + 1)[1:, None]
    s = s**3 * (10 - 15 * s + 6 * s**2)
    R = R_new[k0:n_used].copy()
    R[: k1 - k0] = (1 - s) * loop.references[k0:k1] + s * R_new[k0:k1]
    g_old, g_new = loop.gains[k0], res.law.gain_vector()
    G = np.broadcast_to(g_new, (n_used - k0, len(g_new))).copy()
    G[: k1 - k0] = (1 - s) * g_old + s * g_new
    record = dataclasses.replace(
        record, fell_back=False, t_e_adapted=res.trajectory.duration, blend_s=(k1 - k0) * T
    )
    return HandOver(cycles, res.law, res.trajectory, R, G, z, flat, n_used, record)

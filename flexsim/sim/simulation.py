"""Closed-loop simulation: a controller (:class:`flexsim.sim.loop_interface.Controller`) against a
plant (:mod:`flexsim.sim.plants`) at the control cycle, with an optional adaptation in the settle
phase (:mod:`flexsim.sim.handover`).

:func:`simulate` counts the cycles, makes the reference rows and the gain schedule, runs the
loop (:class:`flexsim.sim.closed_loop.ClosedLoop`: per cycle the sample from t_(k-d) with its noise,
the reference row at t_k and the gain row in, the drive command out) and assembles the run log.
The vectors crossing between plant, controller and the C loop have named layouts
(:mod:`flexsim.sim.loop_interface`: SAMPLE, MEASUREMENT, REFERENCE, GAINS, CONTROL_LOG).

A run has a settle phase before the trajectory (holding its start) and a hold phase after it
(holding its end), so the start transient dies out and residual vibration is visible. It starts
from the static equilibrium of the plant with the motors at the controller's start reference.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.motion.trajectory import Trajectory
from flexsim.sim.closed_loop import ClosedLoop, motion_cycles, reference_rows
from flexsim.sim.handover import Adapter, HandOverCycles, hand_over
from flexsim.sim.loop_interface import CONTROL_LOG, GAINS, MEASUREMENT, SAMPLE, Controller
from flexsim.sim.plants import Plant
from flexsim.sim.runlog import RunLog

__all__ = ["SensorNoise", "SimOptions", "check_memory", "simulate"]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())
FloatArray = NDArray[np.float64]

N_SAMPLE = SAMPLE.size
N_MEASUREMENT = MEASUREMENT.size


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white Gaussian sensor noise, per sample (0: none)."""

    q_M: float = 0.0  # [rad]
    dq_M: float = 0.0  # [rad/s]
    acc: float = 0.0  # [m/s^2]
    gyro: float = 0.0  # [rad/s]
    seed: int = 0

    def __post_init__(self) -> None:
        for k in ("q_M", "dq_M", "acc", "gyro"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"noise std {k} must be finite and >= 0, got {v}")

    @property
    def any(self) -> bool:
        return any(getattr(self, k) > 0 for k in ("q_M", "dq_M", "acc", "gyro"))

    def draw(self, n: int) -> FloatArray:
        """(n, SAMPLE.size) noise in the sample layout from ``numpy.random.default_rng(seed)``."""
        kind = {
            "q_M": self.q_M,
            "dq_M": self.dq_M,
            "a1": self.acc,
            "a2": self.acc,
            "gyro1": self.gyro,
            "gyro2": self.gyro,
        }
        std = np.concatenate([np.full(n_f, kind[f]) for f, n_f in SAMPLE.fields])
        out: FloatArray = np.random.default_rng(self.seed).standard_normal((n, N_SAMPLE)) * std
        return out


@dataclass(frozen=True)
class SimOptions:
    """Options of :func:`simulate`. Times in s."""

    settle: float = 0.3  # before the trajectory, holding its start
    hold: float = 1.0  # after the trajectory, holding its end
    sensor_delay: float | None = None  # default: the parameter file's (one cycle); rounded
    noise: SensorNoise = SensorNoise()
    #: feedback against the reference delayed like the samples (see :func:`simulate`)
    delay_matched_reference: bool = True
    #: feed-forward evaluated at the middle of each cycle (see :func:`simulate`)
    midpoint_feedforward: bool = True
    record_qpos: bool = True  # keep the MJCF qpos at every cycle (for replay in rerun)
    #: run the control loop in C where the plant offers it (:mod:`flexsim.sim.fastloop`); off: the
    #: Python loop (same results, about 12 us more per cycle)
    compiled_loop: bool = True

    def __post_init__(self) -> None:
        for k in ("settle", "hold"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"{k} must be a finite time >= 0 s, got {v}")
        if self.sensor_delay is not None and not (
            math.isfinite(self.sensor_delay) and 0 <= self.sensor_delay <= 0.1
        ):
            raise InputError(f"sensor_delay must be in [0, 0.1] s, got {self.sensor_delay}")


#: bytes one control cycle takes at the peak of a run, besides the qpos log: the run log's
#: fields, the references and the flatness outputs (measured with tracemalloc: 2.6 kB per
#: cycle in all with the 46-dof robot, 2026-12-15)
BYTES_PER_CYCLE = 2400


def _free_memory() -> int:
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # not Linux: assume 8 GiB
        return 8 << 30


def check_memory(cycles: int, plant: Plant, what: str) -> None:
    """Refuse a run whose logs would take more than half the free memory, before allocating."""
    robot = getattr(plant, "robot", None)
    per = BYTES_PER_CYCLE + (8 * robot.model.nq if robot is not None else 0)  # the qpos log
    need, free = cycles * per, _free_memory()
    if need > free // 2:
        raise InputError(
            f"{what} is {cycles:.3g} control cycles, about {need / 1e9:.3g} GB of "
            f"logs, more than half the free memory ({free / 1e9:.3g} GB); shorten "
            "the trajectory or the hold"
        )


def simulate(
    plant: Plant,
    law: Controller,
    trajectory: Trajectory,
    options: SimOptions | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    adapter: Adapter | None = None,
) -> RunLog:
    """Run ``law`` on ``plant`` along ``trajectory`` (settle, motion, hold). See the module doc.

    With an ``adapter`` the loop stops ``adapter.window`` seconds into the settle phase and
    hands it the samples the controller has received and the commands it gave; a controller and
    trajectory it returns take over ``adapter.latency`` seconds (simulated) later, blended in
    over ``adapter.blend`` seconds, all before the motion starts (:mod:`flexsim.sim.handover`; the
    record is the meta's ``adaptation``). An adapted run's log is the adapted one's: its
    duration, and the desired signals of the adapted trajectory and model throughout.

    Raises:
        ValueError: a trajectory that does not start and end at rest, or a bad option.
        SimulationUnstableError: the plant diverged (names the time window and the joint).
    """
    call0 = time.perf_counter()
    opt = options or SimOptions()
    T = plant.cycle
    delay = law.model.params.sensors.sensor_delay if opt.sensor_delay is None else opt.sensor_delay
    d = round(delay / T)
    n_settle, n_hold = round(opt.settle / T), round(opt.hold / T)
    n_nominal = n_settle + motion_cycles(trajectory.duration, T) + n_hold
    n = n_nominal
    phases = None
    if adapter is not None:
        phases = HandOverCycles.of(adapter, T, delay=d, n_settle=n_settle)
        n = n_settle + math.ceil(trajectory.duration * adapter.max_stretch / T) + 1 + n_hold
    check_memory(n, plant, f"{n * T:.4g} s of simulation")
    t = (np.arange(n, dtype=float) - n_settle) * T
    R, z, flat = reference_rows(
        law,
        trajectory,
        t,
        cycle=T,
        delay=d,
        midpoint_feedforward=opt.midpoint_feedforward,
        delay_matched=opt.delay_matched_reference,
    )
    G = np.ascontiguousarray(np.broadcast_to(law.gain_vector(), (n, GAINS.size)))
    noise = np.ascontiguousarray(opt.noise.draw(n)[:, :N_MEASUREMENT]) if opt.noise.any else None
    loop = ClosedLoop(plant, law, R, G, noise, d, compiled=opt.compiled_loop)
    if progress:
        progress(f"simulating {n * T:.2f} s ({n} cycles) of '{law.name}' on the {plant.name} plant")
    wall0 = time.perf_counter()
    used = law
    adaptation: dict[str, Any] | None = None
    n_used = n_nominal
    if adapter is not None and phases is not None:
        loop.run(0, phases.identify)
        h = hand_over(
            adapter,
            loop,
            law,
            trajectory,
            t,
            phases,
            n_settle=n_settle,
            n_hold=n_hold,
            n_nominal=n_nominal,
            midpoint_feedforward=opt.midpoint_feedforward,
            delay_matched=opt.delay_matched_reference,
        )
        adaptation, used, trajectory, n_used = h.record.as_dict(), h.law, h.trajectory, h.n_used
        if h.references is not None and h.gains is not None:
            loop.references[phases.switch : n_used] = h.references
            loop.gains[phases.switch : n_used] = h.gains
            assert h.z is not None and h.flat is not None
            z, flat = h.z, h.flat
        loop.run(phases.identify, n_used)
    else:
        loop.run(0, n)
    L = loop.log
    if n_used < n:
        plant.truncate(n_used)
        t, L = t[:n_used], L[:n_used]
        z = z[:, :n_used]
        flat = {k: v[:n_used] for k, v in flat.items()}
    plant.check(n_used)
    loop_s = time.perf_counter() - wall0
    out = _fields(plant, used, t, L, z, flat)
    qpos = out.pop("qpos", None)
    wall = time.perf_counter() - call0
    meta = {
        "plant": plant.describe(),
        "controller": used.describe(),
        "trajectory": trajectory.meta,
        "trajectory_duration_s": trajectory.duration,
        "cycle_s": T,
        "sensor_delay_s": d * T,
        "sensor_delay_cycles": d,
        "delay_matched_reference": opt.delay_matched_reference,
        "midpoint_feedforward": opt.midpoint_feedforward,
        "noise": asdict(opt.noise),
        "settle_s": n_settle * T,
        "hold_s": n_hold * T,
        # the whole call (references, equilibrium start, loop, results) and the loop alone
        "wall_s": wall,
        "realtime_factor": n_used * T / wall,
        "loop_s": loop_s,
        "loop_realtime_factor": n_used * T / loop_s,
        "compiled_loop": loop.compiled,
    }
    if adaptation is not None:
        meta["adaptation"] = adaptation
    log.info(
        "%s on %s: %.2f s simulated in %.2f s (%.1fx real time)",
        used.name,
        plant.name,
        n_used * T,
        wall,
        n_used * T / wall,
    )
    return RunLog(t, out, qpos, meta)


def _fields(
    plant: Plant,
    law: Controller,
    t: FloatArray,
    L: FloatArray,
    z: FloatArray,
    flat: dict[str, FloatArray],
) -> dict[str, FloatArray]:
    """The run log's fields: the plant's, the controller's log and the desired signals of the
    flat output ``z`` on ``law``'s model (eqs. 15-16)."""
    model = law.model
    out = plant.results(t)
    imu = model.imu(*z)
    _, tcp_des = model.kinematics.fk(z[0])
    out.update(
        Q_A_est=L[:, CONTROL_LOG["Q_A_est"]],
        dQ_A_est=L[:, CONTROL_LOG["dQ_A_est"]],
        u_motor=L[:, CONTROL_LOG["u_motor"]],
        q_A_des=z[0],
        tcp_des=tcp_des,
        a1_des=imu["a1"],
        a2_des=imu["a2"],
        Q_A_des=flat["Q_A"],
        dQ_A_des=flat["dQ_A"],
    )
    return out

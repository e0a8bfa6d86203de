"""Closed-loop simulation: a controller (:class:`Controller`) against a plant at the cycle.

Plants: :class:`MjcfPlant` (the "real robot", MuJoCo) and :class:`ReducedPlant` (the reduced
model of eqs. (12)-(14), RK4 over each cycle), with one interface. Per control cycle k
(t_k = k T, T = 400 us):

1. the controller gets the sample taken at t_(k-d) (d = sensor delay in cycles, default 1) plus
   optional seeded noise, and the reference row at t_k, and computes the drive command u_k;
2. the plant holds u_k (motor side, clipped to the torque limit) over [t_k, t_(k+1)) in its own
   substeps, and samples its sensors at t_k.

The sample at t_k does not depend on u_k: the link is behind the gear spring, so the motor torque
changes the rotor's acceleration only and the accelerometers on the links see it through the
spring, one step later (exact in both plants; MuJoCo's accelerometer of the first substep is
therefore the sample at t_k). The vectors crossing between plant, controller and the C loop have
named layouts (:mod:`flexsim.loop_interface`: SAMPLE, MEASUREMENT, REFERENCE, GAINS,
CONTROL_LOG), and the controller is anything with the :class:`Controller` protocol.

A run has a settle phase before the trajectory (holding its start) and a hold phase after it
(holding its end), so the start transient dies out and residual vibration is visible. It starts
from the static equilibrium of the plant with the motors at the controller's start reference
(springs pre-loaded by gravity), not from the undeformed pose.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import cached_property
from typing import Any, Protocol

import casadi as ca
import mujoco
import numpy as np
from numpy.typing import NDArray

from flexsim.codegen import BoundFunction, compile_function
from flexsim.errors import InputError
from flexsim.fastloop import LoopInputs, compiled_cycles
from flexsim.kinematics import Kinematics, UnreachableError
from flexsim.loop_interface import CONTROL_LOG, MEASUREMENT, REFERENCE, SAMPLE, Controller
from flexsim.mjcf import (
    Robot,
    SimulationUnstableError,
    bad_acceleration_count,
    diverged_dof,
    joint_of_dof,
    single_factorization_model,
)
from flexsim.reduced import ReducedModel
from flexsim.runlog import RunLog
from flexsim.statics import solve_equilibrium
from flexsim.stress import bending_stress
from flexsim.trajectory import Trajectory, TrajectoryFileError

__all__ = [
    "SAMPLE_LAYOUT",
    "Controller",
    "MjcfPlant",
    "Plant",
    "ReducedPlant",
    "SensorNoise",
    "SimOptions",
    "simulate",
]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())
FloatArray = NDArray[np.float64]

#: the sample vector, name -> slice (:data:`flexsim.loop_interface.SAMPLE`)
SAMPLE_LAYOUT = SAMPLE.slices
N_SAMPLE = SAMPLE.size
N_MEASUREMENT = MEASUREMENT.size
#: check the plant for divergence every this many cycles (10 ms)
CHECK_EVERY = 25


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
    #: run the control loop in C where the plant offers it (:mod:`flexsim.fastloop`); off: the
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


class Plant(Protocol):
    """What :func:`simulate` needs from a plant."""

    name: str
    cycle: float
    samples: FloatArray  # (n, 18) filled by step(k)
    ctrl: FloatArray  # (3,) the drive command buffer the controller writes (motor side)

    def start(self, n: int, q_M0: FloatArray) -> FloatArray:
        """Allocate logs for n cycles, go to the static equilibrium with the motors at q_M0,
        return the sample (18,) at that state."""
        ...

    def presample(self) -> FloatArray:
        """The sample at the current time (before the step); for a zero sensor delay."""
        ...

    def step(self, k: int) -> None:
        """Record cycle k (sample at t_k, truth) and advance one cycle under ``ctrl``."""
        ...

    def check(self, k: int) -> None:
        """Raise SimulationUnstableError if the run diverged before cycle k."""
        ...

    def truncate(self, n: int) -> None:
        """Keep the first n cycles of the logs (a run that ended before its allocation)."""
        ...

    def results(self, t: FloatArray) -> dict[str, FloatArray]:
        """Run-log fields (n, 3), bending moments (n, nodes) and optionally qpos."""
        ...

    def describe(self) -> dict[str, Any]: ...

    def compiled_loop(self, ctl: ca.Function, io: LoopInputs) -> Callable[[int, int], None] | None:
        """The loop of :func:`simulate` in C for cycles [k0, k1), after :meth:`start`, or None
        (then the Python loop runs). ``ctl`` is the controller step."""
        ...


# ---- the MJCF robot --------------------------------------------------------------------------
class MjcfPlant:
    """The MuJoCo robot of :mod:`flexsim.mjcf` under motor-torque commands."""

    name = "mjcf"

    def __init__(self, robot: Robot, *, record_qpos: bool = True) -> None:
        self.robot = robot
        # the same step with one factorisation instead of two (see the function)
        self.model = m = single_factorization_model(robot.model)
        self.cycle = float(robot.params.sensors.control_cycle)
        sub = self.cycle / m.opt.timestep
        if abs(sub - round(sub)) > 1e-6 or round(sub) < 1:
            raise InputError(
                f"the MJCF timestep {m.opt.timestep:g} s must divide the control "
                f"cycle {self.cycle:g} s"
            )
        self.substeps = round(sub)
        if m.nsensordata != N_SAMPLE:
            raise InputError(f"MJCF robot has {m.nsensordata} sensor values, expected {N_SAMPLE}")
        self.data = mujoco.MjData(m)
        self.record_qpos = record_qpos
        self.samples = np.zeros((0, N_SAMPLE))
        self.ctrl = self.data.ctrl  # a view of MuJoCo's memory: the controller writes it
        d = self.data
        self._views = (d.qpos, d.sensordata, d.qfrc_spring, d.site_xpos[robot.site_ids["tcp"]])

    def start(self, n: int, q_M0: FloatArray) -> FloatArray:
        m, d, r = self.model, self.data, self.robot
        mujoco.mj_resetData(m, d)
        r.set_pose(d, np.asarray(q_M0, dtype=float))
        qpos = solve_equilibrium(m, d, d.qpos.copy(), r.elastic_dofs)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self.samples = np.zeros((n, N_SAMPLE))
        self._spring = np.zeros((n, m.nv))
        self._tcp = np.zeros((n, 3))
        self._qpos = np.zeros((n, m.nq)) if self.record_qpos else None
        self._warn0 = bad_acceleration_count(d)
        return np.array(d.sensordata)

    def presample(self) -> FloatArray:
        mujoco.mj_forward(self.model, self.data)
        return np.array(self.data.sensordata)

    def step(self, k: int) -> None:
        m, d = self.model, self.data
        qpos, sensordata, spring, tcp = self._views
        if self._qpos is not None:
            self._qpos[k] = qpos
        mujoco.mj_step(m, d)  # its forward pass is at t_k: sensors, springs, sites
        self.samples[k] = sensordata
        self._spring[k] = spring
        self._tcp[k] = tcp
        if self.substeps > 1:
            mujoco.mj_step(m, d, self.substeps - 1)

    def check(self, k: int) -> None:
        dof = diverged_dof(self.data, self._warn0)
        if dof is None:
            return
        jname = joint_of_dof(self.model, dof)
        t1 = k * self.cycle
        raise SimulationUnstableError(
            f"MJCF simulation unstable between t = {t1 - CHECK_EVERY * self.cycle:.4f} s and "
            f"{t1:.4f} s (from the start of the settle phase) in joint '{jname}'"
        )

    def truncate(self, n: int) -> None:
        self.samples, self._spring, self._tcp = self.samples[:n], self._spring[:n], self._tcp[:n]
        if self._qpos is not None:
            self._qpos = self._qpos[:n]

    def results(self, t: FloatArray) -> dict[str, FloatArray]:
        r = self.robot
        S, P = self.samples, self._spring
        out = {k: S[:, s].copy() for k, s in SAMPLE_LAYOUT.items()}
        out["tcp"] = self._tcp.copy()
        try:
            out["q_A"] = r.kinematics.ik(self._tcp)
        except UnreachableError as e:
            raise SimulationUnstableError(
                f"the TCP left the workspace at t = {t[e.index]:.4f} s: {e}"
            ) from None
        out["Q_A_true"] = P[:, r.gear_dofs].copy()
        b1y, b1z = r.beam_dofs(0, "bend_y"), r.beam_dofs(0, "bend_z")
        b2y, b2z = r.beam_dofs(1, "bend_y"), r.beam_dofs(1, "bend_z")
        out["bending_moment"] = P[:, np.concatenate([b1y, b2y])].copy()
        out["bending_moment_out"] = P[:, np.concatenate([b1z, b2z])].copy()
        roots = np.stack([P[:, b1z[0]], P[:, b1y[0]], P[:, b2y[0]]], axis=1)
        out["sigma_b"] = bending_stress(roots, r.params.tube)
        if self._qpos is not None:
            out["qpos"] = self._qpos.copy()
        return out

    def compiled_loop(self, ctl: ca.Function, io: LoopInputs) -> Callable[[int, int], None] | None:
        d = self.data
        return compiled_cycles(
            ctl,
            self.model,
            d,
            io,
            substeps=self.substeps,
            views={
                "sensordata": d.sensordata,
                "spring": d.qfrc_spring,
                "tcp": d.site_xpos[self.robot.site_ids["tcp"]],
                "qpos": d.qpos,
            },
            logs={"S": self.samples, "P": self._spring, "TCP": self._tcp, "Q": self._qpos},
        )

    def describe(self) -> dict[str, Any]:
        o = self.robot.options
        return {
            "plant": "mjcf",
            "segments": o.segments,
            "torsion": o.torsion,
            "timestep_s": self.model.opt.timestep,
            "substeps": self.substeps,
            "integrator": o.integrator,
            "single_factorization": self.model is not self.robot.model,
            "nv": self.model.nv,
            "params_digest": self.robot.params.digest(),
        }


# ---- the reduced model -----------------------------------------------------------------------
class ReducedPlant:
    """The reduced model of eqs. (12)-(14) as a plant: classical RK4, ``substeps`` per cycle,
    compiled once (the cycle map x_k, u_k -> sample at t_k, x_(k+1)).

    With the beam model (``reduced.beam_compliance``) the link angles follow eq. (15') and the
    IMUs read the rigid kinematics at them: the elbow's quasi-static sideways offset, which the
    controller's references predict for the real robot, is not in this plant's elbow sensor, so
    AC's torque loop sees it as an error (0.18 m/s^2 peak at the TCP on the fig.-6 line, against
    2e-4 with the lumped model; the feed-forward alone stays exact)."""

    name = "reduced"

    def __init__(self, model: ReducedModel, *, substeps: int = 4) -> None:
        if substeps < 1:
            raise InputError(f"substeps must be >= 1, got {substeps}")
        self.model = model
        self.cycle = float(model.params.sensors.control_cycle)
        self.substeps = substeps
        self.samples = np.zeros((0, N_SAMPLE))
        self._x = np.zeros((0, 12))
        self.ctrl = self._bound.inputs[1]

    @cached_property
    def cycle_function(self) -> ca.Function:
        m = self.model
        f = m.functions["rhs"]
        x = ca.SX.sym("x", 12)
        u_motor = ca.SX.sym("u_motor", 3)
        lim = ca.DM(m.params.limits.Q_M_motor)
        Q_M = ca.fmin(ca.fmax(u_motor, -lim), lim) * ca.DM(m.params.drives.gear_ratio)
        h = self.cycle / self.substeps
        xk = x
        for _ in range(self.substeps):
            k1 = f(xk, Q_M)
            k2 = f(xk + 0.5 * h * k1, Q_M)
            k3 = f(xk + 0.5 * h * k2, Q_M)
            k4 = f(xk + h * k3, Q_M)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ddq_A = f(x, ca.DM.zeros(3))[9:12]  # link acceleration does not depend on Q_M
        # the rigid kinematics: the beams' quasi-static deflection of the beam model has no
        # dynamics of its own, and its second derivative at the elbow would follow the motor
        # torque at once (through the snap), a feedback path the real, massive beams do not have
        imu = m.functions["imu"](x[6:9], x[9:12], ddq_A)
        sample = ca.vertcat(x[0:3], x[3:6], imu[2], imu[3], imu[4], imu[5])
        return ca.Function(
            "reduced_cycle", [x, u_motor], [sample, xk], ["x", "u_motor"], ["sample", "x_next"]
        )

    @cached_property
    def _bound(self) -> BoundFunction:
        # compiled once per model (code generation alone takes ~0.1 s), fresh buffers per plant
        m = self.model

        def build() -> ca.Function:
            return compile_function(self.cycle_function, enabled=m.compiled)

        return BoundFunction(m.derived(("reduced_cycle", self.cycle, self.substeps), build))

    def static_link_angles(self, q_M0: FloatArray) -> FloatArray:
        """q_A with K (q_M0 - q_A) + Q_G,A(q_A) = 0 (Newton, numeric Jacobian)."""
        m = self.model
        q = np.array(q_M0, dtype=float)
        for _ in range(50):
            r = m.K_spring @ (q_M0 - q) + m.gravity_torque(q)
            if np.max(np.abs(r)) < 1e-10:
                return q
            J = np.empty((3, 3))
            for j in range(3):
                e = np.zeros(3)
                e[j] = 1e-7
                J[:, j] = (m.K_spring @ (q_M0 - q - e) + m.gravity_torque(q + e) - r) / 1e-7
            q = q - np.linalg.solve(J, r)
        raise SimulationUnstableError(
            f"no static equilibrium of the reduced model at q_M = {np.asarray(q_M0).tolist()}"
        )

    def start(self, n: int, q_M0: FloatArray) -> FloatArray:
        q_M0 = np.asarray(q_M0, dtype=float)
        b = self._bound
        b.inputs[0][:] = np.concatenate(
            [q_M0, np.zeros(3), self.static_link_angles(q_M0), np.zeros(3)]
        )
        self.samples = np.zeros((n, N_SAMPLE))
        self._x = np.zeros((n, 12))
        return self.presample()

    def presample(self) -> FloatArray:
        b = self._bound
        u = b.inputs[1].copy()
        b()  # the sample does not depend on the command
        b.inputs[1][:] = u
        return b.outputs[0].copy()

    def step(self, k: int) -> None:
        b = self._bound
        x_in = b.inputs[0]
        self._x[k] = x_in
        b()
        self.samples[k] = b.outputs[0]
        x_in[:] = b.outputs[1]

    def check(self, k: int) -> None:
        x = self._bound.inputs[0]
        if np.all(np.isfinite(x)) and np.max(np.abs(x[[3, 4, 5, 9, 10, 11]])) < 1e4:
            return
        t1 = k * self.cycle
        raise SimulationUnstableError(
            f"reduced-model simulation unstable between t = {t1 - CHECK_EVERY * self.cycle:.4f}"
            f" s and {t1:.4f} s (from the start of the settle phase)"
        )

    def truncate(self, n: int) -> None:
        self.samples, self._x = self.samples[:n], self._x[:n]

    def results(self, t: FloatArray) -> dict[str, FloatArray]:
        m = self.model
        X = self._x
        S = self.samples
        out = {k: S[:, s].copy() for k, s in SAMPLE_LAYOUT.items()}
        out["q_A"] = X[:, 6:9].copy()
        _, out["tcp"] = m.kinematics.fk(X[:, 6:9])
        out["Q_A_true"] = np.asarray(m.functions["Q_A_state"].map(len(X))(X.T)).T
        out["sigma_b"] = bending_stress(out["Q_A_true"], m.params.tube)
        out["bending_moment"] = np.zeros((len(X), 0))
        out["bending_moment_out"] = np.zeros((len(X), 0))
        return out

    def compiled_loop(self, ctl: ca.Function, io: LoopInputs) -> None:
        return None  # its cycle map is compiled already; the loop around it stays in Python

    def describe(self) -> dict[str, Any]:
        return {
            "plant": "reduced",
            "integrator": "rk4",
            "substeps": self.substeps,
            "K": self.model.K_spring.tolist(),
            "beam_compliance": self.model.beam_compliance,
            "params_digest": self.model.params.digest(),
        }


# ---- the loop --------------------------------------------------------------------------------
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


def _references(
    law: Controller, trajectory: Trajectory, t: FloatArray, opt: SimOptions, d: int, T: float
) -> tuple[FloatArray, FloatArray, dict[str, FloatArray]]:
    """The reference rows of ``law`` along ``trajectory`` at the cycle times t (from the start
    of the motion), with the flat output z and its flat map (see :func:`simulate`)."""
    model = law.model
    kin: Kinematics | None = model.kinematics
    try:
        trajectory.check_chain(kin)
    except TrajectoryFileError as e:  # a PCTOM plan for other link lengths: use its samples
        log.warning("%s; between the samples the trajectory is interpolated", e)
        kin = None
    z = trajectory.flat_output_at(t + trajectory.t[0], kinematics=kin)
    flat = model.flat_outputs(z)
    R = law.references(z, flat)
    if opt.midpoint_feedforward:
        # the drive holds u_k over [t_k, t_k + T): its best constant is the mean of u_ref
        # there, which is u_ref(t_k + T/2) to O(T^2); at t_k it would lag by half a cycle
        zm = trajectory.flat_output_at(t + 0.5 * T + trajectory.t[0], kinematics=kin)
        R[:, REFERENCE["u_ref"]] = law.feedforward(zm, model.flat_outputs(zm))
    if opt.delay_matched_reference and d > 0:
        # feedback compares the sample from t_(k-d) with the reference at t_(k-d), so a perfectly
        # tracked motion gives zero error; the feed-forward u_ref stays the current one
        fb = REFERENCE["u_ref"].start  # the feedback part comes before the feed-forward
        R = np.concatenate(
            [np.vstack([np.repeat(R[:1, :fb], d, 0), R[:-d, :fb]]), R[:, fb:]], axis=1
        )
    return np.ascontiguousarray(R), z, flat


@dataclass(frozen=True)
class Adaptation:
    """What an :class:`Adapter` gives back: the re-armed controller and its trajectory (both
    None: keep the nominal ones) and a record for the run's meta (``adaptation``)."""

    law: Controller | None
    trajectory: Trajectory | None
    record: dict[str, Any]


class Adapter(Protocol):
    """Called once in the settle phase with what the controller measured and commanded
    (:func:`simulate`); :class:`flexsim.adaptive.PayloadAdapter` is one."""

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
    hands it the samples the controller has received (with their noise) and the commands it
    gave; if it returns a controller and trajectory, those take over ``adapter.latency``
    seconds (simulated) later, blended in over ``adapter.blend`` seconds, all before the
    motion starts. The compiled step is the nominal controller's: the new one enters through
    its runtime parameters (gains, lumped masses) and reference rows. If it returns none (a
    failed identification or re-plan) the nominal ones run and the record says why
    (``fell_back``). The run is deterministic: the wall time the adaptation took (with the
    reference rows) is recorded (``total_s``), and where it exceeds the modelled latency by
    ``late_s``, a real robot would wait that much longer at rest before the motion. An adapted
    run's log is the adapted one's: its duration, and the desired signals of the adapted
    trajectory and model throughout.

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
    n_motion = math.ceil(trajectory.duration / T - 1e-9) + 1
    n = n_settle + n_motion + n_hold
    k_id = k_switch = k_blended = 0
    if adapter is not None:
        k_id = round(adapter.window / T)
        k_switch = k_id + math.ceil(adapter.latency / T - 1e-9)
        k_blended = k_switch + round(adapter.blend / T)
        if k_id <= d or k_blended >= n_settle:
            raise InputError(
                f"the adaptation needs a settle phase longer than its window, "
                f"latency and blend ({adapter.window:g} + {adapter.latency:g} + "
                f"{adapter.blend:g} s), got {n_settle * T:g} s"
            )
        n = n_settle + math.ceil(trajectory.duration * adapter.max_stretch / T) + 1 + n_hold
    check_memory(n, plant, f"{n * T:.4g} s of simulation")
    t = (np.arange(n, dtype=float) - n_settle) * T
    R, z, flat = _references(law, trajectory, t, opt, d, T)
    step = law.bound_step()
    y_in, r_in, g_in, xf_in = step.inputs
    g_in[:] = law.gain_vector()
    y0 = plant.start(n, R[0, 0:3])
    y_in[:] = y0[:N_MEASUREMENT]
    r_in[:] = R[0]
    step()
    xf_in[:] = law.filter_state(step.outputs[1][CONTROL_LOG["Q_A_est"]])
    step.bind_output(0, plant.ctrl)  # the command goes straight into the plant
    log_out, xf_out = step.outputs[1], step.outputs[2]
    noise = np.ascontiguousarray(opt.noise.draw(n)[:, :N_MEASUREMENT]) if opt.noise.any else None
    L = np.zeros((n, CONTROL_LOG.size))
    S = plant.samples
    if progress:
        progress(f"simulating {n * T:.2f} s ({n} cycles) of '{law.name}' on the {plant.name} plant")
    cycles = None
    if opt.compiled_loop and law.model.compiled:
        io = LoopInputs(d, R, noise, y0, step.inputs, step.outputs, L)
        cycles = plant.compiled_loop(law.step_function, io)

    def run(k_start: int, k_end: int) -> None:
        if cycles is not None:  # the same loop in C (flexsim.fastloop; identical results)
            for k0 in range(k_start, k_end, CHECK_EVERY):
                k1 = min(k0 + CHECK_EVERY, k_end)
                cycles(k0, k1)
                plant.check(k1)
            return
        for k in range(k_start, k_end):
            if d == 0:
                y_in[:] = plant.presample()[:N_MEASUREMENT]
            elif k >= d:
                y_in[:] = S[k - d, :N_MEASUREMENT]
            else:
                y_in[:] = y0[:N_MEASUREMENT]
            if noise is not None:
                y_in[:] += noise[k]
            r_in[:] = R[k]
            step()
            xf_in[:] = xf_out
            L[k] = log_out
            plant.step(k)
            if k % CHECK_EVERY == CHECK_EVERY - 1:
                plant.check(k + 1)

    wall0 = time.perf_counter()
    used = law
    adaptation: dict[str, Any] | None = None
    n_used = n_settle + n_motion + n_hold
    if adapter is not None:
        run(0, k_id)
        got = k_id - d  # the samples the controller has received (t_0 .. t_(got-1))
        # the sample from t_j reached the controller at cycle j + d, with that cycle's noise
        meas = S[:got, :N_MEASUREMENT] + (noise[d : got + d] if noise is not None else 0.0)
        call = time.perf_counter()
        res = adapter(
            meas[:, MEASUREMENT["q_M"]],
            meas[:, MEASUREMENT["dq_M"]],
            L[:got, CONTROL_LOG["u_motor"]],
            T,
        )
        adaptation = {
            **res.record,
            "t_e_nominal": trajectory.duration,
            "identify_at_s": float(t[k_id]),
            "switch_at_s": float(t[k_switch]),
        }
        new_rows = None
        if res.law is not None and res.trajectory is not None:
            n_new = n_settle + math.ceil(res.trajectory.duration / T - 1e-9) + 1 + n_hold
            if n_new > n:
                raise InputError(
                    f"the adapted trajectory ({res.trajectory.duration:.4g} s) is "
                    "longer than the adapter's max_stretch allows"
                )
            ref0 = time.perf_counter()
            new_rows = _references(res.law, res.trajectory, t[:n_new], opt, d, T)
            adaptation["references_s"] = time.perf_counter() - ref0
        total = time.perf_counter() - call  # as a real-time controller would spend it
        adaptation.update(total_s=total, latency_s=adapter.latency, budget_s=adapter.budget)
        if total > adapter.latency:
            adaptation["late_s"] = total - adapter.latency
            log.warning(
                "the adaptation took %.3f s, %.3f s more than its modelled latency of "
                "%g s: a real robot would wait that much longer before the motion",
                total,
                total - adapter.latency,
                adapter.latency,
            )
        if new_rows is None:
            adaptation.update(fell_back=True, t_e_adapted=trajectory.duration)
        else:
            assert res.law is not None and res.trajectory is not None
            used, trajectory = res.law, res.trajectory
            R_new, z, flat = new_rows
            n_used = len(R_new)
            # a quintic smooth step from the nominal to the new references and parameters
            s = np.linspace(0.0, 1.0, k_blended - k_switch + 1)[1:, None]
            s = s**3 * (10 - 15 * s + 6 * s**2)
            blend = slice(k_switch, k_blended)
            R[blend] = (1 - s) * R[blend] + s * R_new[blend]
            R[k_blended:n_used] = R_new[k_blended:]
            g_old, g_new = g_in.copy(), used.gain_vector()
            adaptation.update(
                fell_back=False, t_e_adapted=trajectory.duration, blend_s=(k_blended - k_switch) * T
            )
        run(k_id, k_switch)
        if adaptation["fell_back"]:
            run(k_switch, n_used)
        else:
            for j, k in enumerate(range(k_switch, k_blended)):
                g_in[:] = (1 - s[j, 0]) * g_old + s[j, 0] * g_new
                run(k, k + 1)
            g_in[:] = g_new
            run(k_blended, n_used)
    else:
        run(0, n)
    if n_used < n:
        plant.truncate(n_used)
        t, L = t[:n_used], L[:n_used]
        z = z[:, :n_used]
        flat = {k: v[:n_used] for k, v in flat.items()}
    plant.check(n_used)
    loop = time.perf_counter() - wall0
    n = n_used
    U, QE, DQE = (L[:, CONTROL_LOG[f]] for f in ("u_motor", "Q_A_est", "dQ_A_est"))

    model = used.model
    out = plant.results(t)
    qpos = out.pop("qpos", None)
    imu = model.imu(*z)
    _, tcp_des = model.kinematics.fk(z[0])
    out.update(
        Q_A_est=QE,
        dQ_A_est=DQE,
        u_motor=U,
        q_A_des=z[0],
        tcp_des=tcp_des,
        a1_des=imu["a1"],
        a2_des=imu["a2"],
        Q_A_des=flat["Q_A"],
        dQ_A_des=flat["dQ_A"],
    )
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
        "wall_s": (wall := time.perf_counter() - call0),
        "realtime_factor": n * T / wall,
        "loop_s": loop,
        "loop_realtime_factor": n * T / loop,
        "compiled_loop": cycles is not None,
    }
    if adaptation is not None:
        meta["adaptation"] = adaptation
    log.info(
        "%s on %s: %.2f s simulated in %.2f s (%.1fx real time)",
        used.name,
        plant.name,
        n * T,
        wall,
        n * T / wall,
    )
    return RunLog(t, out, qpos, meta)

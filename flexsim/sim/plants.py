"""The plants of the closed loop (:func:`flexsim.sim.simulation.simulate`), with one interface
(:class:`Plant`): :class:`MjcfPlant`, the "real robot" (MuJoCo), and :class:`ReducedPlant`, the
reduced model of eqs. (12)-(14), RK4 over each cycle.

Per control cycle k a plant holds the drive command (motor side, clipped to the torque limit)
over [t_k, t_(k+1)) in its own substeps and samples its sensors at t_k (the :data:`SAMPLE`
layout of :mod:`flexsim.sim.loop_interface`). The sample at t_k does not depend on the command of
cycle k: the link is behind the gear spring, so the motor torque changes the rotor's
acceleration only and the accelerometers on the links see it through the spring, one step later
(exact in both plants; MuJoCo's accelerometer of the first substep is therefore the sample at
t_k). A plant starts from its static equilibrium with the motors at the controller's start
reference (springs pre-loaded by gravity), not from the undeformed pose.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property
from typing import Any, Protocol

import casadi as ca
import mujoco
import numpy as np
from numpy.typing import NDArray

from flexsim.codegen.library import BoundFunction, compile_function
from flexsim.infra.errors import InputError, SimulationUnstableError
from flexsim.model.kinematics import UnreachableError
from flexsim.model.mjcf import (
    Robot,
    bad_acceleration_count,
    diverged_dof,
    joint_of_dof,
    single_factorization_model,
)
from flexsim.model.reduced import ReducedModel
from flexsim.model.statics import solve_equilibrium
from flexsim.model.stress import bending_stress
from flexsim.sim.fastloop import LoopInputs, compiled_cycles
from flexsim.sim.loop_interface import SAMPLE

__all__ = ["CHECK_EVERY", "SAMPLE_LAYOUT", "MjcfPlant", "Plant", "ReducedPlant"]

FloatArray = NDArray[np.float64]

#: the sample vector, name -> slice (:data:`flexsim.sim.loop_interface.SAMPLE`)
SAMPLE_LAYOUT = SAMPLE.slices
N_SAMPLE = SAMPLE.size
#: the loop checks the plant for divergence every this many cycles (10 ms)
CHECK_EVERY = 25


class Plant(Protocol):
    """What :func:`flexsim.sim.simulation.simulate` needs from a plant."""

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
        """The loop of :func:`flexsim.sim.simulation.simulate` in C for cycles [k0, k1), after
        :meth:`start`, or None (then the Python loop runs). ``ctl`` is the controller step."""
        ...


# ---- the MJCF robot --------------------------------------------------------------------------
class MjcfPlant:
    """The MuJoCo robot of :mod:`flexsim.model.mjcf` under motor-torque commands."""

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

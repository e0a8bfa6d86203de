"""Vibration modes of the MJCF robot along a path: motors locked, and in closed loop.

**Locked motors.** At a pose the motors are held at the angles the controller commands at rest
there (q_M of eq. 15 for the flat output at rest, so the TCP sags onto the path), the elastic
dofs (gear springs, beam hinges) are at their gravity equilibrium (:mod:`flexsim.model.statics`),
and

    M_e x'' + D_e x' + K_e x = 0

over the elastic dofs, with M_e from ``mj_fullM``, K_e the tangent stiffness (springs and
gravity's geometric stiffness) and D_e the joint damping. Frequencies and mode shapes are those
of the undamped problem (``scipy.linalg.eigh``); the damping ratio is the modal one,
zeta = phi^T D_e phi / (2 omega) for a mass-normalised phi, exact for the stiffness-proportional
damping of this robot (D = beta K_spring) up to gravity's part of K_e.

**Closed loop.** The simulator's discrete loop (:mod:`flexsim.sim.simulation`) linearised about the
same rest pose: MuJoCo's one-cycle transition x_(k+1) = A x_k + B u_k and sensor map y_k = C x_k
(``mujoco.mjd_transitionFD`` of the model the simulator steps), the sensor delay as d buffered
samples, and the controller's compiled step (eq. 17 with the eq.-20 estimate and the dQ_A filter)
differentiated by CasADi. The eigenvalues lambda of the augmented map give s = ln(lambda) / T, the
frequency |s| / 2 pi and the damping ratio -Re(s) / |s|.

**Labels.** A mode moves the TCP by dx = J_tcp phi (``mj_jacSite``). Its out-of-plane share is
|n . dx|^2 / |dx|^2 with n the normal of the arm plane (the vertical plane through axis 1 and
the TCP); a mode is "out-of-plane" when that share exceeds 1/2. Its TCP share is its part of the
TCP's static compliance, |dx|^2 / omega^2 for phi with unit modal mass, over the sum of all
modes listed (locked) or all oscillating closed-loop modes (closed loop): how much of a slow
TCP load each mode carries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import mujoco
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.model.mjcf import Robot, single_factorization_model
from flexsim.model.reduced import ReducedModel
from flexsim.model.statics import mass_matrix, solve_equilibrium, static_residual, tangent_stiffness
from flexsim.sim.loop_interface import CONTROL_LOG, MEASUREMENT, Controller

__all__ = [
    "Mode",
    "PoseModes",
    "closed_loop_modes",
    "linear_modes",
    "locked_modes",
    "modes_along_path",
    "plane_normal",
    "rest_pose",
    "tcp_jacobian",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: a mode is labelled out-of-plane when more than this share of its TCP motion is out of plane
OUT_OF_PLANE = 0.5
#: closed-loop eigenvalues below this frequency are treated as non-oscillating [Hz]
MIN_FREQUENCY_HZ = 0.2


@dataclass(frozen=True)
class Mode:
    """One vibration mode: natural frequency, damping ratio and what it does at the TCP."""

    frequency_hz: float
    damping_ratio: float
    out_of_plane: float  # share of the TCP motion perpendicular to the arm plane (0..1)
    tcp_share: float  # share of the TCP's static compliance (0..1), see the module doc

    @property
    def label(self) -> str:
        return "out-of-plane" if self.out_of_plane > OUT_OF_PLANE else "in-plane"

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "label": self.label}


@dataclass(frozen=True)
class PoseModes:
    """The modes at one pose of the path."""

    sigma: float
    q_A: FloatArray  # the pose's link angles [rad]
    locked: tuple[Mode, ...]
    closed_loop: tuple[Mode, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {
            "sigma": self.sigma,
            "q_A": np.asarray(self.q_A).tolist(),
            "locked": [m.as_dict() for m in self.locked],
            "closed_loop": [m.as_dict() for m in self.closed_loop],
        }


def plane_normal(q_A: FloatArray) -> FloatArray:
    """Unit normal of the arm plane (vertical, through axis 1) at link angles q_A."""
    return np.array([-np.sin(q_A[0]), np.cos(q_A[0]), 0.0])


def tcp_jacobian(robot: Robot, data: mujoco.MjData) -> FloatArray:
    jacp = np.zeros((3, robot.model.nv))
    mujoco.mj_jacSite(robot.model, data, jacp, None, robot.site_ids["tcp"])
    return jacp


def _labels(dx: ComplexArray, n: FloatArray, weight: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(out-of-plane share, TCP share) of modes with TCP motions dx (3, k) and weights (k,)."""
    mag = np.sum(np.abs(dx) ** 2, axis=0)
    oop = np.abs(n @ dx) ** 2 / np.maximum(mag, 1e-300)
    c = mag * weight
    return oop, c / max(float(np.sum(c)), 1e-300)


def rest_pose(
    robot: Robot, model: ReducedModel, q_A: FloatArray, data: mujoco.MjData
) -> FloatArray:
    """qpos at rest at link angles q_A: motors at the controller's rest reference q_M (eq. 15,
    gravity sag compensated), elastic dofs at their gravity equilibrium; ``data`` is left there."""
    q_M = model.static_state(np.asarray(q_A, dtype=float))[0:3]
    robot.set_pose(data, q_M)
    return solve_equilibrium(robot.model, data, np.array(data.qpos), robot.elastic_dofs)


def linear_modes(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: FloatArray,
    free: NDArray[np.int_],
    jacobian: FloatArray,
    normal: FloatArray,
    *,
    n_modes: int = 8,
) -> tuple[Mode, ...]:
    """The ``n_modes`` lowest modes of any MuJoCo model about the static state ``qpos`` over the
    dofs ``free`` (the others held): undamped frequencies and shapes, modal damping ratios, and
    labels from the point motion ``jacobian`` (3, nv) and the plane ``normal`` (module doc)."""
    K = tangent_stiffness(model, data, qpos, free)
    static_residual(model, data, qpos)
    M = mass_matrix(model, data)[np.ix_(free, free)]
    w2, V = scipy.linalg.eigh(0.5 * (K + K.T), M)  # mass-normalised columns
    w = np.sqrt(np.clip(w2, 1e-12, None))
    zeta = np.einsum("ik,i,ik->k", V, model.dof_damping[free], V) / (2.0 * w)
    oop, share = _labels(jacobian[:, free] @ V, normal, 1.0 / w2.clip(1e-12))
    k = min(n_modes, len(w))
    return tuple(
        Mode(float(w[i] / (2 * np.pi)), float(zeta[i]), float(oop[i]), float(share[i]))
        for i in range(k)
    )


def locked_modes(
    robot: Robot, model: ReducedModel, q_A: FloatArray, *, n_modes: int = 8
) -> tuple[Mode, ...]:
    """The ``n_modes`` lowest modes with the motors locked at the rest pose of ``q_A``."""
    data = mujoco.MjData(robot.model)
    qpos = rest_pose(robot, model, q_A, data)
    J = tcp_jacobian(robot, data)
    normal = plane_normal(np.asarray(q_A, dtype=float))
    return linear_modes(robot.model, data, qpos, robot.elastic_dofs, J, normal, n_modes=n_modes)


def _cycle_transition(
    robot: Robot, data: mujoco.MjData, cycle: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(A, B, C) of one control cycle of the simulator's model at the state in ``data``: the
    tangent state (dqpos, qvel), the motor command (motor side), the sensors at the cycle start."""
    m = single_factorization_model(robot.model)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.ctrl[:] = data.qpos, data.qvel, data.ctrl
    mujoco.mj_forward(m, d)
    nx = 2 * m.nv + m.na
    A = np.zeros((nx, nx))
    B = np.zeros((nx, m.nu))
    C = np.zeros((m.nsensordata, nx))
    D = np.zeros((m.nsensordata, m.nu))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, A, B, C, D)
    n = round(cycle / m.opt.timestep)
    if n < 1 or abs(n * m.opt.timestep - cycle) > 1e-9:
        raise InputError(f"the timestep {m.opt.timestep:g} s must divide the cycle {cycle:g} s")
    Ac, Bc = np.eye(nx), np.zeros((nx, m.nu))
    for _ in range(n):
        Ac, Bc = A @ Ac, A @ Bc + B
    return Ac, Bc, C


def closed_loop_modes(
    robot: Robot,
    law: Controller,
    q_A: FloatArray,
    *,
    sensor_delay: float | None = None,
    max_frequency_hz: float = 60.0,
) -> tuple[Mode, ...]:
    """Oscillating modes (0.2 Hz < f <= ``max_frequency_hz``) of the linearised closed loop at
    the rest pose of ``q_A``: the MJCF robot, the sensor delay (default the parameter file's,
    rounded to whole cycles) and ``law`` regulating that pose. See the module doc."""
    model = law.model
    qa = np.asarray(q_A, dtype=float)
    T = float(model.params.sensors.control_cycle)
    delay = model.params.sensors.sensor_delay if sensor_delay is None else sensor_delay
    nd = round(delay / T)
    m = robot.model
    data = mujoco.MjData(m)
    rest_pose(robot, model, qa, data)
    # the command that holds the rotors still: the drive torque against the gear springs
    r = static_residual(m, data, np.array(data.qpos))
    gear = np.asarray(model.params.drives.gear_ratio, dtype=float)
    data.ctrl[:] = -r[robot.motor_dofs] / gear
    mujoco.mj_forward(m, data)
    A, B, C = _cycle_transition(robot, data, T)
    ny = MEASUREMENT.size
    C = C[:ny]
    # the controller at its operating point: the rest sample and the rest reference
    z = np.zeros((5, 1, 3))
    z[0, 0] = qa
    ref = law.references(z, model.flat_outputs(z))[0]
    y0 = np.array(data.sensordata[:ny])
    f = law.step_function
    y, xf = ca.SX.sym("y", ny), ca.SX.sym("xf", f.size1_in(3))
    u, _, xf_next = f(y, ca.DM(ref), ca.DM(law.gain_vector()), xf)
    log0 = np.asarray(f(y0, ref, law.gain_vector(), np.zeros(f.size1_in(3)))[1]).ravel()
    xf0 = law.filter_state(
        log0[CONTROL_LOG["Q_A_est"]]
    )  # the filter at rest on the rest estimate Q_A,est
    jac = ca.Function(
        "loop_jacobians",
        [y, xf],
        [ca.jacobian(u, y), ca.jacobian(u, xf), ca.jacobian(xf_next, y), ca.jacobian(xf_next, xf)],
    )
    Fy, Fx, Gy, Gx = (np.asarray(v) for v in jac(y0, xf0))
    nx, nf = A.shape[0], Fx.shape[1]
    # state (x, y_(k-1) .. y_(k-d), x_f); u_k uses y_(k-d) (or y_k = C x_k without delay)
    n = nx + nd * ny + nf
    M = np.zeros((n, n))
    if nd == 0:
        Uy = Fy @ C
        M[:nx, :nx] = A + B @ Uy
        M[:nx, nx:] = B @ Fx
        M[nx:, :nx] = Gy @ C
        M[nx:, nx:] = Gx
    else:
        last = slice(nx + (nd - 1) * ny, nx + nd * ny)
        fcols = slice(nx + nd * ny, n)
        M[:nx, :nx] = A
        M[:nx, last] = B @ Fy
        M[:nx, fcols] = B @ Fx
        M[nx : nx + ny, :nx] = C  # y_(k-1) at k+1 is y_k
        for j in range(1, nd):
            M[nx + j * ny : nx + (j + 1) * ny, nx + (j - 1) * ny : nx + j * ny] = np.eye(ny)
        M[fcols, last] = Gy
        M[fcols, fcols] = Gx
    lam, W = np.linalg.eig(M)
    # the filter's own poles stay (almost) where they are on an axis whose K_DQ is (almost) 0:
    # nothing feeds its state back, they are not modes of the robot
    own = np.linalg.eigvals(Gx) if nf else np.zeros(0)
    robot_mode = np.array([np.min(np.abs(own - v), initial=np.inf) > 1e-4 * abs(v) for v in lam])
    with np.errstate(divide="ignore", invalid="ignore"):  # lam = 0: the delay line's poles
        s = np.log(lam.astype(complex)) / T
    fr = np.abs(s) / (2 * np.pi)
    keep = np.flatnonzero((s.imag > 0) & (fr > MIN_FREQUENCY_HZ) & np.isfinite(fr) & robot_mode)
    keep = keep[np.argsort(fr[keep])]
    nv = m.nv
    J = tcp_jacobian(robot, data)
    Mq = mass_matrix(m, data)
    dx = J @ W[:nv, keep]
    modal_mass = np.real(np.einsum("ik,ij,jk->k", W[:nv, keep].conj(), Mq, W[:nv, keep]))
    w = 2 * np.pi * fr[keep]
    oop, share = _labels(dx, plane_normal(qa), 1.0 / np.maximum(modal_mass * w**2, 1e-300))
    out = []
    for j, i in enumerate(keep):
        if fr[i] <= max_frequency_hz:
            out.append(
                Mode(float(fr[i]), float(-s[i].real / abs(s[i])), float(oop[j]), float(share[j]))
            )
    return tuple(out)


def modes_along_path(
    robot: Robot,
    model: ReducedModel,
    sigmas: Sequence[float],
    *,
    law: Controller | None = None,
    sensor_delay: float | None = None,
    n_modes: int = 8,
    max_frequency_hz: float = 60.0,
) -> list[PoseModes]:
    """Locked-motor modes (and closed-loop ones with ``law``) at poses sigma of the configured
    straight line (the IK of r(sigma), eq. 32)."""
    p = model.params
    out = []
    for s in sigmas:
        if not 0.0 <= s <= 1.0:
            raise InputError(f"sigma must be in [0, 1], got {s}")
        q = model.kinematics.ik(p.path.start + (p.path.end - p.path.start) * float(s))
        cl: tuple[Mode, ...] = ()
        if law is not None:
            cl = closed_loop_modes(
                robot, law, q, sensor_delay=sensor_delay, max_frequency_hz=max_frequency_hz
            )
        out.append(PoseModes(float(s), q, locked_modes(robot, model, q, n_modes=n_modes), cl))
    return out

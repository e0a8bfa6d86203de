"""Identify the reduced model's stiffness matrix K (eq. 14) from the MJCF robot, and check the pair.

Method (``flexsim identify``), at several poses along the paper's path:

1. Lock the motors at q_M = IK(r(sigma)) and find the static equilibrium under gravity.
2. For each axis j apply the d'Alembert load of a rigid unit acceleration of axis j (every body
   pushed with m a and I alpha of that rigid motion, i.e. the load pattern the arm feels when
   axis j accelerates), once with + and once with - sign, and find the equilibria again.
3. Read the link angles q_A (analytic IK of the real TCP) and the gear spring torques Q_A; the
   central differences give dQ_A = -K dq_A for three independent load cases, so
   K = -dQ_A dq_A^-1 (symmetrised), averaged over the poses; the spread is reported.
4. Axis 1 (out of plane) is decoupled from axes 2 and 3 in M_A and in K. Its static value
   under-predicts the arm's first out-of-plane frequency by 3-10 % (the reduced model carries
   the elbow housing at the rigid radius, while in the mode it moves less than the TCP), so K11
   is taken modally instead: K11 = M_A,11 (2 pi f)^2 with f the MJCF out-of-plane frequency,
   averaged over the poses. Both values are in the JSON output.

Why this load pattern: a unit torque at the TCP alone gave an axis-1 stiffness 25-30 % softer
than the one the arm shows in vibration, because the 4 kg elbow housing sits on a much stiffer
part of the structure than the TCP; the inertial pattern loads each body as the motion does.
The in-plane 2 x 2 block of K came out the same for both patterns and at every pose (to 1 %);
it has a clear coupling K23 (beam 1's end slope turns link 2), so K is a full symmetric matrix,
which eq. (14) allows ("the stiffness matrix K").

Check: with the motors locked, the eigenfrequencies of the linearised MJCF robot (M from
``mj_fullM``, tangent stiffness with gravity) and of the reduced model (M_A, K, gravity's
geometric stiffness) at the same poses; the MJCF modes are matched to the reduced ones by the
modal assurance criterion (MAC) of their link-angle motion, because the MJCF arm has modes the
3-DOF reduced model cannot have (the second out-of-plane mode, bending plus torsion of beam 1,
falls between the two in-plane ones at most poses). Static gravity torques at the motors: gear
spring torques of the MJCF equilibrium against -Q_G,A(q_A) of the reduced model.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from flexsim.infra.atomic import atomic_write_text
from flexsim.model.mjcf import MjcfOptions, Robot, build_robot
from flexsim.model.params import RobotParams, models_dir
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.model.statics import (
    mass_matrix,
    solve_equilibrium,
    static_residual,
    tangent_stiffness,
)

__all__ = [
    "DEFAULT_SIGMAS",
    "Identification",
    "PoseCheck",
    "identify",
    "write_reduced_toml",
]

FloatArray = NDArray[np.float64]

#: path coordinates of the identification poses
DEFAULT_SIGMAS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: rigid acceleration of the d'Alembert load cases [rad/s^2]
LOAD_ACCELERATION = 10.0
#: MJCF modes considered when matching to the reduced model's three
N_MJCF_MODES = 6


@dataclass(frozen=True)
class PoseCheck:
    """Identification and check at one pose (motors locked at q_M)."""

    sigma: float
    q_M: FloatArray
    q_A: FloatArray  # link angles at the gravity equilibrium
    K: FloatArray  # (3, 3) identified at this pose
    eig_mjcf_hz: FloatArray  # lowest N_MJCF_MODES locked-motor frequencies, ascending
    eig_reduced_hz: FloatArray  # (3,) of the reduced model with the final K
    eig_matched_mjcf_hz: FloatArray  # (3,) MJCF mode matched to each reduced mode
    mac: FloatArray  # (3,) modal assurance criterion of each match
    axis1_mode: int  # index of the reduced mode that is the out-of-plane (axis-1) motion
    gravity_mjcf: FloatArray  # gear spring torques at equilibrium [N m]
    gravity_reduced: FloatArray  # -Q_G,A(q_A) [N m]

    @property
    def eig_error_pct(self) -> FloatArray:
        return 100.0 * (self.eig_reduced_hz - self.eig_matched_mjcf_hz) / self.eig_matched_mjcf_hz

    @property
    def gravity_error_pct(self) -> float:
        """Largest difference relative to the norm of the gravity torque vector."""
        diff = np.max(np.abs(self.gravity_reduced - self.gravity_mjcf))
        return float(100.0 * diff / np.linalg.norm(self.gravity_mjcf))

    def as_dict(self) -> dict[str, object]:
        return {
            "sigma": self.sigma,
            "q_M": self.q_M.tolist(),
            "q_A": self.q_A.tolist(),
            "eig_mjcf_hz": self.eig_mjcf_hz[:3].tolist(),
            "eig_mjcf_all_hz": self.eig_mjcf_hz.tolist(),
            "eig_matched_mjcf_hz": self.eig_matched_mjcf_hz.tolist(),
            "eig_reduced_hz": self.eig_reduced_hz.tolist(),
            "eig_error_pct": self.eig_error_pct.tolist(),
            "mac": self.mac.tolist(),
            "axis1_mode": self.axis1_mode,
            "gravity_mjcf_Nm": self.gravity_mjcf.tolist(),
            "gravity_reduced_Nm": self.gravity_reduced.tolist(),
            "gravity_error_pct": self.gravity_error_pct,
        }


@dataclass(frozen=True)
class Identification:
    K: FloatArray  # (3, 3) identified [N m/rad]
    K_static: FloatArray  # (3, 3) mean of the d'Alembert (static) identification
    K11_modal: FloatArray  # (n_poses,) axis-1 modal stiffness per pose
    K_spread_pct: FloatArray  # (3, 3) max - min over the poses, relative to the diagonal
    poses: tuple[PoseCheck, ...]
    segments: int
    params_digest: str

    def as_dict(self) -> dict[str, object]:
        return {
            "K": self.K.tolist(),
            "K_static": self.K_static.tolist(),
            "K11_modal_per_pose": self.K11_modal.tolist(),
            "K_spread_pct": self.K_spread_pct.tolist(),
            "segments": self.segments,
            "params_digest": self.params_digest,
            "poses": [p.as_dict() for p in self.poses],
        }


def _dalembert_load(robot: Robot, data: mujoco.MjData, axis: int, acc: float) -> FloatArray:
    """Generalised forces of every body's m a and I alpha for a rigid acceleration of ``axis``."""
    m = robot.model
    out = np.zeros(m.nv)
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))
    dof = int(robot.motor_dofs[axis])
    for b in range(1, m.nbody):
        mujoco.mj_jacBodyCom(m, data, jacp, jacr, b)
        R = data.ximat[b].reshape(3, 3)
        inertia = R @ np.diag(m.body_inertia[b]) @ R.T
        mujoco.mj_applyFT(
            m,
            data,
            m.body_mass[b] * acc * jacp[:, dof],
            inertia @ (acc * jacr[:, dof]),
            data.xipos[b],
            b,
            out,
        )
    return out


def _equilibrium(
    robot: Robot, data: mujoco.MjData, q0: FloatArray, load: FloatArray | None = None
) -> FloatArray:
    """Motors locked; elastic dofs in equilibrium with gravity and a fixed generalised load."""
    q = solve_equilibrium(robot.model, data, q0, robot.elastic_dofs, qfrc=load, tol=1e-10)
    static_residual(robot.model, data, q, qfrc=load)  # leave data at the loaded equilibrium
    return q


def _link_angle_jacobian(robot: Robot, data: mujoco.MjData, q: FloatArray) -> FloatArray:
    """d q_A / d q over the elastic dofs (3 x n), central differences."""
    m = robot.model
    free = robot.elastic_dofs
    L = np.zeros((3, len(free)))
    h = 1e-7
    for c, j in enumerate(free):
        for sgn in (1.0, -1.0):
            qq = q.copy()
            qq[j] += sgn * h
            data.qpos[:] = qq
            mujoco.mj_kinematics(m, data)
            L[:, c] += sgn * robot.link_angles(data) / (2 * h)
    static_residual(m, data, q)
    return L


def _gravity_stiffness(red: ReducedModel, q_A: FloatArray) -> FloatArray:
    """-d Q_G,A / d q_A of the reduced model (gravity's geometric stiffness), central diff."""
    h = 1e-6
    G = np.zeros((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        G[:, j] = -(red.gravity_torque(q_A + e) - red.gravity_torque(q_A - e)) / (2 * h)
    return G


def _reduced_modes(
    red: ReducedModel, K: FloatArray, q_A: FloatArray, M_A: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Locked-motor frequencies [Hz] and mode shapes of the reduced model at q_A."""
    K_red = K + _gravity_stiffness(red, q_A)
    w2, U = scipy.linalg.eigh(0.5 * (K_red + K_red.T), M_A)
    return np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi), U


def _match_modes(
    f_mjcf: FloatArray, V_mjcf: FloatArray, V_red: FloatArray, M_A: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Assign MJCF modes (ascending) one-to-one to reduced modes by the MAC of q_A motion."""
    matched = np.full(3, np.nan)
    mac_best = np.zeros(3)
    for k in range(len(f_mjcf)):
        v = V_mjcf[:, k]
        macs = np.array([(u @ M_A @ v) ** 2 / ((u @ M_A @ u) * (v @ M_A @ v)) for u in V_red.T])
        macs[~np.isnan(matched)] = -1.0
        j = int(np.argmax(macs))
        if macs[j] > 0.5:
            matched[j] = f_mjcf[k]
            mac_best[j] = macs[j]
        if not np.any(np.isnan(matched)):
            break
    return matched, mac_best


def identify(
    params: RobotParams,
    *,
    options: MjcfOptions | None = None,
    sigmas: tuple[float, ...] = DEFAULT_SIGMAS,
) -> Identification:
    """Identify K at the poses ``sigmas`` of the path and check eigenfrequencies and gravity."""
    robot = build_robot(params, options)
    m = robot.model
    data = mujoco.MjData(m)
    kin = robot.kinematics
    p = robot.params
    states = []
    Ks = []
    for s in sigmas:
        q_M = kin.ik(p.path.start + (p.path.end - p.path.start) * s)
        robot.set_pose(data, q_M)
        q0 = _equilibrium(robot, data, np.array(data.qpos))
        base_A, base_Q = robot.link_angles(data), robot.gear_torques(data)
        dq, dQ = np.zeros((3, 3)), np.zeros((3, 3))
        for j in range(3):
            static_residual(m, data, q0)
            load = _dalembert_load(robot, data, j, LOAD_ACCELERATION)
            _equilibrium(robot, data, q0, load)
            a, A = robot.link_angles(data), robot.gear_torques(data)
            _equilibrium(robot, data, q0, -load)
            b, B = robot.link_angles(data), robot.gear_torques(data)
            dq[:, j], dQ[:, j] = a - b, A - B
        K = -dQ @ np.linalg.inv(dq)
        Ks.append(0.5 * (K + K.T))
        states.append((s, q_M, q0, base_A, base_Q))
    K_static = np.mean(Ks, axis=0)
    free = robot.elastic_dofs
    modal = []  # per pose: MJCF frequencies, their link-angle mode shapes, q_A, M_A
    reduced0 = build_reduced_model(p, K=K_static, compiled=False)
    for _s, _q_M, q0, q_A, _Q_A in states:
        static_residual(m, data, q0)
        Ke = tangent_stiffness(m, data, q0, free)
        Me = mass_matrix(m, data)[np.ix_(free, free)]
        w2, V = scipy.linalg.eigh(0.5 * (Ke + Ke.T), Me)
        f_mjcf = np.sqrt(np.clip(w2[:N_MJCF_MODES], 0, None)) / (2 * np.pi)
        Lq = _link_angle_jacobian(robot, data, q0) @ V[:, :N_MJCF_MODES]
        modal.append((f_mjcf, Lq, q_A, reduced0.mass_matrix(q_A)))
    # axis 1: modal stiffness K11 = M_A,11 (2 pi f)^2 of the matched out-of-plane mode (axis 1
    # is decoupled from 2 and 3 in M_A and K), averaged over the poses
    K11 = []
    for f_mjcf, Lq, q_A, M_A in modal:
        _, U = _reduced_modes(reduced0, K_static, q_A, M_A)
        matched, _ = _match_modes(f_mjcf, Lq, U, M_A)
        k1 = int(np.argmax(np.abs(U[0])))
        K11.append(M_A[0, 0] * (2 * np.pi * matched[k1]) ** 2)
    K_mean = K_static.copy()
    K_mean[0, 0] = float(np.mean(K11))
    # couplings with axis 1 vanish by the symmetry of the arm plane; drop the round-off
    K_mean[0, 1:] = K_mean[1:, 0] = 0.0
    spread = 100.0 * np.ptp(Ks, axis=0) / np.sqrt(np.outer(np.diag(K_mean), np.diag(K_mean)))
    spread[0, 0] = 100.0 * np.ptp(K11) / K_mean[0, 0]
    reduced = build_reduced_model(p, K=K_mean, compiled=False)
    checks = []
    for (s, q_M, _q0, q_A, Q_A), K_pose, (f_mjcf, Lq, _, M_A) in zip(
        states, Ks, modal, strict=True
    ):
        f_red, U = _reduced_modes(reduced, K_mean, q_A, M_A)
        matched, mac = _match_modes(f_mjcf, Lq, U, M_A)
        checks.append(
            PoseCheck(
                sigma=float(s),
                q_M=q_M,
                q_A=q_A,
                K=K_pose,
                eig_mjcf_hz=f_mjcf,
                eig_reduced_hz=f_red,
                eig_matched_mjcf_hz=matched,
                mac=mac,
                axis1_mode=int(np.argmax(np.abs(U[0]))),
                gravity_mjcf=Q_A,
                gravity_reduced=-reduced.gravity_torque(q_A),
            )
        )
    return Identification(
        K_mean,
        K_static,
        np.array(K11),
        spread,
        tuple(checks),
        robot.options.segments,
        params.robot_digest(),
    )


def write_reduced_toml(result: Identification, path: str | os.PathLike[str] | None = None) -> Path:
    """Write K as ``models/reduced.toml`` (atomically), the file :func:`load_params` reads."""
    out = Path(path) if path is not None else models_dir() / "reduced.toml"
    K = result.K
    lines = [
        "# Generated by `flexsim identify` from the MJCF robot: do not edit by hand.",
        "# K of eq. (14), identified with d'Alembert load cases at the path poses below",
        f"# (segments per link {result.segments}; parameter digest {result.params_digest[:16]}).",
        "# Spread over the poses (max - min, % of the diagonal): "
        + ", ".join(f"{result.K_spread_pct[i, i]:.1f}" for i in range(3))
        + f"; K23 {result.K_spread_pct[1, 2]:.1f}",
        "# sigma of the poses: " + ", ".join(f"{p.sigma:g}" for p in result.poses),
        "",
        "[meta]",
        f'robot_digest = "{result.params_digest}"',
        "",
        "[reduced]",
        "stiffness = { value = ["
        + ", ".join(f"{K[i, i]:.6g}" for i in range(3))
        + '], unit = "N*m/rad", source = "identified: flexsim identify" }',
        "stiffness_coupling = { value = ["
        + ", ".join(f"{K[i, j]:.6g}" for i, j in ((0, 1), (0, 2), (1, 2)))
        + '], unit = "N*m/rad", source = "identified: flexsim identify (K12, K13, K23)" }',
        "",
    ]
    return atomic_write_text(out, "\n".join(lines) + "\n")

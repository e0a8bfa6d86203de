"""The out-of-plane compliance of the two beams, quasi-static: what the one lumped axis-1 spring of
eq. (14) cannot carry.

Out of the arm plane the reduced model of eqs. (12)-(14) has one spring, K11, between motor 1
and the TCP's azimuth q_A1. On the robot the azimuth lags the motor by the gear's twist plus the
TCP's sideways deflection by beam 1's bending and torsion and beam 2's bending, and that
deflection depends on the pose (a folded arm bends less at the TCP per unit torque about axis
1 than a stretched one, and a TCP near the axis turns much further per millimetre) and on where
the sideways loads sit: measured on the MJCF robot, the static K11 under an axis-1 acceleration
runs from 260 to 7000 N m/rad over the workspace, against one identified 5800.

This module gives that deflection as a function of the rigid motion, for the flatness map:

    q_M1 = q_A1 + Q_A1 / k_gear,1 + w(q_A, dq_A, ddq_A),   w = delta_TCP / rho_TCP        (15')

with delta_TCP = sum_P C(P, TCP) m_P a_lat,P the TCP's sideways deflection (Euler-Bernoulli
bending and Saint-Venant torsion, the beams massless between the load points) under the
d'Alembert loads of the rigid motion: every mass point P (elbow housing, tip, payload, and each
beam's own mass at Gauss points) with its acceleration normal to the arm plane a_lat,P (from the
rigid kinematics at q_A: rho q1'' plus the Coriolis term 2 rho' q1'), and rho_TCP the TCP's
distance from axis 1, which turns the sideways deflection into the azimuth. Gravity acts in the
arm plane and loads nothing sideways. C(P, Q), the sideways deflection at Q per unit sideways
force at P, in closed form: for a section of beam 1 at sigma, with a = the in-plane lever along
the beam and b = the lever across it,

    C = int_0^{sigma_P} (a_P a_Q / (E I) + b_P b_Q / (G J)) dsigma + int_beam 2 a_P a_Q / (E I) ds

(bending about the section's in-plane normal, torsion about the beam; beam 2 is not twisted
by loads on its own axis). The motion stays flat: w depends on q_A and its first two
derivatives, as Q_A does, so q_M and Q_M need the same derivatives of the flat output as before.

Left out, each below 2 % of K11 away from the vertical axis (measured against the MJCF robot's
static K11 at 60 poses, ``tests/test_lateral.py``): the bodies' rotational inertia (torques
about the vertical carried by the beams) and gravity's geometric stiffness. The beam modes
themselves are not in it: like K, it is quasi-static.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from flexsim.infra.errors import InputError
from flexsim.model.kinematics import Kinematics
from flexsim.model.params import RobotParams
from flexsim.model.symbolic import time_derivatives

__all__ = ["GAUSS_POINTS", "elbow_offset", "lateral_deflection", "tcp_compliance"]

#: Gauss-Legendre points per beam for its own mass (exact for the polynomial integrands here)
GAUSS_POINTS = 4


def _in_plane(kin: Kinematics, p: Any, q: Any) -> tuple[Any, Any]:
    """(radius, height) of the world point p in the arm plane at azimuth q[0], from the
    shoulder."""
    d = p - ca.DM(kin.shoulder)
    return ca.cos(q[0]) * d[0] + ca.sin(q[0]) * d[1], d[2]


def _dot(a: tuple[Any, Any], b: tuple[Any, Any]) -> Any:
    return a[0] * b[0] + a[1] * b[1]


def _beam2_integral(s_p: Any, l2: float) -> Any:
    """int_0^min(s_p, l2) (s_p - s)(l2 - s) ds: beam 2's bending under a load at s_p along it
    (s_p > l2: beyond the tip, e.g. a payload's centre of mass)."""
    inside = s_p**2 * l2 / 2 - s_p**3 / 6
    beyond = s_p * l2**2 / 2 - l2**3 / 6
    return ca.if_else(s_p <= l2, inside, beyond)


def tcp_compliance(
    params: RobotParams, q: Any, payload: Any = None, *, at: str = "tcp"
) -> tuple[Any, Any]:
    """(points, C): the load points of the mass model as (mass, world position, C(P, X)) and
    the sideways compliance C(TCP, X) [m/N], X the TCP (``at="tcp"``) or the elbow
    (``"elbow"``), as CasADi expressions of the link angles q (module doc). ``payload``: (mass,
    offset along link 2's x), numbers or symbols."""
    if at not in ("tcp", "elbow"):
        raise InputError(f"at must be 'tcp' or 'elbow', got {at!r}")
    kin = Kinematics.from_params(params)
    t = params.tube
    EI = t.youngs_modulus * t.second_moment
    GJ = t.shear_modulus * t.torsion_constant
    l1, l2 = (float(v) for v in params.link_lengths)
    mu = t.mass_per_length
    if payload is None:
        payload = (params.payload_mass, params.payload_com_offset)
    frames = kin.frames(q)
    elbow, tcp = kin.elbow(q), kin.tcp(q)
    u1 = (ca.cos(q[1]), ca.sin(q[1]))
    v1 = (-ca.sin(q[1]), ca.cos(q[1]))
    u2 = (ca.cos(q[1] + q[2]), ca.sin(q[1] + q[2]))
    T = _in_plane(kin, tcp, q)
    E = _in_plane(kin, elbow, q)
    X = T if at == "tcp" else E  # where the deflection is wanted
    Xu, Xv = _dot(X, u1), _dot(X, v1)

    def beam1_beyond(P: tuple[Any, Any]) -> Any:
        # every section of beam 1 is inboard of P
        Pu, Pv = _dot(P, u1), _dot(P, v1)
        bend = Pu * Xu * l1 - (Pu + Xu) * l1**2 / 2 + l1**3 / 3
        return bend / EI + l1 * Pv * Xv / GJ

    def on_link2(P: tuple[Any, Any]) -> Any:
        if at == "elbow":  # beam 2 bends outboard of the elbow: it does not move it
            return beam1_beyond(P)
        s_p = _dot((P[0] - E[0], P[1] - E[1]), u2)
        return beam1_beyond(P) + _beam2_integral(s_p, l2) / EI

    points: list[tuple[Any, Any, Any]] = []
    b = params.bodies
    body_com = (
        (b.elbow_housing.mass, b.elbow_housing.com, 1, elbow),
        (b.tip.mass, b.tip.com, 2, tcp),
    )
    for m, com, frame, origin in body_com:
        p = origin + frames[frame] @ ca.DM(np.asarray(com, dtype=float))
        P = _in_plane(kin, p, q)
        points.append((m, p, beam1_beyond(P) if frame == 1 else on_link2(P)))
    p_pay = tcp + frames[2] @ ca.vertcat(payload[1], 0.0, 0.0)
    points.append((payload[0], p_pay, on_link2(_in_plane(kin, p_pay, q))))
    x, w = np.polynomial.legendre.leggauss(GAUSS_POINTS)
    for xi, wi in zip(x, w, strict=True):
        s = 0.5 * (xi + 1.0)
        # beam 1 at sigma = s l1: sections 0 .. sigma inboard of it, no lever across
        sig = s * l1
        p1 = ca.DM(kin.shoulder) + frames[1] @ ca.DM([sig, 0.0, 0.0])
        c1 = (sig**2 * Xu / 2 - sig**3 / 6) / EI
        points.append((mu * l1 * 0.5 * wi, p1, c1))
        p2 = elbow + frames[2] @ ca.DM([s * l2, 0.0, 0.0])
        points.append((mu * l2 * 0.5 * wi, p2, on_link2(_in_plane(kin, p2, q))))
    return points, on_link2(T)


def _sideways(params: RobotParams, z: list[Any], payload: Any, at: str) -> Any:
    """sum_P C(P, X) m_P a_lat,P [m] at X the TCP or the elbow: the sideways deflection there
    under the rigid motion's d'Alembert loads is its negative (the loads oppose the
    accelerations)."""
    q = z[0]
    points, _ = tcp_compliance(params, q, payload, at=at)
    n = ca.vertcat(-ca.sin(q[0]), ca.cos(q[0]), 0.0)  # normal to the arm plane
    delta = 0
    for m, p, c in points:
        a = time_derivatives(p, z, 2)[2]
        delta = delta + c * m * ca.dot(n, a)
    return delta


def lateral_deflection(params: RobotParams, z: list[Any], payload: Any = None) -> Any:
    """w(q_A, dq_A, ddq_A) of eq. (15') [rad]: the extra angle motor 1 must lead the TCP's
    azimuth by for the beams' quasi-static sideways deflection under the rigid motion's
    d'Alembert loads. ``z``: [q_A, dq_A, ddq_A] (CasADi 3-vectors)."""
    kin = Kinematics.from_params(params)
    rho, _ = _in_plane(kin, kin.tcp(z[0]), z[0])
    return _sideways(params, z, payload, "tcp") / rho


def elbow_offset(params: RobotParams, z: list[Any], payload: Any = None) -> Any:
    """The elbow's sideways position [m] relative to the rigid arm at the TCP's azimuth q_A1
    (where the reduced model's rigid kinematics put it): its own deflection less the arm's
    turn by the TCP's, delta_E - rho_E / rho_TCP delta_TCP. What the elbow IMU sees beyond
    the rigid motion. ``z``: [q_A, dq_A, ddq_A]."""
    kin = Kinematics.from_params(params)
    q = z[0]
    rho_t, _ = _in_plane(kin, kin.tcp(q), q)
    rho_e, _ = _in_plane(kin, kin.elbow(q), q)
    d_t = _sideways(params, z, payload, "tcp")
    return rho_e / rho_t * d_t - _sideways(params, z, payload, "elbow")

"""Bending moments at a section of each beam from the rigid motion, and the stress at the tube's
corner that both bending directions load together (eq. 34').

Eq. (34) takes one moment at a time, sigma_b,i = Q_A,i / W: Q_A1 for beam 1 out of the arm
plane, Q_A2 and Q_A3 for beams 1 and 2 in it. A square tube's corner is at the extreme fibre of
both bending directions, so it carries their sum, and the moment out of the arm plane at a beam
is not a gear torque at all: axis 1 carries the whole arm about the vertical, while the beam's
section carries the sideways loads of what is outboard of it about its own in-plane normal.

The section at distance x from the root of beam i (point S, frame R_i: x along the beam, y the
joints' axis normal to the arm plane, z in the plane) transmits to everything outboard of it the
moment that moves it (Newton-Euler, the gravity g up as in eq. 13's Q_G,A):

    M_i(x) = sum_b [ (p_b - S) x m_b (a_b + g e_z) + R_b (I_b alpha_b + omega_b x I_b omega_b) ]

over the bodies b outboard of the section (the tube beyond x, the elbow housing for beam 1, the
tip and the payload, and tube 2 for beam 1), p_b their centres of mass, a_b, omega_b, alpha_b
(body frame) of the rigid motion at q_A, dq_A, ddq_A. In the beam's frame R_i^T M_i = (torsion,
-M_in, M_out): M_in bends the beam in the arm plane, about the joints' axis (-y), so at the root
of beam 1 it is Q_A2 and at the root of beam 2 Q_A3 (eq. 13); M_out bends it out of the plane.
The corner stress is

    sigma_corner,i = (|M_in,i| + |M_out,i|) / W                                             (34')

and |a| + |b| <= c is the same as |a + b| <= c and |a - b| <= c, so a planner bounds it with
the four smooth rows M_in,i +- M_out,i (:func:`corner_rows`). Torsion (a shear stress) is left
out, as is the beams' own deflection: the moments are those of the rigid motion, like Q_A of
eq. (13), so they need q_A and its first two derivatives only.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError
from flexsim.model.kinematics import Kinematics
from flexsim.model.params import RobotParams, Tube
from flexsim.model.symbolic import time_derivatives

__all__ = ["bending_stress", "corner_rows", "section_moments", "thin_wall_section_modulus"]


def bending_stress(moment: ArrayLike, tube: Tube) -> NDArray[np.float64]:
    """sigma_b = M / W (eq. 34): the bending stress of ``tube`` under the moment(s) ``moment``
    [N m] (any shape), in Pa."""
    return np.asarray(np.asarray(moment, dtype=float) / tube.section_modulus)


def thin_wall_section_modulus(tube: Tube, wall_tolerance: float) -> float:
    """W of eq. (34) [m^3] for a wall ``wall_tolerance`` (a fraction) thinner than nominal: the
    section a bound must hold for when the tube's wall may be that much under its drawing."""
    if not 0.0 <= wall_tolerance < 1.0:
        raise InputError(
            f"wall tolerance must be a fraction in [0, 1), got {wall_tolerance!r} (0.1: the wall "
            "may be 10 % thinner than the parameter file's)"
        )
    thin = dataclasses.replace(tube, wall_thickness=tube.wall_thickness * (1.0 - wall_tolerance))
    return float(thin.section_modulus)


def section_moments(
    params: RobotParams,
    z: list[Any],
    payload: Any = None,
    sections: tuple[float, float] = (0.0, 0.0),
) -> Any:
    """(M_in,1, M_out,1, M_in,2, M_out,2) [N m] of eq. (34') at the sections ``sections[i]``
    metres from the root of beam i (module doc), as a CasADi 4-vector.

    ``z``: [q_A, dq_A, ddq_A] (CasADi 3-vectors); ``payload``: (mass, offset along link 2's x),
    numbers or symbols (default the parameter file's)."""
    kin = Kinematics.from_params(params)
    t, b = params.tube, params.bodies
    l1, l2 = (float(v) for v in params.link_lengths)
    x1, x2 = (float(v) for v in sections)
    if not (0.0 <= x1 < l1 and 0.0 <= x2 < l2):
        raise InputError(
            f"sections must lie on the beams, [0, {l1}) and [0, {l2}) m; got {sections!r}"
        )
    if payload is None:
        payload = (params.payload_mass, params.payload_com_offset)
    q = z[0]
    frames = kin.frames(q)
    Jw = kin.angular_jacobians(q)
    origins = {1: ca.DM(kin.shoulder), 2: kin.elbow(q)}
    g = ca.DM([0.0, 0.0, params.gravity])

    def body(mass: Any, frame: int, origin: Any, com: Any, inertia: Any) -> tuple[Any, ...]:
        R = frames[frame]
        return mass, R, origin + R @ com, inertia, frame

    def tube_piece(beam: int, start: float, length: float) -> tuple[Any, ...]:
        m, inertia = t.piece(length)
        return body(m, beam, origins[beam], ca.DM([start + length / 2, 0, 0]), inertia)

    tip = [
        body(b.tip.mass, 2, kin.tcp(q), ca.DM(np.asarray(b.tip.com, dtype=float)), b.tip.inertia),
        body(payload[0], 2, kin.tcp(q), ca.vertcat(payload[1], 0.0, 0.0), np.zeros(3)),
    ]
    outboard = {
        2: [tube_piece(2, x2, l2 - x2), *tip],
        1: [
            tube_piece(1, x1, l1 - x1),
            body(
                b.elbow_housing.mass,
                1,
                origins[2],
                ca.DM(np.asarray(b.elbow_housing.com, dtype=float)),
                b.elbow_housing.inertia,
            ),
            tube_piece(2, 0.0, l2),
            *tip,
        ],
    }
    out = []
    for beam, x in ((1, x1), (2, x2)):
        R = frames[beam]
        S = origins[beam] + R @ ca.DM([x, 0.0, 0.0])
        M = ca.SX.zeros(3)
        for m, Rb, p, inertia, frame in outboard[beam]:
            a = time_derivatives(p, z, 2)[2]
            M += ca.cross(p - S, m * (a + g))
            if np.any(inertia):
                w = Rb.T @ Jw[frame] @ z[1]
                alpha = Rb.T @ time_derivatives(Jw[frame] @ z[1], z, 1)[1]
                II = ca.DM(np.asarray(inertia, dtype=float))
                M += Rb @ (II * alpha + ca.cross(w, II * w))
        local = R.T @ M  # the joints' axis is -y: M_in takes the sign of Q_A2 / Q_A3
        out += [-local[1], local[2]]
    return ca.vertcat(*out)


def corner_rows(moments: Any) -> Any:
    """The four rows (M_in,1 + M_out,1, M_in,1 - M_out,1, M_in,2 + M_out,2, M_in,2 - M_out,2)
    [N m] of :func:`section_moments`' output: |M_in,i| + |M_out,i| <= W sigma is each pair
    within +-W sigma (eq. 34')."""
    return ca.vertcat(
        moments[0] + moments[1],
        moments[0] - moments[1],
        moments[2] + moments[3],
        moments[2] - moments[3],
    )

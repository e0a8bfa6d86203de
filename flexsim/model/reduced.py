"""The reduced lumped model of eqs. (12)-(14) and its flatness maps, eqs. (15)-(16).

Motor side (12):  Q_M = M_M ddq_M + Q_A + Q_F(dq_M)
Link side (13):   0   = M_A(q_A) ddq_A + G_A(q_A, dq_A) dq_A - Q_G,A(q_A) - Q_A
Coupling (14):    Q_A = K (q_M - q_A)

All link-side quantities; the motor-side torque is Q_M / i. M_M = diag(J_rotor i^2) follows from
assumption (11) (rotors spin about their own axes only).

Mass model (the "documented rule" for the links' own mass): every body of the arm is kept as a
rigid body with its exact mass, centre of mass and inertia - shoulder housing, the two tubes as
uniform thin-walled beams, elbow housing, tip body and a point payload at the TCP. The only
simplification of the reduced model is the elasticity: gear and beam compliance of each axis are
lumped into one spring K_i between motor and link angle (the paper's Figure 3). M_A is the
projection sum of eq. (7), sum_i J_v^T m J_v + J_w^T R I R^T J_w; G_A dq_A and Q_G,A follow from
the Lagrangian of that mass model, which is the same projection for a holonomic system.

Flatness (eqs. 15, 16): with the flat output z = q_A and its derivatives z^(0..4),

    Q_A(z, z', z'')  = M_A(z) z'' + G_A(z, z') z' - Q_G,A(z)                     (13)
    q_M              = z + K^-1 Q_A                                              (15)
    dq_M, ddq_M      = z' + K^-1 dQ_A/dt,  z'' + K^-1 d^2Q_A/dt^2                (derivatives of 15)
    Q_M              = M_M ddq_M + Q_A + Q_F(dq_M)                               (16)

the time derivatives taken exactly by :mod:`flexsim.model.symbolic`.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, TypeVar

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.codegen.library import MappedEvaluator, cached_library, source_digest
from flexsim.infra.errors import InputError
from flexsim.model.kinematics import Kinematics
from flexsim.model.params import RobotParams, with_overrides
from flexsim.model.stress import corner_rows, section_moments
from flexsim.model.symbolic import time_derivatives

__all__ = [
    "COULOMB_SMOOTHING",
    "FLAT_OUTPUTS",
    "IMU_OUTPUTS",
    "PAYLOAD_KEYS",
    "ReducedModel",
    "build_reduced_model",
]

FloatArray = NDArray[np.float64]
_T = TypeVar("_T")

#: velocity scale [rad/s] of the tanh that smooths Coulomb friction (keeps Q_F differentiable)
COULOMB_SMOOTHING = 1e-2

#: names of the flatness outputs, each (n, 3)
FLAT_OUTPUTS = ("q_M", "dq_M", "ddq_M", "Q_M", "Q_M_motor", "Q_A", "dQ_A", "ddQ_A")

#: names of the IMU outputs, each (n, 3): world accelerations of the sensor points, and what the
#: accelerometers (specific force, gravity included) and gyros measure in their sensor frames
IMU_OUTPUTS = ("acc_elbow_world", "acc_tcp_world", "a1", "a2", "gyro1", "gyro2")


def _sym(name: str) -> ca.SX:
    return ca.SX.sym(name, 3)


@dataclass(frozen=True)
class _Body:
    mass: Any  # [kg]: a number, or a CasADi symbol (the payload of the compiled functions)
    com: Any  # in the body frame: (3,) numbers or a CasADi 3-vector
    inertia: FloatArray  # principal moments about the com, body frame
    frame: int  # 0: shoulder housing (R_0), 1: link 1 (R_1), 2: link 2 (R_2)
    origin: str  # "shoulder", "elbow", "tcp"


#: the payload parameters the compiled functions take as an input (theta), in this order
PAYLOAD_KEYS = ("payload.mass", "payload.com_offset")


def _bodies(params: RobotParams, payload: Any = None) -> list[_Body]:
    """The rigid bodies of the mass model; ``payload`` (mass, offset along the tip axis) as
    numbers or a CasADi 2-vector (default: the parameter file's)."""
    t, b = params.tube, params.bodies
    if payload is None:
        payload = (params.payload_mass, params.payload_com_offset)
    m_p, c_p = payload[0], payload[1]
    if isinstance(m_p, ca.SX):
        com_p = ca.vertcat(c_p, 0.0, 0.0)
    else:
        com_p = np.array([float(c_p), 0.0, 0.0])
    bodies = [
        _Body(
            b.shoulder_housing.mass,
            b.shoulder_housing.com,
            b.shoulder_housing.inertia,
            0,
            "shoulder",
        ),
        _Body(b.elbow_housing.mass, b.elbow_housing.com, b.elbow_housing.inertia, 1, "elbow"),
        _Body(b.tip.mass, b.tip.com, b.tip.inertia, 2, "tcp"),
        _Body(m_p, com_p, np.zeros(3), 2, "tcp"),
    ]
    for i, length in enumerate(params.link_lengths):
        m, inertia = t.piece(float(length))
        bodies.append(
            _Body(
                m,
                np.array([0.5 * length, 0.0, 0.0]),
                inertia,
                i + 1,
                "shoulder" if i == 0 else "elbow",
            )
        )
    return bodies


@dataclass(frozen=True)
class ReducedModel:
    """Eqs. (12)-(16) for one parameter set and one stiffness matrix K (symmetric, link side).

    Build with :func:`build_reduced_model`. Numeric methods take arrays of shape (3,) or (n, 3)
    and return the same leading shape.
    """

    params: RobotParams
    K: FloatArray  # (3, 3) stiffness matrix of eq. (14), symmetric positive definite [N m/rad]
    M_M: FloatArray  # (3,) diagonal of M_M, eq. (12), link side [kg m^2]
    friction_viscous: FloatArray  # (3,) link side [N m s/rad]
    friction_coulomb: FloatArray  # (3,) link side [N m]
    compiled: bool = True  # evaluate the flatness map as compiled C (else CasADi's VM)
    #: what every model of this robot with another payload shares: the payload-parametric
    #: functions and their compiled code (:meth:`with_payload`)
    _shared: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @cached_property
    def kinematics(self) -> Kinematics:
        return Kinematics.from_params(self.params)

    @property
    def beam_compliance(self) -> bool:
        """Axis 1 carries the beams' quasi-static out-of-plane deflection (eq. 15',
        :mod:`flexsim.model.lateral`) instead of lumping it into K11."""
        return bool(self.params.beam_compliance)

    @cached_property
    def K_spring(self) -> FloatArray:
        """The spring matrix of the model's eq. (14): K, with axis 1's entry the gear's own
        stiffness when the beams' out-of-plane compliance is carried separately
        (:attr:`beam_compliance`; axis 1 is decoupled from 2 and 3)."""
        K = np.array(self.K, dtype=float)
        if self.beam_compliance:
            K[0, 0] = float(self.params.drives.gear_stiffness[0])
        return K

    def lateral_expr(self, z: list[Any], payload: Any = None) -> Any:
        """The axis-1 deflection w(q_A, dq_A, ddq_A) of eq. (15') (0 without
        :attr:`beam_compliance`), a CasADi expression."""
        if not self.beam_compliance:
            return ca.SX.zeros(1)
        from flexsim.model.lateral import lateral_deflection

        return lateral_deflection(self.params, z, payload)

    def deflection_expr(self, z: list[Any], payload: Any = None) -> Any:
        """q_M - q_A of eq. (15) for the flat output's first derivatives z = [q_A, dq_A, ddq_A]:
        K^-1 Q_A (eq. 13 for Q_A), plus the beams' out-of-plane deflection w on axis 1."""
        Q_A = self.link_torque_expr(z[0], z[1], z[2], payload)
        e1 = ca.DM([1.0, 0.0, 0.0])
        return ca.DM(np.linalg.inv(self.K_spring)) @ Q_A + e1 * self.lateral_expr(z, payload)

    @cached_property
    def _derived(self) -> dict[Any, Any]:
        return {}

    def derived(self, key: Any, build: Callable[[], Any]) -> Any:
        """``build()`` once per model and ``key``: functions derived from the model (e.g. a
        plant's compiled cycle map) that every user of the same model can share."""
        if key not in self._derived:
            self._derived[key] = build()
        return self._derived[key]

    # ---- symbolic building blocks ---------------------------------------------------------
    def _body_terms(self, q: Any, payload: Any = None) -> list[tuple[_Body, Any, Any]]:
        """Per body: (body, COM position, body-frame angular Jacobian R^T J_w)."""
        kin = self.kinematics
        frames = kin.frames(q)
        Jw = kin.angular_jacobians(q)
        origins = {"shoulder": ca.DM(kin.shoulder), "elbow": kin.elbow(q), "tcp": kin.tcp(q)}
        out = []
        for b in _bodies(self.params, payload):
            R = frames[b.frame]
            com = b.com if isinstance(b.com, ca.SX) else ca.DM(b.com)
            out.append((b, origins[b.origin] + R @ com, R.T @ Jw[b.frame]))
        return out

    def mass_matrix_expr(self, q: Any, payload: Any = None) -> Any:
        """M_A(q) of eq. (13): sum_i F_i^T M_i F_i of eq. (7), body-fixed angular velocities."""
        M = ca.SX.zeros(3, 3)
        for b, p, Jb in self._body_terms(q, payload):
            Jv = ca.jacobian(p, q)
            M += b.mass * (Jv.T @ Jv) + Jb.T @ ca.diag(ca.DM(b.inertia)) @ Jb
        return M

    def potential_expr(self, q: Any, payload: Any = None) -> Any:
        """Gravitational potential V(q) = sum m g z_com [J]."""
        return sum(b.mass * self.params.gravity * p[2] for b, p, _ in self._body_terms(q, payload))

    def friction_expr(self, dq_M: Any) -> Any:
        """Q_F(dq_M) of eq. (12): viscous plus tanh-smoothed Coulomb friction (link side)."""
        return ca.DM(self.friction_viscous) * dq_M + ca.DM(self.friction_coulomb) * ca.tanh(
            dq_M / COULOMB_SMOOTHING
        )

    def link_torque_expr(self, q: Any, dq: Any, ddq: Any, payload: Any = None) -> Any:
        """Q_A = M_A q'' + G_A q' - Q_G,A of eq. (13) by the Projection Equation (2):
        sum_i F_i^T (M_i y''_i + G_i y'_i - Q_i^e), linear and angular momenta of every body
        in its own frame (angular) and the world frame (linear, gravity in Q^e)."""
        g = ca.DM([0.0, 0.0, self.params.gravity])
        out = ca.SX.zeros(3)
        for b, p, Jb in self._body_terms(q, payload):
            if isinstance(b.mass, ca.SX) or b.mass:
                Jv = ca.jacobian(p, q)
                a = Jv @ ddq + ca.jtimes(Jv @ dq, q, dq)
                out += b.mass * (Jv.T @ (a + g))
            if np.any(b.inertia):
                inertia = ca.DM(b.inertia)
                w = Jb @ dq
                alpha = Jb @ ddq + ca.jtimes(w, q, dq)
                out += Jb.T @ (inertia * alpha + ca.cross(w, inertia * w))
        return out

    # ---- compiled functions -----------------------------------------------------------------
    # ---- the payload-parametric functions, shared by every payload of this robot -------------
    @property
    def payload(self) -> FloatArray:
        """theta: the payload parameters of :data:`PAYLOAD_KEYS` (mass [kg], centre of mass
        along the tip axis [m]), the input the compiled functions take for the payload."""
        return np.array([self.params.payload_mass, self.params.payload_com_offset])

    def with_payload(self, mass: float, com_offset: float | None = None) -> ReducedModel:
        """The same robot with another payload: a new model that shares the compiled
        functions, so nothing is built or compiled again (the planners' point functions, the
        flatness maps and the controller take the payload as an input)."""
        over: dict[str, float] = {"payload.mass": float(mass)}
        if com_offset is not None:
            over["payload.com_offset"] = float(com_offset)
        params = with_overrides(self.params, over)
        other = dataclasses.replace(self, params=params, _shared=self._shared)
        # the kinematics (and the paths built on it) do not depend on the payload
        other.__dict__["kinematics"] = self.kinematics
        return other

    def with_path(self, start: ArrayLike, end: ArrayLike) -> ReducedModel:
        """The same robot with another configured line (``path.start``, ``path.end``: what
        the planners' cases and the end-pose modes read): a new model that shares every
        compiled function (none depends on the path)."""
        over = {
            "path.start": np.asarray(start, dtype=float).tolist(),
            "path.end": np.asarray(end, dtype=float).tolist(),
        }
        other = dataclasses.replace(
            self, params=with_overrides(self.params, over), _shared=self._shared
        )
        other.__dict__["kinematics"] = self.kinematics
        return other

    def _parametric(self, name: str, build: Callable[[], _T]) -> _T:
        if name not in self._shared:
            self._shared[name] = build()
        value: _T = self._shared[name]
        return value

    def _compiled(self, name: str, build: Callable[[], ca.Function]) -> MappedEvaluator:
        """The payload-parametric function ``name`` (what ``build`` returns) compiled to C,
        found by a key of what it depends on (this robot's values but its payload, limits and
        line, the model's arrays, the source of this module and what it imports): a cached
        library loads without building the symbolic model, which took 0.3 s of every command."""

        def load() -> MappedEvaluator:
            robot = self.params.digest(without=("limits.", "payload.", "path.start", "path.end"))
            arrays = [self.K, self.M_M, self.friction_viscous, self.friction_coulomb]
            h = hashlib.sha256(f"{name}|{robot}|{source_digest(__name__)}".encode())
            for a in arrays:
                h.update(np.ascontiguousarray(a, dtype=float).tobytes())
            lib = cached_library(
                f"reduced_{name}", h.hexdigest(), [name], lambda: [build()], enabled=self.compiled
            )
            return MappedEvaluator(lib[name])

        return self._parametric(f"{name}_compiled", load)

    @property
    def parametric(self) -> dict[str, ca.Function]:
        """CasADi functions (SX) with the payload theta (2,) as their last input: ``flat``
        (z0..z4, theta) -> :data:`FLAT_OUTPUTS` (eqs. 15-16), ``Q_G`` (q, theta), ``M_A``
        (q, theta)."""
        return self._parametric("parametric", self._build_parametric)

    def _build_parametric(self) -> dict[str, ca.Function]:
        theta = ca.SX.sym("theta", 2)
        z = [_sym(f"z{k}") for k in range(5)]
        Q_A_d = time_derivatives(self.link_torque_expr(z[0], z[1], z[2], theta), z, 2)
        Kinv = ca.DM(np.linalg.inv(self.K_spring))
        w = time_derivatives(self.lateral_expr(z[:3], theta), z, 2)  # eq. (15'): 0 if off
        e1 = ca.DM([1.0, 0.0, 0.0])
        q_M = z[0] + Kinv @ Q_A_d[0] + e1 * w[0]
        dq_M = z[1] + Kinv @ Q_A_d[1] + e1 * w[1]
        ddq_M = z[2] + Kinv @ Q_A_d[2] + e1 * w[2]
        Q_M = ca.DM(self.M_M) * ddq_M + Q_A_d[0] + self.friction_expr(dq_M)
        flat_out = ca.cse(
            [q_M, dq_M, ddq_M, Q_M, Q_M / ca.DM(self.params.drives.gear_ratio), *Q_A_d]
        )
        flat = ca.Function(
            "flat",
            [*z, theta],
            flat_out,
            [*(f"z{k}" for k in range(5)), "theta"],
            list(FLAT_OUTPUTS),
        )
        q = _sym("q")
        Q_G = -ca.gradient(self.potential_expr(q, theta), q)
        return {
            "flat": flat,
            "Q_G": ca.Function("Q_G", [q, theta], [Q_G], ["q", "theta"], ["Q_G"]),
            "M_A": ca.Function(
                "M_A", [q, theta], [self.mass_matrix_expr(q, theta)], ["q", "theta"], ["M_A"]
            ),
        }

    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        """CasADi functions (SX) of the model with this payload; inputs are 3-vectors unless
        noted (the payload-parametric ones: :attr:`parametric`)."""
        q, dq, ddq = _sym("q"), _sym("dq"), _sym("ddq")
        M = self.mass_matrix_expr(q)
        Q_G = -ca.gradient(self.potential_expr(q), q)
        gyro = self.link_torque_expr(q, dq, ca.DM.zeros(3)) - self.link_torque_expr(
            q, ca.DM.zeros(3), ca.DM.zeros(3)
        )

        x = ca.SX.sym("x", 12)  # (q_M, dq_M, q_A, dq_A)
        u = _sym("Q_M")
        xq_M, xdq_M, xq_A, xdq_A = x[0:3], x[3:6], x[6:9], x[9:12]
        Ks = ca.DM(self.K_spring)
        Mx = self.mass_matrix_expr(xq_A)
        hx = self.link_torque_expr(xq_A, xdq_A, ca.DM.zeros(3))  # G_A dq_A - Q_G,A
        # Q_A = K (q_M - q_A - e1 w) with w = W ddq_A + w0 linear in ddq_A (eq. 15'), and eq.
        # (13) M_A ddq_A + h = Q_A: (M_A + K e1 W) ddq_A = K (q_M - q_A - e1 w0) - h
        a = _sym("ddq")
        w = self.lateral_expr([xq_A, xdq_A, a])
        W = ca.jacobian(w, a)
        w0 = ca.substitute(w, a, ca.DM.zeros(3))
        e1 = ca.DM([1.0, 0.0, 0.0])
        ddq_A = ca.solve(Mx + Ks @ e1 @ W, Ks @ (xq_M - xq_A - e1 * w0) - hx)
        Q_A = Mx @ ddq_A + hx
        ddq_Mx = (u - Q_A - self.friction_expr(xdq_M)) / ca.DM(self.M_M)
        rhs = ca.Function(
            "rhs", [x, u], [ca.vertcat(xdq_M, ddq_Mx, xdq_A, ddq_A)], ["x", "Q_M"], ["dx"]
        )
        # the spring's energy with the lumped K (without beam_compliance the model conserves it;
        # with it, the beams' quasi-static deflection follows the motion, not a potential)
        energy = (
            0.5 * ca.dot(xdq_M, ca.DM(self.M_M) * xdq_M)
            + 0.5 * ca.dot(xdq_A, Mx @ xdq_A)
            + self.potential_expr(xq_A)
            + 0.5 * ca.dot(xq_M - xq_A, Ks @ (xq_M - xq_A))
        )

        return {
            "M_A": ca.Function("M_A", [q], [M], ["q"], ["M_A"]),
            "Q_G": ca.Function("Q_G", [q], [Q_G], ["q"], ["Q_G"]),
            "gyro": ca.Function("gyro", [q, dq], [gyro], ["q", "dq"], ["G_A_dq"]),
            "Q_A_inv": ca.Function(
                "Q_A_inv",
                [q, dq, ddq],
                [self.link_torque_expr(q, dq, ddq)],
                ["q", "dq", "ddq"],
                ["Q_A"],
            ),
            "imu": self._imu_function(),
            "rhs": rhs,
            "Q_A_state": ca.Function("Q_A_state", [x], [Q_A], ["x"], ["Q_A"]),
            "lateral": ca.Function(
                "lateral",
                [q, dq, ddq],
                [self.lateral_expr([q, dq, ddq])],
                ["q", "dq", "ddq"],
                ["w"],
            ),
            "energy": ca.Function("energy", [x], [energy], ["x"], ["E"]),
        }

    @property
    def flat_compiled(self) -> MappedEvaluator:
        """The payload-parametric flatness map compiled to C (cached on disk, see
        :mod:`flexsim.codegen.library`; one library for every payload)."""
        return self._compiled("flat", lambda: self.parametric["flat"])

    def _theta_rows(self, n: int) -> FloatArray:
        return np.ascontiguousarray(np.broadcast_to(self.payload, (n, 2)))

    @property
    def imu_compiled(self) -> MappedEvaluator:
        """The IMU kinematics of :meth:`imu` compiled to C (cached on disk; the same for every
        payload)."""
        return self._compiled("imu", self._imu_function)

    def _imu_function(self) -> ca.Function:
        kin = self.kinematics
        q = [_sym(f"q{k}") for k in range(3)]  # q_A, dq_A, ddq_A
        _, R1, R2 = kin.frames(q[0])
        s = self.params.sensors
        p1 = kin.elbow(q[0]) + R1 @ ca.DM(s.imu_elbow_offset)
        p2 = kin.tcp(q[0]) + R2 @ ca.DM(s.imu_tcp_offset)
        a1w = time_derivatives(p1, q, 2)[2]
        a2w = time_derivatives(p2, q, 2)[2]
        g = ca.DM([0.0, 0.0, self.params.gravity])  # an accelerometer at rest reads +g up
        _, Jw1, Jw2 = kin.angular_jacobians(q[0])
        return ca.Function(
            "imu",
            q,
            [a1w, a2w, R1.T @ (a1w + g), R2.T @ (a2w + g), R1.T @ Jw1 @ q[1], R2.T @ Jw2 @ q[1]],
            ["q_A", "dq_A", "ddq_A"],
            list(IMU_OUTPUTS),
        )

    # ---- numeric evaluation -----------------------------------------------------------------
    def flat_outputs(self, z: ArrayLike) -> dict[str, FloatArray]:
        """Eqs. (15)-(16) at many samples.

        Args:
            z: (5, n, 3) or (5, 3): q_A and its time derivatives 1..4.

        Returns:
            :data:`FLAT_OUTPUTS` -> (n, 3) (or (3,)): q_M, dq_M, ddq_M, Q_M (link side),
            Q_M_motor (= Q_M / i), Q_A, dQ_A, ddQ_A.
        """
        za = np.asarray(z, dtype=float)
        if za.ndim not in (2, 3) or za.shape[0] != 5 or za.shape[-1] != 3:
            raise InputError(f"z must have shape (5, n, 3) or (5, 3), got {za.shape}")
        zz = za if za.ndim == 3 else za[:, None, :]
        keep, index = _repeated_rows(*zz)
        out = self.flat_compiled(*zz[:, keep], self._theta_rows(int(keep.sum())))
        res = {k: v[index] for k, v in zip(FLAT_OUTPUTS, out, strict=True)}
        return res if za.ndim == 3 else {k: v[0] for k, v in res.items()}

    @property
    def corner_function(self) -> ca.Function:
        """(q_A, dq_A, ddq_A, theta) -> the tube corners' rows of eq. (34')
        (:func:`flexsim.model.stress.corner_rows` at each beam's root) [N m], payload-parametric
        like :attr:`parametric`."""

        def build() -> ca.Function:
            z, theta = [_sym(f"z{k}") for k in range(3)], ca.SX.sym("theta", 2)
            rows = corner_rows(section_moments(self.params, z, theta))
            return ca.Function("corner", [*z, theta], [rows])

        return self._parametric("corner", build)

    @property
    def corner_compiled(self) -> MappedEvaluator:
        """:attr:`corner_function` compiled to C (cached on disk, one library for every
        payload)."""
        return self._compiled("corner", lambda: self.corner_function)

    def corner_rows(self, z: ArrayLike) -> FloatArray:
        """(n, 4) M_in,i +- M_out,i at the roots of beams 1 and 2 [N m] (eq. 34',
        :mod:`flexsim.model.stress`) at samples z (5, n, 3) or (3, n, 3): q_A and its
        derivatives."""
        za = np.asarray(z, dtype=float)
        if za.ndim != 3 or za.shape[0] < 3 or za.shape[-1] != 3:
            raise InputError(f"z must have shape (k, n, 3) with k >= 3, got {za.shape}")
        (rows,) = self.corner_compiled(*za[:3], self._theta_rows(za.shape[1]))
        return np.asarray(rows)

    def elbow_correction_expr(self, z: list[Any], payload: Any = None) -> tuple[Any, Any]:
        """(world, sensor frame): the elbow IMU's acceleration beyond the rigid kinematics at
        q_A, d^2/dt^2 of its sideways offset (:func:`flexsim.model.lateral.elbow_offset`) along the
        arm plane's normal; zeros without :attr:`beam_compliance`. ``z``: q_A and its
        derivatives 1..4 (CasADi 3-vectors)."""
        if not self.beam_compliance:
            return ca.SX.zeros(3), ca.SX.zeros(3)
        from flexsim.model.lateral import elbow_offset

        q = z[0]
        n = ca.vertcat(-ca.sin(q[0]), ca.cos(q[0]), 0.0)
        a = time_derivatives(elbow_offset(self.params, z[:3], payload) * n, z, 2)[2]
        _, R1, _ = self.kinematics.frames(q)
        return a, R1.T @ a

    @property
    def elbow_correction(self) -> ca.Function:
        """(z0..z4, theta) -> (world, sensor frame) of :meth:`elbow_correction_expr` (SX)."""

        def build() -> ca.Function:
            z = [_sym(f"z{k}") for k in range(5)]
            theta = ca.SX.sym("theta", 2)
            return ca.Function(
                "elbow_correction", [*z, theta], list(self.elbow_correction_expr(z, theta))
            )

        return self._parametric("elbow_correction", build)

    @property
    def _elbow_correction_compiled(self) -> MappedEvaluator:
        return self._compiled("elbow_correction", lambda: self.elbow_correction)

    def imu(
        self,
        q_A: ArrayLike,
        dq_A: ArrayLike,
        ddq_A: ArrayLike,
        d3q_A: ArrayLike | None = None,
        d4q_A: ArrayLike | None = None,
    ) -> dict[str, FloatArray]:
        """Accelerations and rates at the IMU points, :data:`IMU_OUTPUTS` -> (n, 3): the rigid
        kinematics at q_A, and with :attr:`beam_compliance` and the jerk and snap given, the
        elbow's sideways deflection relative to the TCP's azimuth added to its accelerometer
        (:meth:`elbow_correction_expr`; what the robot's elbow IMU sees on a flat trajectory)."""
        names = ("q_A", "dq_A", "ddq_A", "d3q_A", "d4q_A")
        given = [a for a in (q_A, dq_A, ddq_A, d3q_A, d4q_A) if a is not None]
        if (d3q_A is None) != (d4q_A is None):
            raise InputError("imu: give both d3q_A and d4q_A, or neither")
        qs = [np.atleast_2d(np.asarray(a, dtype=float)) for a in given]
        for name, a in zip(names, qs, strict=False):
            if a.ndim != 2 or a.shape[1] != 3 or a.shape != qs[0].shape:
                raise InputError(f"imu: {name} must have shape (n, 3) like q_A, got {a.shape}")
        keep, index = _repeated_rows(*qs)
        out = list(self.imu_compiled(*[a[keep] for a in qs[:3]]))
        if self.beam_compliance and len(qs) == 5:
            rows = [a[keep] for a in qs]
            dw, ds = self._elbow_correction_compiled(*rows, self._theta_rows(len(rows[0])))
            out[0] = out[0] + dw
            out[2] = out[2] + ds
        res = {k: v[index] for k, v in zip(IMU_OUTPUTS, out, strict=True)}
        return res if np.ndim(q_A) == 2 else {k: v[0] for k, v in res.items()}

    def mass_matrix(self, q_A: ArrayLike) -> FloatArray:
        return np.asarray(self.parametric["M_A"](np.asarray(q_A, dtype=float), self.payload))

    @property
    def _gravity_compiled(self) -> MappedEvaluator:
        return self._compiled("Q_G", lambda: self.parametric["Q_G"])

    def static_torque(self, q_A: ArrayLike) -> FloatArray:
        """Q_A that holds q_A (n, 3) at rest: eq. (14) with dq_A = ddq_A = 0, Q_A = -Q_G,A(q_A)
        (what eq. (16) gives for a flat output at rest)."""
        qa = np.asarray(q_A, dtype=float)
        if qa.ndim != 2 or qa.shape[1] != 3:
            raise InputError(f"q_A must have shape (n, 3), got {qa.shape}")
        keep, index = _repeated_rows(qa)
        rows = qa[keep]
        (Q_G,) = self._gravity_compiled(rows, self._theta_rows(len(rows)))
        return -Q_G[index]

    def gravity_torque(self, q_A: ArrayLike) -> FloatArray:
        """Q_G,A(q_A) = -dV/dq_A [N m] (the static Q_A is its negative)."""
        return np.asarray(
            self.parametric["Q_G"](np.asarray(q_A, dtype=float), self.payload)
        ).ravel()

    def static_state(self, q_A: ArrayLike) -> FloatArray:
        """Equilibrium state (q_M, 0, q_A, 0) holding q_A against gravity: K (q_M - q_A) = -Q_G."""
        qa = np.asarray(q_A, dtype=float)
        q_M = qa - np.linalg.solve(self.K_spring, self.gravity_torque(qa))
        return np.concatenate([q_M, np.zeros(3), qa, np.zeros(3)])

    def consistent_state(self, z: ArrayLike) -> FloatArray:
        """State (q_M, dq_M, q_A, dq_A) that matches a flat-output sample z (5, 3)."""
        za = np.asarray(z, dtype=float)
        f = self.flat_outputs(za)
        return np.concatenate([f["q_M"], f["dq_M"], za[0], za[1]])

    def rhs(self, x: ArrayLike, Q_M: ArrayLike) -> FloatArray:
        """Forward dynamics dx/dt for the state x = (q_M, dq_M, q_A, dq_A), Q_M link side."""
        return np.asarray(
            self.functions["rhs"](np.asarray(x, float), np.asarray(Q_M, float))
        ).ravel()

    def energy(self, x: ArrayLike) -> float:
        """Kinetic + gravitational + spring energy of state x [J] (conserved without Q_M, Q_F)."""
        return float(self.functions["energy"](np.asarray(x, dtype=float)))

    def simulate(
        self,
        t_span: tuple[float, float],
        x0: ArrayLike,
        Q_M: Callable[[float, FloatArray], ArrayLike] | None = None,
        *,
        t_eval: ArrayLike | None = None,
        rtol: float = 1e-10,
        atol: float = 1e-12,
        method: str = "DOP853",
    ) -> tuple[FloatArray, FloatArray]:
        """Integrate the forward dynamics of eqs. (12)-(14) with scipy's ``solve_ivp``.

        Args:
            t_span: (t0, t1) [s].
            x0: initial state (12,) = (q_M, dq_M, q_A, dq_A).
            Q_M: link-side motor torque as a function of (t, x); zero when omitted.

        Returns:
            (t (n,), x (n, 12)).

        Raises:
            RuntimeError: if the integration fails (message: the solver's reason and the time).
        """
        from scipy.integrate import solve_ivp

        f = self.functions["rhs"]
        zero = np.zeros(3)

        def fun(t: float, x: FloatArray) -> FloatArray:
            u = zero if Q_M is None else np.asarray(Q_M(t, x), dtype=float)
            return np.asarray(f(x, u)).ravel()

        sol = solve_ivp(
            fun,
            t_span,
            np.asarray(x0, dtype=float),
            method=method,
            rtol=rtol,
            atol=atol,
            t_eval=t_eval,
        )
        if not sol.success:
            raise RuntimeError(
                f"reduced-model integration failed at t = {sol.t[-1]:.6g} s: {sol.message}"
            )
        return sol.t, sol.y.T


def _repeated_rows(*arrays: FloatArray) -> tuple[NDArray[np.bool_], NDArray[np.intp]]:
    """(keep, index) for arrays (n, ...): rows equal to the previous row in every array are
    evaluated once (a trajectory at rest, e.g. a simulation's settle and hold phases, repeats
    one sample thousands of times); ``f(a[keep])[index]`` equals ``f(a)`` row by row."""
    n = len(arrays[0])
    keep = np.ones(n, dtype=bool)
    for a in arrays:
        flat = np.reshape(a, (n, -1))
        keep[1:] &= np.all(flat[1:] == flat[:-1], axis=1)
    keep[1:] = ~keep[1:]
    return keep, np.cumsum(keep) - 1


def build_reduced_model(
    params: RobotParams, *, K: ArrayLike | None = None, compiled: bool = True
) -> ReducedModel:
    """The reduced model of eqs. (12)-(14) for ``params``.

    Args:
        K: lumped stiffness [N m/rad], a (3,) diagonal or a symmetric positive definite (3, 3)
            matrix; default ``params.stiffness`` (identified, from ``models/reduced.toml`` when
            present, else the parameter file's estimate).
        compiled: evaluate the flatness map as compiled C (needs a C compiler; cached).
    """
    Kv = np.asarray(params.stiffness if K is None else K, dtype=float)
    if Kv.shape == (3,):
        Kv = np.diag(Kv)
    if (
        Kv.shape != (3, 3)
        or not np.all(np.isfinite(Kv))
        or not np.allclose(Kv, Kv.T)
        or np.linalg.eigvalsh(Kv).min() <= 0
    ):
        raise InputError(
            "K must be 3 positive stiffnesses or a symmetric positive definite 3 x 3 matrix "
            f"[N m/rad], got {np.asarray(K).tolist()}"
        )
    d = params.drives
    return ReducedModel(
        params=params,
        K=Kv,
        M_M=np.asarray(d.rotor_inertia, dtype=float),
        friction_viscous=np.asarray(d.friction_viscous, dtype=float),
        friction_coulomb=np.asarray(d.friction_coulomb, dtype=float),
        compiled=compiled,
    )

"""Payload identification from what the controller measures while the robot stands still.

The unknowns are the payload parameters theta of :data:`flexsim.model.reduced.PAYLOAD_KEYS`: the
mass m and its centre-of-mass offset c along the tip axis (link 2's x). The data are the motor
angles and speeds the controller received (q_M, dq_M) and the motor torques it commanded
(u_motor) over a window of the settle phase. The accelerometers are not used: at rest they see
gravity, which does not depend on the payload, so eq. (20) carries no information about it.

Method (least squares over the equations of motion, eqs. 12-13, under modulating functions):
the equations are integrated against w(t) = sin^6(pi t / L) on windows of L = ``length``
cycles (:func:`modulating_kernels`); by parts, the integral of w times a derivative is that of
w's derivative times the signal, so no measured signal is differentiated (differentiating
q_A = q_M - K^-1 Q_A twice amplifies the cycle-to-cycle ripple of the command into errors of
tens of N m).

1. The gear torque from the motor side, eq. (12), Q_A = i u - M_M ddq_M - Q_F(dq_M), under w
   and under w'' (the command held over each cycle: w at the cycle's mid-point).
2. The link acceleration behind the gear spring: <ddq_A>_w = <q_M>_w'' - K^-1 <Q_A>_w''.
3. The link side, eq. (13), Q_A = M_A(q_A, theta) ddq_A - Q_G(q_A, theta) (+ quadratic speed
   terms, left out: below 0.03 N m at the settle phase's speeds), is affine in (m, w = m c) up
   to the m c^2 term of the payload's inertia (:func:`theta_terms`, exact derivatives of the
   reduced model's payload-parametric functions). Least squares over every window (moved by
   ``stride``) and axis gives (m, w), then c = w / m.

Assumptions: the friction model of the reduced model (off by default; a real Coulomb friction
holds part of the load at rest, which this method would read as payload); gear and link
stiffness K as identified; the payload a point mass (its own inertia neglected). The unknown
payload makes the nominal controller drift slowly through the whole settle phase (the motor
creeps at 0.03-0.07 rad/s with 3-5 kg), so the dynamic terms are kept rather than assuming
a static pose.

Error estimate: the least-squares covariance from the residuals, inflated by the windows'
overlap (length / stride: neighbouring equations share that many samples). Sensor noise on
the accelerometers enters only through the motion it causes (which is measured); noise on
q_M, dq_M is averaged by the windows. The estimator's lumped masses (eq. 20) do not enter: the
method needs no sensor model beyond q_M, dq_M and the commands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError
from flexsim.model.reduced import COULOMB_SMOOTHING, ReducedModel

__all__ = [
    "IdentificationError",
    "PayloadEstimate",
    "identify_payload",
    "modulating_kernels",
    "theta_terms",
]

FloatArray = NDArray[np.float64]


class IdentificationError(InputError):
    """The data cannot identify the payload (too short a window, a saturated drive, no fit)."""


@dataclass(frozen=True)
class PayloadEstimate:
    """What :func:`identify_payload` found (SI units)."""

    mass: float  # [kg], clipped at 0 (see ``mass_raw``)
    mass_sigma: float  # [kg] standard error
    com_offset: float  # [m] along the tip axis: identified, or the parameter file's
    com_offset_sigma: float  # [m]; nan when not identified
    com_offset_identified: bool
    mass_raw: float  # [kg] the least-squares value (can be < 0: a lighter arm than modelled)
    residual_rms: float  # [N m] misfit of eq. (13), as a mean torque over one modulating window
    n_samples: int
    method: str = "least squares over eqs. (12)-(13), motor side"

    def as_dict(self) -> dict[str, Any]:
        return {
            "payload_identified_kg": self.mass,
            "payload_sigma_kg": self.mass_sigma,
            "payload_raw_kg": self.mass_raw,
            "com_offset_m": self.com_offset,
            "com_offset_sigma_m": None
            if math.isnan(self.com_offset_sigma)
            else self.com_offset_sigma,
            "com_offset_identified": self.com_offset_identified,
            "residual_rms_Nm": self.residual_rms,
            "n_samples": self.n_samples,
            "method": self.method,
        }


def modulating_kernels(length: int, cycle: float) -> tuple[FloatArray, ...]:
    """w(t) = sin^6(pi t / L) on t_k = k T, k = 0..length (L = length T), and its first three
    derivatives (exact), then w and w'' at the mid-points t_k + T/2 (for a command held over
    each cycle). w and its first five derivatives vanish at both ends, so the integral of
    w f^(j) is (-1)^j that of w^(j) f for j <= 3, with no boundary terms."""
    a = math.pi / (length * cycle)

    def at(t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        sn, cs = np.sin(a * t), np.cos(a * t)
        return (
            sn**6,
            6 * a * sn**5 * cs,
            6 * a**2 * (5 * sn**4 * cs**2 - sn**6),
            6 * a**3 * (20 * sn**3 * cs**3 - 16 * sn**5 * cs),
        )

    t = np.arange(length + 1, dtype=float) * cycle
    w, w1, w2, w3 = at(t)
    wm, _, w2m, _ = at(np.asarray(t[:-1] + 0.5 * cycle, dtype=float))
    return w, w1, w2, w3, wm, w2m


def theta_terms(f: ca.Function, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A payload-parametric f(q, theta) (:attr:`ReducedModel.parametric`) split as
    f0 + m f_m + w f_w (+ terms in m c^2) at rows q (n, 3): (f0, f_m, f_w), each (n, size of f),
    with f_w = df/dc at m = 1, c = 0 (the derivative by the moment w = m c)."""
    qs, th = ca.SX.sym("q", 3), ca.SX.sym("theta", 2)
    e = ca.reshape(f(qs, th), -1, 1)
    zero, unit = ca.DM([0.0, 0.0]), ca.DM([1.0, 0.0])
    e0 = ca.substitute(e, th, zero)
    parts = ca.Function(
        "theta_terms",
        [qs],
        [e0, ca.substitute(e, th, unit) - e0, ca.substitute(ca.jacobian(e, th[1]), th, unit)],
    )
    out = parts.map(len(q))(np.asarray(q, dtype=float).T)
    f0, fm, fw = (np.asarray(v).T for v in out)
    return f0, fm, fw


def identify_payload(
    model: ReducedModel,
    q_M: ArrayLike,
    dq_M: ArrayLike,
    u_motor: ArrayLike,
    cycle: float,
    *,
    length: int = 120,
    stride: int = 10,
    com_tolerance: float = 0.01,
    min_mass: float = 0.3,
) -> PayloadEstimate:
    """The payload from n consecutive control cycles (module doc): ``q_M``, ``dq_M`` (n, 3) as
    the controller received them, ``u_motor`` (n, 3) the commands it gave (motor side, u_k held
    from the k-th sample to the next), every ``cycle`` seconds. ``length``: the modulating
    function's support [cycles], moved along the data by ``stride``.

    Raises:
        IdentificationError: too few samples, non-finite data, a saturated drive, or a pose
            that cannot tell mass and offset apart.
    """
    qm, dqm, u = (np.asarray(a, dtype=float) for a in (q_M, dq_M, u_motor))
    n = len(qm)
    if not (qm.shape == dqm.shape == u.shape and qm.ndim == 2 and qm.shape[1] == 3):
        raise IdentificationError(
            f"q_M, dq_M, u_motor must be (n, 3) each, got {qm.shape}, {dqm.shape}, {u.shape}"
        )
    if length < 8 or stride < 1:
        raise IdentificationError(f"length must be >= 8 and stride >= 1, got {length}, {stride}")
    need = length + 3 * stride + 2
    if n < need:
        raise IdentificationError(
            f"{n} samples ({n * cycle:.3g} s) cannot identify the "
            f"payload: need at least {need} ({need * cycle:.3g} s) of the "
            "settle phase"
        )
    if not (np.all(np.isfinite(qm)) and np.all(np.isfinite(dqm)) and np.all(np.isfinite(u))):
        raise IdentificationError("the identification data hold non-finite values")
    lim = np.asarray(model.params.limits.Q_M_motor, dtype=float)
    saturated = np.abs(u) >= lim * (1 - 1e-9)
    if np.any(saturated):
        ax = sorted({int(a) + 1 for a in np.nonzero(saturated)[1]})
        raise IdentificationError(
            f"the drive of axis {ax} is at its torque limit "
            f"({lim.tolist()} N m) during the identification: the payload "
            "is beyond what the motors hold"
        )
    ratio = np.asarray(model.params.drives.gear_ratio, dtype=float)
    M_M, Kinv = np.asarray(model.M_M), np.linalg.inv(model.K)

    def Q_F(dq: FloatArray) -> FloatArray:
        return np.asarray(
            model.friction_viscous * dq + model.friction_coulomb * np.tanh(dq / COULOMB_SMOOTHING)
        )

    # q_A per sample (eq. 12 with a forward difference), only as the gravity terms' argument:
    # its error there is K^-1 M_M ddq_M, about 1e-4 rad
    Q_A_k = ratio * u[:-1] - M_M * np.diff(dqm, axis=0) / cycle - Q_F(dqm[:-1])
    q_A = qm[:-1] - Q_A_k @ Kinv.T
    G0, G_m, G_w = theta_terms(model.parametric["Q_G"], q_A)
    w, w1, w2, w3, wm, w2m = modulating_kernels(length, cycle)
    starts = list(range(0, len(q_A) - length, stride))
    mid = np.array([a + length // 2 for a in starts])
    M0s, M_ms, M_ws = (v.reshape(-1, 3, 3) for v in theta_terms(model.parametric["M_A"], q_A[mid]))
    ys, As = [], []
    for j, a in enumerate(starts):
        k, ku = slice(a, a + length + 1), slice(a, a + length)
        # eq. (12) under <.>_w and <.>_w'', with <ddq_M>_w = -<dq_M>_w'
        Q_w = (ratio * (wm @ u[ku]) + M_M * (w1 @ dqm[k]) - w @ Q_F(dqm[k])) * cycle
        Q_w2 = (ratio * (w2m @ u[ku]) + M_M * (w3 @ dqm[k]) - w2 @ Q_F(dqm[k])) * cycle
        ddq_A = (w2 @ qm[k]) * cycle - Kinv @ Q_w2  # <ddq_A>_w = <q_A>_w''
        # eq. (13) under <.>_w: Q_A = M_A ddq_A - Q_G, the pose nearly constant (mrad) and the
        # quadratic speed terms left out (below 0.03 N m at the settle phase's speeds)
        ys.append(Q_w - M0s[j] @ ddq_A + (w @ G0[k]) * cycle)
        As.append(
            np.stack(
                [M_ms[j] @ ddq_A - (w @ G_m[k]) * cycle, M_ws[j] @ ddq_A - (w @ G_w[k]) * cycle],
                axis=1,
            )
        )
    y = np.concatenate(ys)
    A = np.concatenate(As)
    if np.linalg.matrix_rank(A, tol=1e-6 * np.abs(A).max()) < 2:
        raise IdentificationError(
            "the pose cannot tell the payload mass from its offset "
            "(link 1 vertical or link 2 along gravity)"
        )
    c_nom = float(model.params.payload_com_offset)
    # neighbouring equations share length / stride of their samples: the least-squares
    # covariance is inflated by that overlap
    overlap = length / stride

    def fit(free_offset: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
        if free_offset:
            sol, *_ = np.linalg.lstsq(A, y, rcond=None)
            r = y - A @ sol
            cov = (r @ r) / max(len(y) - 2, 1) * np.linalg.inv(A.T @ A) * overlap
            return np.asarray(sol), cov, r
        col = A[:, 0] + c_nom * A[:, 1]  # w = m c_nom
        mass = float(col @ y / (col @ col))
        r = y - col * mass
        var = (r @ r) / max(len(y) - 1, 1) / (col @ col) * overlap
        return np.array([mass, mass * c_nom]), np.diag([var, 0.0]), r

    (m_hat, w_hat), cov, r = fit(True)
    identified, c_hat, s_c = False, c_nom, math.nan
    if m_hat >= min_mass:
        c_free = w_hat / m_hat
        jac = np.array([-w_hat / m_hat**2, 1.0 / m_hat])  # dc / d(m, w)
        s_c_free = math.sqrt(max(float(jac @ cov @ jac), 0.0))
        if s_c_free <= com_tolerance:
            identified, c_hat, s_c = True, float(c_free), s_c_free
    if not identified:
        (m_hat, w_hat), cov, r = fit(False)
    return PayloadEstimate(
        mass=max(0.0, float(m_hat)),
        mass_sigma=math.sqrt(max(float(cov[0, 0]), 0.0)),
        com_offset=float(c_hat),
        com_offset_sigma=float(s_c),
        com_offset_identified=identified,
        mass_raw=float(m_hat),
        residual_rms=float(np.sqrt(np.mean(r**2))) / float(w.sum() * cycle),
        n_samples=n,
    )

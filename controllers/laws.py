"""The control laws and their per-cycle step, compiled once into one C function.

Per cycle the step takes the (delayed, possibly noisy) measurements y = (q_M, dq_M, 2a_1, 3a_2),
the reference row r = (q_ref, dq_ref, Q_A,ref, dQ_A,ref, u_ref), the gains (12,) and the
derivative filter's state, and returns

    Q_A,est  = eq. (20) at the measured motor angles
    dQ_A,est = the derivative filter (:mod:`flexsim.controllers.filters`) applied to Q_A,est
    u        = u_ref + K_PM (q_ref - q_M) + K_DM (dq_ref - dq_M)
                     + K_PQ (Q_A,ref - Q_A,est) + K_DQ (dQ_A,ref - dQ_A,est)           (17)

(link side; the drive gets u / i, clipped to |Q_M,motor| <= the torque limit). The two
controllers differ only in their references and gains:

* ``ac`` (flatness-based 2-DOF control): u_ref = u_FF = Q_M,d of eq. (16), q_ref, dq_ref = q_M,d,
  dq_M,d of eq. (15); all gains of :mod:`gains`. The joint-torque reference is, by default
  (``torque_reference="consistent"``), eq. (20) applied to the desired motion (q_M,d and the
  accelerometer signals the reduced model predicts along z_d, the elbow's sideways deflection
  of the beam model included, low-passed at :data:`ELBOW_CUTOFF_HZ`) and its dQ_A the same
  derivative filter run over it: the torque error is then zero on a perfectly tracked motion. With
  ``"eq18"`` it is Q_A,d of eq. (18) and dQ_A,d, as the paper writes it; then the estimator's
  lumped-mass error (1-3 % of Q_A) and the filter's delay (5.6 ms) act as a disturbance, which
  on the reduced model costs about 20x in TCP-acceleration tracking (measured, see the tests).
* ``pd`` (the paper's baseline, "a simple PD motor joint controller without a feedforward
  control"): q_ref, dq_ref = q_A,d, dq_A,d (the rigid-robot reference), K_PQ = K_DQ = 0 and
  u_ref = the static gravity torque -Q_G,A(q_A,d) when ``gravity_compensation`` is on (default),
  else 0. Q_A is still estimated and logged.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from flexsim.codegen.library import BoundFunction, MappedEvaluator, compile_function
from flexsim.controllers.estimator import (
    LumpedMasses,
    estimator_basis,
    estimator_expr,
    fit_lumped_masses,
)
from flexsim.controllers.filters import DiscreteFilter, derivative_filter
from flexsim.controllers.gains import Gains, design_gains
from flexsim.infra.errors import InputError
from flexsim.model.reduced import ReducedModel
from flexsim.sim.loop_interface import CONTROL_LOG, GAINS, MEASUREMENT, REFERENCE

__all__ = ["CONTROLLERS", "TORQUE_REFERENCES", "ControlLaw", "make_controller", "reference_rows"]

FloatArray = NDArray[np.float64]

#: controller names accepted by :func:`make_controller` (and ``flexsim simulate --controller``)
CONTROLLERS = ("pd", "ac")
#: what the AC joint-torque loop compares the estimate with
TORQUE_REFERENCES = ("consistent", "eq18")
#: the beam model's elbow deflection in AC's torque reference is quasi-static: it follows the
#: plan's snap, which jumps at every grid node, at once, which the beams (their modes at
#: 4-17 Hz) cannot; above 20 Hz it is only those jumps, which made the stiff gear ring near
#: 100 Hz (measured on the paper's PTPTOM elastic plan, N = 100: true max |dQ_A| 5880 N m/s
#: unsmoothed, 3520 smoothed, the residual vibration within 1 % either way)
ELBOW_CUTOFF_HZ = 20.0


@dataclass(frozen=True)
class ControlLaw:
    """A controller of the family in the module docstring, for one reduced model."""

    name: str  # "pd" or "ac"
    model: ReducedModel  # the controller's (nominal) model: feed-forward, estimator, gains
    gains: Gains
    masses: LumpedMasses
    dQ_filter: DiscreteFilter
    gravity_compensation: bool = True  # pd only
    torque_reference: str = "consistent"  # ac only: "consistent" or "eq18" (see module doc)
    #: ac with the beam model: the elbow IMU's predicted sideways deflection in the torque
    #: reference is low-passed (zero phase) at this frequency (0: not)
    elbow_cutoff_hz: float = ELBOW_CUTOFF_HZ
    info: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.name not in CONTROLLERS:
            raise InputError(f"unknown controller {self.name!r}; valid: {', '.join(CONTROLLERS)}")
        if self.torque_reference not in TORQUE_REFERENCES:
            raise InputError(
                f"torque_reference must be one of {TORQUE_REFERENCES}, got "
                f"{self.torque_reference!r}"
            )

    @cached_property
    def _estimator(self) -> MappedEvaluator:
        q, a1, a2 = ca.SX.sym("q", 3), ca.SX.sym("a1", 3), ca.SX.sym("a2", 3)
        f = ca.Function(
            "Q_A_est", [q, a1, a2], [estimator_expr(self.model, self.masses, q, a1, a2)]
        )
        return MappedEvaluator(f)

    def estimate(self, q_M: FloatArray, a1: FloatArray, a2: FloatArray) -> FloatArray:
        """Eq. (20) at n samples: motor angles and accelerometer readings (n, 3) -> (n, 3)."""
        return self._estimator(q_M, a1, a2)[0]

    @cached_property
    def step_function(self) -> ca.Function:
        """(y, r, gains, x_f) -> (u_motor, log, x_f_next), column vectors in the layouts of
        :mod:`flexsim.sim.loop_interface` (y a MEASUREMENT, r a REFERENCE, gains GAINS, log a
        CONTROL_LOG); u_motor = u / i clipped to the drive's torque limit."""
        Y, R, G = MEASUREMENT, REFERENCE, GAINS
        y = ca.SX.sym("y", Y.size)
        r = ca.SX.sym("r", R.size)
        k = ca.SX.sym("gains", G.size)
        ns = self.dQ_filter.n_states
        xf = ca.SX.sym("x_f", 3 * ns)
        q_M, dq_M, a1, a2 = (y[Y[f]] for f in ("q_M", "dq_M", "a1", "a2"))
        m = k[G["masses"]]  # eq. (20)'s masses are an input: a payload change compiles nothing
        b1, b2 = estimator_basis(self.model, q_M, a1, a2)
        Q_est = m[0] * b1 + m[1] * b2
        F = self.dQ_filter
        A, B, C = ca.DM(F.A), ca.DM(F.B), ca.DM(F.C).T
        xs, dQ = [], []
        for c in range(3):
            x = xf[c * ns : (c + 1) * ns]
            dQ.append(C @ x + F.D * Q_est[c])
            xs.append(A @ x + B * Q_est[c])
        dQ_est = ca.vertcat(*dQ)
        u = (
            r[R["u_ref"]]
            + k[G["K_PM"]] * (r[R["q_ref"]] - q_M)
            + k[G["K_DM"]] * (r[R["dq_ref"]] - dq_M)
            + k[G["K_PQ"]] * (r[R["Q_A_ref"]] - Q_est)
            + k[G["K_DQ"]] * (r[R["dQ_A_ref"]] - dQ_est)
        )
        lim = ca.DM(self.model.params.limits.Q_M_motor)
        u_motor = ca.fmin(ca.fmax(u / ca.DM(self.model.params.drives.gear_ratio), -lim), lim)
        log = {"u_motor": u_motor, "Q_A_est": Q_est, "dQ_A_est": dQ_est}
        return ca.Function(
            f"ctl_{self.name}",
            [y, r, k, xf],
            [u_motor, ca.vertcat(*(log[f] for f, _ in CONTROL_LOG.fields)), ca.vertcat(*xs)],
            ["y", "r", "gains", "x_f"],
            ["u_motor", "log", "x_f_next"],
        )

    @cached_property
    def compiled_step_function(self) -> ca.Function:
        """:attr:`step_function` compiled to C (cached on disk; looked up once per law)."""
        return compile_function(self.step_function, enabled=self.model.compiled)

    def bound_step(self) -> BoundFunction:
        """The compiled step with preallocated buffers (see :class:`BoundFunction`)."""
        return BoundFunction(self.compiled_step_function)

    def filter_state(self, Q_A0: FloatArray) -> FloatArray:
        """Filter state (3 n_s,) at rest with Q_A,est held at Q_A0 (so dQ_A,est starts at 0)."""
        return np.concatenate([self.dQ_filter.steady_state(float(v)) for v in Q_A0])

    def gain_vector(self) -> FloatArray:
        """The step's runtime parameters (:data:`flexsim.sim.loop_interface.GAINS`): the gains of
        eq. (17), then the lumped masses of eq. (20)."""
        return np.concatenate([self.gains.vector(), [self.masses.m2, self.masses.m3]])

    def references(self, z: FloatArray, flat: dict[str, FloatArray]) -> FloatArray:
        """Reference rows (n, 15) from the desired flat output z (5, n, 3) and its flat map."""
        return reference_rows(self, z, flat)

    def feedforward(self, z: FloatArray, flat: dict[str, FloatArray]) -> FloatArray:
        """u_ref (n, 3), link side: the last three columns of :meth:`references`. AC: Q_M,d of
        eq. (16); PD: the static gravity torque at q_A,d (with gravity compensation) or 0."""
        if self.name == "ac":
            return flat["Q_M"]
        if not self.gravity_compensation:
            return np.zeros((z.shape[1], 3))
        return self.model.static_torque(z[0])

    def describe(self) -> dict[str, object]:
        return {
            "controller": self.name,
            "gains": self.gains.as_dict(),
            "lumped_masses_kg": [self.masses.m2, self.masses.m3],
            "dQ_filter": {
                "cutoff_hz": self.dQ_filter.cutoff_hz,
                "order": self.dQ_filter.order,
                "delay_s": self.dQ_filter.delay_s,
            },
            "gravity_compensation": self.gravity_compensation if self.name == "pd" else None,
            "torque_reference": self.torque_reference if self.name == "ac" else None,
            "elbow_cutoff_hz": self.elbow_cutoff_hz if self.name == "ac" else None,
            **self.info,
        }


def reference_rows(law: ControlLaw, z: FloatArray, flat: dict[str, FloatArray]) -> FloatArray:
    """(n, 15) = q_ref, dq_ref, Q_A,ref, dQ_A,ref, u_ref for ``law`` (see module docstring).

    ``z`` must be sampled at the control cycle (the derivative filter runs over it)."""
    n = z.shape[1]
    if law.name == "ac":
        if law.torque_reference == "eq18":
            Q_ref, dQ_ref = flat["Q_A"], flat["dQ_A"]
        else:
            imu = law.model.imu(*z)
            a1 = imu["a1"]
            if law.model.beam_compliance and law.elbow_cutoff_hz:
                rigid = law.model.imu(z[0], z[1], z[2])["a1"]
                a1 = rigid + _smooth(
                    a1 - rigid, law.elbow_cutoff_hz, law.model.params.sensors.control_cycle
                )
            Q_ref = law.estimate(flat["q_M"], a1, imu["a2"])
            dQ_ref = law.dQ_filter.apply(Q_ref)
        return np.hstack([flat["q_M"], flat["dq_M"], Q_ref, dQ_ref, law.feedforward(z, flat)])
    zero = np.zeros((n, 3))
    return np.hstack([z[0], z[1], zero, zero, law.feedforward(z, flat)])


def _smooth(x: FloatArray, cutoff_hz: float, dt: float) -> FloatArray:
    """Zero-phase 2nd-order Butterworth low-pass along the samples (n, 3) of a signal that is
    zero at rest: filtered over its support and 0.2 s either side only, so the result does
    not depend on how long the rest around it is."""
    from scipy.signal import butter, sosfiltfilt

    on = np.flatnonzero(np.any(x != 0.0, axis=1))
    out = np.zeros_like(x)
    if on.size == 0:
        return out
    pad = round(0.2 / dt)
    a, b = max(on[0] - pad, 0), min(on[-1] + pad + 1, len(x))
    sos = butter(2, cutoff_hz, fs=1.0 / dt, output="sos")
    out[a:b] = sosfiltfilt(sos, x[a:b], axis=0)
    return out


def make_controller(
    name: str,
    model: ReducedModel,
    *,
    gains: Gains | None = None,
    masses: LumpedMasses | None = None,
    cutoff_hz: float = 40.0,
    gravity_compensation: bool = True,
    torque_reference: str = "consistent",
) -> ControlLaw:
    """The ``pd`` or ``ac`` controller for ``model`` with the default gain rule and filter.

    Raises:
        ValueError: for an unknown name (lists the valid ones).
    """
    if name not in CONTROLLERS:
        raise InputError(f"unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}")
    g = gains or design_gains(model)
    if name == "pd":
        g = g.without_torque_feedback()
    return ControlLaw(
        name=name,
        model=model,
        gains=g,
        masses=masses or fit_lumped_masses(model),
        dQ_filter=derivative_filter(model.params.sensors.control_cycle, cutoff_hz),
        gravity_compensation=gravity_compensation,
        torque_reference=torque_reference,
    )

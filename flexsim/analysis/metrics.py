"""Vibration and load metrics of a closed-loop run, defined once for every experiment.

* **TCP acceleration error**: ``a2 - a2_des``, the TCP accelerometer (sensor frame, gravity
  included as an accelerometer reads it) minus what the reduced model predicts for the desired
  motion. At rest the two agree up to the static sag, so the error is the vibration plus the
  tracking error.
* ``rms_tcp_acc_error``: RMS of its Euclidean norm during the motion (0 <= t <= t_e) [m/s^2].
* ``residual_vibration``: the peak of its Euclidean norm in the first
  :data:`RESIDUAL_WINDOW` seconds of the hold after the motion [m/s^2].
* ``residual_low`` / ``residual_high``: the same peak of the error's slow and fast parts, split
  at :data:`RESIDUAL_BAND_EDGE` (4 Hz) by a zero-phase 4th-order Butterworth low-pass over the
  motion and the hold (the slow part the low-pass output, the fast part the rest). 4 Hz lies
  between the well-damped first closed-loop pair of the arm (1.4-2.2 Hz with AC) and its
  lightly damped second out-of-plane mode (6.6-14 Hz), so ``residual_low`` is a tracking
  error carried into the hold and ``residual_high`` a ringing mode.
* ``residual_axis_share``: the error's energy in the residual window per TCP sensor axis
  (x, y, z; sums to 1); y is perpendicular to the arm plane.
* ``stop_error``: |a2 - a2_des| at the end of the motion, t = t_e [m/s^2].
* ``max_abs_Q_A`` / ``max_abs_dQ_A``: the largest true gear spring torque (the real robot's Q_A)
  and its rate, per axis, from the start of the motion to the end of the run [N m, N m/s].
* ``max_sigma_b_ratio``: the largest bending stress of eq. (34) over sigma_max of eq. (35), from
  the beams' own first-hinge moments (virtual strain gauges); ``max_sigma_b_ratio_est`` the same
  from the accelerometer-based Q_A of eq. (20), as the paper computed it.
* ``max_sigma_b_combined_ratio``: eq. (34) takes one bending direction at a time; the corner of
  the square tube carries both, (|M_in| + |M_out|) / W at each beam's first hinge, over
  sigma_max (NaN for a plant without beams).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.model.params import RobotParams
from flexsim.model.stress import bending_stress
from flexsim.sim.runlog import RunLog

__all__ = [
    "RESIDUAL_BAND_EDGE",
    "RESIDUAL_WINDOW",
    "RunMetrics",
    "case_metrics",
    "dQ_A_true",
    "max_abs",
    "residual_axis_share",
    "residual_bands",
    "residual_vibration",
    "residual_vibration_per_axis",
    "rms_tcp_acc_error",
    "sigma_b_combined",
    "sigma_b_est",
    "stop_error",
    "tcp_acc_error",
]

FloatArray = NDArray[np.float64]
#: length of the hold window in which the residual vibration is measured [s]
RESIDUAL_WINDOW = 0.5
#: where ``residual_low`` ends and ``residual_high`` begins [Hz] (module doc)
RESIDUAL_BAND_EDGE = 4.0


def tcp_acc_error(run: RunLog) -> FloatArray:
    """(n, 3) measured minus desired TCP acceleration (sensor frame) [m/s^2]."""
    return np.asarray(run["a2"] - run["a2_des"])


def _norm(e: FloatArray) -> FloatArray:
    return np.asarray(np.linalg.norm(e, axis=1))


def rms_tcp_acc_error(run: RunLog) -> float:
    """RMS of |a2 - a2_des| during the motion [m/s^2]."""
    e = _norm(tcp_acc_error(run))[run.phase("motion")]
    return float(np.sqrt(np.mean(e**2)))


def _hold_window(run: RunLog, window: float) -> NDArray[np.bool_]:
    """Mask of the first ``window`` seconds after the motion; ValueError if the hold is shorter."""
    held = run.t[-1] - run.duration
    if not run.phase("hold").any() or held < window - 1e-9:
        raise InputError(
            f"residual vibration needs a hold of >= {window} s after the motion; this run holds "
            f"{max(held, 0.0):.3f} s"
        )
    return np.asarray(run.phase("hold") & (run.t <= run.duration + window + 1e-12))


def residual_vibration(run: RunLog, window: float = RESIDUAL_WINDOW) -> float:
    """Peak |a2 - a2_des| in the first ``window`` seconds after the motion [m/s^2]."""
    return float(np.max(_norm(tcp_acc_error(run))[_hold_window(run, window)]))


def residual_vibration_per_axis(run: RunLog, window: float = RESIDUAL_WINDOW) -> list[float]:
    """Peak |a2 - a2_des| per sensor axis (x, y, z) in the same window [m/s^2]."""
    peak = np.max(np.abs(tcp_acc_error(run)[_hold_window(run, window)]), axis=0)
    return [float(v) for v in peak]


def residual_bands(
    run: RunLog, window: float = RESIDUAL_WINDOW, edge_hz: float = RESIDUAL_BAND_EDGE
) -> tuple[float, float]:
    """(slow, fast): peak |e| of the error below and above ``edge_hz`` in the residual window
    [m/s^2]; the split is a zero-phase 4th-order Butterworth low-pass over the motion and the
    hold, so neither part lags the other."""
    from scipy.signal import butter, sosfiltfilt  # scipy.signal takes 1.5 s to import

    mask = _hold_window(run, window)
    after = ~run.phase("settle")
    e = tcp_acc_error(run)[after]
    dt = float(np.median(np.diff(run.t)))
    sos = butter(4, edge_hz, fs=1.0 / dt, output="sos")
    low = sosfiltfilt(sos, e, axis=0)
    w = mask[after]
    return float(np.max(_norm(low[w]))), float(np.max(_norm((e - low)[w])))


def residual_axis_share(run: RunLog, window: float = RESIDUAL_WINDOW) -> list[float]:
    """Share of the error's energy in the residual window per sensor axis (x, y, z)."""
    e2 = np.sum(tcp_acc_error(run)[_hold_window(run, window)] ** 2, axis=0)
    total = float(np.sum(e2))
    return [float(v / total) if total > 0 else 0.0 for v in e2]


def stop_error(run: RunLog) -> float:
    """|a2 - a2_des| at the last cycle of the motion, t = t_e [m/s^2]."""
    k = int(np.flatnonzero(run.phase("motion"))[-1])
    return float(_norm(tcp_acc_error(run)[k : k + 1])[0])


def dQ_A_true(run: RunLog) -> FloatArray:
    """(n, 3) rate of the true gear spring torque, central differences at the cycle [N m/s]."""
    return np.asarray(np.gradient(run["Q_A_true"], run.t, axis=0))


def max_abs(x: FloatArray, run: RunLog) -> FloatArray:
    """Per-axis max |x| from the start of the motion to the end of the run (settle excluded)."""
    return np.asarray(np.max(np.abs(x[~run.phase("settle")]), axis=0))


def sigma_b_est(run: RunLog, params: RobotParams) -> FloatArray:
    """(n, 3) bending stress of eq. (34) from the accelerometer-based Q_A of eq. (20) [Pa]."""
    return bending_stress(run["Q_A_est"], params.tube)


def sigma_b_combined(run: RunLog, params: RobotParams) -> FloatArray:
    """(n, 2) bending stress at the corner of beam 1's and beam 2's first hinge,
    (|M_in| + |M_out|) / W [Pa]; (n, 0) without beam moments (the reduced plant)."""
    m_in, m_out = run["bending_moment"], run["bending_moment_out"]
    n = m_in.shape[1] // 2
    if n == 0:
        return np.zeros((len(run.t), 0))
    both = np.abs(m_in[:, [0, n]]) + np.abs(m_out[:, [0, n]])
    return bending_stress(both, params.tube)


@dataclass(frozen=True)
class RunMetrics:
    """Every metric of the module doc for one run (:func:`case_metrics`): m/s^2 for the
    accelerations, N m and N m/s per axis for the torques, fractions of sigma_max for the
    stresses (eq. 34, ``_est`` from the IMU-based Q_A; ``max_sigma_b_combined_ratio`` the tube
    corner, both directions). :meth:`as_dict` and :meth:`from_dict` are its JSON form."""

    rms_tcp_acc_error: float
    residual_vibration: float
    residual_vibration_per_axis: list[float]
    residual_low: float
    residual_high: float
    residual_axis_share: list[float]
    stop_error: float
    max_abs_Q_A: list[float]
    max_abs_dQ_A: list[float]
    max_abs_Q_A_est: list[float]
    max_abs_dQ_A_est: list[float]
    max_sigma_b_ratio: float
    max_sigma_b_ratio_est: float
    max_sigma_b_combined_ratio: float

    def as_dict(self) -> dict[str, Any]:
        """Name -> value (floats, and lists of three for the per-axis ones)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunMetrics:
        """The metrics of :meth:`as_dict`; other keys are left out.

        Raises:
            InputError: a metric missing from ``d``."""
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [k for k in names if k not in d]
        if missing:
            raise InputError(f"run metrics: missing {', '.join(missing)}")
        return cls(**{k: d[k] for k in names})


def case_metrics(run: RunLog, params: RobotParams) -> RunMetrics:
    """Every metric of the module doc for one run (:class:`RunMetrics`), the torques and
    stresses after the settle phase."""
    smax = params.tube.sigma_max
    comb = sigma_b_combined(run, params)
    combined = float(np.max(max_abs(comb, run)) / smax) if comb.shape[1] else float("nan")
    low, high = residual_bands(run)
    return RunMetrics(
        rms_tcp_acc_error=rms_tcp_acc_error(run),
        residual_vibration=residual_vibration(run),
        residual_vibration_per_axis=residual_vibration_per_axis(run),
        residual_low=low,
        residual_high=high,
        residual_axis_share=residual_axis_share(run),
        stop_error=stop_error(run),
        max_abs_Q_A=max_abs(run["Q_A_true"], run).tolist(),
        max_abs_dQ_A=max_abs(dQ_A_true(run), run).tolist(),
        max_abs_Q_A_est=max_abs(run["Q_A_est"], run).tolist(),
        max_abs_dQ_A_est=max_abs(run["dQ_A_est"], run).tolist(),
        max_sigma_b_ratio=float(np.max(max_abs(run["sigma_b"], run)) / smax),
        max_sigma_b_ratio_est=float(np.max(max_abs(sigma_b_est(run, params), run)) / smax),
        max_sigma_b_combined_ratio=combined,
    )

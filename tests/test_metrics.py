"""The vibration and load metrics on synthetic run logs with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.analysis.metrics import (
    case_metrics,
    dQ_A_true,
    max_abs,
    residual_axis_share,
    residual_bands,
    residual_vibration,
    residual_vibration_per_axis,
    rms_tcp_acc_error,
    sigma_b_est,
    stop_error,
)
from flexsim.model.params import RobotParams
from flexsim.sim.runlog import RUN_FIELDS, RunLog

DT = 4e-4


def _run(duration: float = 0.5, settle: float = 0.1, hold: float = 0.6) -> RunLog:
    t = np.arange(-settle, duration + hold + DT / 2, DT)
    fields = {k: np.zeros((len(t), 3)) for k in RUN_FIELDS}
    fields["bending_moment"] = np.zeros((len(t), 2))
    fields["bending_moment_out"] = np.zeros((len(t), 2))
    return RunLog(t, fields, None, {"trajectory_duration_s": duration})


def test_rms_and_residual_vibration_known_signals() -> None:
    r = _run()
    T = r.duration
    motion, hold = r.phase("motion"), r.phase("hold")
    r["a2"][motion] = [3.0, 4.0, 0.0]  # |e| = 5 during the motion
    r["a2_des"][:] = [0.0, 0.0, 9.81]
    r["a2"][~motion] = [0.0, 0.0, 9.81]
    # a decaying 12 Hz oscillation on y after the motion, peak 0.8 at its start
    th = r.t[hold] - T
    osc = 0.8 * np.exp(-5 * th) * np.cos(2 * np.pi * 12 * th)
    r["a2"][hold, 1] += osc
    peak = np.max(np.abs(osc[th <= 0.5]))  # the first sample after the motion: 0.798
    r["a2"][r.t > T + 0.5, 1] += 2.0  # outside the 0.5 s window: must not count
    r["a2"][motion, 2] = 9.81
    assert rms_tcp_acc_error(r) == pytest.approx(5.0)
    assert residual_vibration(r) == pytest.approx(peak, rel=1e-12)
    assert peak > 0.79
    per_axis = residual_vibration_per_axis(r)
    assert per_axis[0] == 0.0 and per_axis[1] == pytest.approx(peak, rel=1e-12)


def test_residual_bands_split_a_slow_error_from_a_ringing_mode() -> None:
    """A 2 Hz error of 0.6 m/s^2 on y plus a 12 Hz one of 0.2 m/s^2 on x, over the whole
    run: the low band holds the first, the high band the second, to the filter's accuracy
    (the zero-phase 4th-order Butterworth at 4 Hz passes 99.6 % at 2 Hz, 1e-7 at 12 Hz), and
    the energy shares over the 0.5 s window (whole periods of both) are 0.6^2 : 0.2^2."""
    r = _run(hold=2.0)
    t = r.t
    r["a2"][:, 1] = 0.6 * np.sin(2 * np.pi * 2.0 * t + 0.3)
    r["a2"][:, 0] = 0.2 * np.sin(2 * np.pi * 12.0 * t)
    low, high = residual_bands(r)
    assert low == pytest.approx(0.6, rel=1e-2)
    assert high == pytest.approx(0.2, rel=2e-2)
    share = residual_axis_share(r)
    assert sum(share) == pytest.approx(1.0)
    assert share[1] / share[0] == pytest.approx(9.0, rel=0.01) and share[2] == 0.0


def test_stop_error_is_the_error_at_the_end_of_the_motion() -> None:
    r = _run()
    k = int(np.flatnonzero(r.phase("motion"))[-1])
    r["a2"][k] = [0.0, 3.0, 4.0]
    r["a2"][k + 1 :] = 100.0  # after t_e: not the stop
    assert stop_error(r) == pytest.approx(5.0)


def test_residual_vibration_needs_a_long_enough_hold() -> None:
    with pytest.raises(ValueError, match=r"hold of >= 0.5 s .* holds 0.200 s"):
        residual_vibration(_run(hold=0.2))


def test_dQ_A_true_is_the_rate_and_max_abs_skips_settle() -> None:
    r = _run()
    r["Q_A_true"][:] = np.outer(r.t, [100.0, -50.0, 0.0])
    np.testing.assert_allclose(dQ_A_true(r), np.tile([100.0, -50.0, 0.0], (len(r.t), 1)))
    r["Q_A_true"][r.phase("settle")] = 1e6  # before the motion: excluded
    np.testing.assert_allclose(max_abs(r["Q_A_true"], r), [110.0, 55.0, 0.0], rtol=1e-9)


def test_sigma_b_ratios(params: RobotParams) -> None:
    r = _run()
    W, smax = params.tube.section_modulus, params.tube.sigma_max
    r["Q_A_est"][:] = [0.5 * smax * W, 0.0, 0.0]
    r["sigma_b"][:] = [0.0, 0.0, -1.5 * smax]
    np.testing.assert_allclose(sigma_b_est(r, params)[:, 0], 0.5 * smax)
    m = case_metrics(r, params)
    assert m.max_sigma_b_ratio == pytest.approx(1.5)
    assert m.max_sigma_b_ratio_est == pytest.approx(0.5)

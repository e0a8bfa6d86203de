"""The causal filter that approximates dQ_A/dt from the estimated Q_A (paper, section "Discussion").

Design (scipy.signal): an ideal differentiator s in series with a Butterworth low-pass of order n
and cutoff f_c, H(s) = s L(s), discretised at the control cycle by the bilinear transform with
the cutoff pre-warped, and realised as a discrete state space (A, B, C, D) per channel. Below f_c
it differentiates with a delay equal to the low-pass group delay (for n = 2: sqrt(2) / (2 pi f_c),
e.g. 5.6 ms at 40 Hz); above f_c it rolls off as f^(1-n), so accelerometer noise and the beams'
higher modes are not amplified the way a backward difference would amplify them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError

__all__ = ["DiscreteFilter", "derivative_filter"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DiscreteFilter:
    """A SISO discrete state space x+ = A x + B u, y = C x + D u, applied per channel."""

    A: FloatArray  # (s, s)
    B: FloatArray  # (s,)
    C: FloatArray  # (s,)
    D: float
    dt: float  # sample period [s]
    cutoff_hz: float
    order: int

    @property
    def n_states(self) -> int:
        return int(self.A.shape[0])

    @property
    def delay_s(self) -> float:
        """Group delay at low frequency (0.01 f_c) [s]: how late the derivative arrives."""
        import scipy.signal  # 0.7 s to import: only where a filter is made or used

        b, a = self.transfer_function()
        w = np.array([2 * np.pi * 0.01 * self.cutoff_hz * self.dt])
        _, gd = scipy.signal.group_delay((b, a), w)
        return float(gd[0] * self.dt)

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        import scipy.signal  # 0.7 s to import: only where a filter is made or used

        b, a = scipy.signal.ss2tf(self.A, self.B[:, None], self.C[None, :], np.array([[self.D]]))
        return np.asarray(b[0], dtype=float), np.asarray(a, dtype=float)

    def gain(self, f_hz: ArrayLike) -> NDArray[np.complex128]:
        """Complex frequency response at ``f_hz`` (compare with the ideal j 2 pi f)."""
        import scipy.signal  # 0.7 s to import: only where a filter is made or used

        b, a = self.transfer_function()
        w = 2 * np.pi * np.asarray(f_hz, dtype=float) * self.dt
        _, h = scipy.signal.freqz(b, a, worN=w)
        return np.asarray(h)

    def steady_state(self, u0: float) -> FloatArray:
        """State for a constant input u0 held forever (the derivative output is then 0)."""
        return np.asarray(np.linalg.solve(np.eye(self.n_states) - self.A, self.B * u0), float)

    def apply(self, u: ArrayLike) -> FloatArray:
        """Filter a sampled signal u (n,) or (n, channels) offline, starting from the steady
        state of its first sample (``scipy.signal.lfilter`` on the same transfer function)."""
        import scipy.signal  # 0.7 s to import: only where a filter is made or used

        ua = np.asarray(u, dtype=float)
        uu = ua if ua.ndim == 2 else ua[:, None]
        b, a = self.transfer_function()
        zi = scipy.signal.lfilter_zi(b, a)[:, None] * uu[0][None, :]
        y, _ = scipy.signal.lfilter(b, a, uu, axis=0, zi=zi)
        y = np.asarray(y, dtype=float)
        return y if ua.ndim == 2 else y[:, 0]


def derivative_filter(dt: float, cutoff_hz: float = 40.0, order: int = 2) -> DiscreteFilter:
    """s times an order-``order`` Butterworth low-pass at ``cutoff_hz``, sampled at ``dt``.

    Raises:
        ValueError: if the cutoff is not below the Nyquist frequency 1 / (2 dt), or order < 1.
    """
    import scipy.signal  # 0.7 s to import: only where a filter is made or used

    nyquist = 0.5 / dt
    if not 0 < cutoff_hz < nyquist:
        raise InputError(
            f"cutoff_hz must be in (0, {nyquist:g}) Hz for dt = {dt:g} s, got {cutoff_hz}"
        )
    if order < 1:
        raise InputError(f"order must be >= 1, got {order}")
    fs = 1.0 / dt
    wc = 2 * fs * np.tan(np.pi * cutoff_hz / fs)  # pre-warped so the cutoff lands at f_c
    b_lp, a_lp = scipy.signal.butter(order, wc, analog=True)
    b_s = np.polymul(b_lp, [1.0, 0.0])  # times s
    b_s = b_s[-len(a_lp) :] if len(b_s) > len(a_lp) else b_s  # drop the leading zero
    bz, az = scipy.signal.bilinear(b_s, a_lp, fs)
    A, B, C, D = scipy.signal.tf2ss(bz, az)
    return DiscreteFilter(
        A=np.asarray(A, dtype=float),
        B=np.asarray(B, dtype=float)[:, 0],
        C=np.asarray(C, dtype=float)[0],
        D=float(np.asarray(D)[0, 0]),
        dt=dt,
        cutoff_hz=cutoff_hz,
        order=order,
    )

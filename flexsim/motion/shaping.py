"""Input shapers: ZV, ZVD, EI and their products, for one or several vibration modes.

A shaper is a train of impulses A_i delta(t - tau_i), sum A_i = 1, tau_0 = 0. Convolving a
rest-to-rest signal x(t) with it,

    y(t) = sum_i A_i x(t - tau_i),

gives a signal with the same end points that does not excite a mode of natural frequency
omega and damping ratio zeta (ZV), and stays insensitive to errors in omega (ZVD, EI). Every
derivative is shaped alike, so a four times continuously differentiable x (a chain of eq. 28 or
30 with a piecewise-constant fourth derivative) gives a y of the same kind, lasting tau_last
longer. For a mode with damped period T_d = 1 / (f sqrt(1 - zeta^2)) and
K = exp(-zeta pi / sqrt(1 - zeta^2)) (Singer & Seering 1990; Singhose et al. 1994):

* ZV:  A ~ (1, K),                          tau = (0, T_d / 2)
* ZVD: A ~ (1, 2 K, K^2),                   tau = (0, T_d / 2, T_d)
* EI:  A ~ ((1 + V) / 4, (1 - V) / 2 K, (1 + V) / 4 K^2), tau = (0, T_d / 2, T_d),
  with V the tolerated residual (5 %): the undamped extra-insensitive shaper with each impulse
  weighted by exp(-zeta omega tau_i), as ZV and ZVD are (exact at zeta = 0; at the modelled
  frequency of a damped mode it leaves V K^2 / sum_i B_i K^i, 3.8 % at zeta = 0.08).
* ZVDD: A ~ (1, 3 K, 3 K^2, K^3), tau = (0, T_d / 2, T_d, 3 T_d / 2).
* EI2 (two-hump EI, Singhose, Seering & Singer 1997): with X = (V^2 (sqrt(1 - V^2) + 1))^(1/3),
  A_1 = A_4 = (3 X^2 + 2 X + 3 V^2) / (16 X), A_2 = A_3 = 1/2 - A_1, tau = k T_d / 2, k = 0..3.
* EI3 (three-hump EI): A_1 = A_5 = (1 + 3 V + 2 sqrt(2 V (V + 1))) / 16, A_2 = A_4 = (1 - V) / 4,
  A_3 = 1 - 2 (A_1 + A_2), tau = k T_d / 2, k = 0..4. EI2 and EI3 weighted by K^k like EI.
* SI (specified insensitivity, Singhose, Seering & Singer 1994): the shortest train of impulses
  at multiples of T_d / 2 whose residual stays <= V over the whole band f (1 -+ b) with the
  mode's damping, its amplitudes from a linear program (the residual's modulus bounded by a
  16-sided polygon, so the exact residual is within 2 % of the bound). Its band b is the
  shaper's ``band``.

Their insensitivity (the band, as a fraction of f, over which the undamped residual stays
<= 5 %): ZV +-3 %, ZVD +-14 %, EI +-20 %, ZVDD +-24 %, EI2 +-36 %, EI3 +-48 %
(:func:`insensitivity`).

:func:`residual_ratio` is the classical percentage residual: the amplitude a shaped step
leaves in the mode over the amplitude the unshaped step leaves. :class:`ShapedChain` shapes any
chain evaluator (the planners' splines, a sampled trajectory's flat output).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError

__all__ = [
    "SHAPERS",
    "ShapedChain",
    "Shaper",
    "insensitivity",
    "make_shaper",
    "residual_ratio",
    "si_amplitudes",
]

FloatArray = NDArray[np.float64]

#: shaper kinds of :func:`make_shaper` (and ``flexsim plan --shaper``)
SHAPERS = ("none", "zv", "zvd", "ei", "zvdd", "ei2", "ei3", "si")
#: tolerated residual of the EI, EI2, EI3 and SI shapers
EI_TOLERANCE = 0.05
#: the most impulses an SI shaper may have (11 half periods: wider bands take longer shapers)
SI_MAX_IMPULSES = 12


@dataclass(frozen=True)
class Shaper:
    """Impulse amplitudes (sum 1) and delays [s] (ascending, the first 0), and what made them."""

    amplitudes: FloatArray
    delays: FloatArray
    modes: tuple[tuple[str, float, float], ...] = ()  # (kind, frequency [Hz], zeta) per factor
    #: the frequency band of its SI factors (fraction of their frequency); 0 without one
    band: float = 0.0

    def __post_init__(self) -> None:
        A = np.asarray(self.amplitudes, dtype=float)
        tau = np.asarray(self.delays, dtype=float)
        if A.ndim != 1 or A.shape != tau.shape or A.size == 0:
            raise InputError(
                f"amplitudes and delays must be equal-length 1-D arrays, got "
                f"{A.shape} and {tau.shape}"
            )
        if not (np.all(np.isfinite(A)) and np.all(A > 0) and abs(A.sum() - 1.0) < 1e-9):
            raise InputError(f"amplitudes must be positive and sum to 1, got {A.tolist()}")
        if not (np.all(np.isfinite(tau)) and tau[0] == 0.0 and np.all(np.diff(tau) >= 0)):
            raise InputError(f"delays must start at 0 and ascend, got {tau.tolist()}")
        object.__setattr__(self, "amplitudes", A)
        object.__setattr__(self, "delays", tau)

    @property
    def duration(self) -> float:
        """How much longer a shaped signal lasts [s]."""
        return float(self.delays[-1])

    @property
    def is_identity(self) -> bool:
        return self.amplitudes.size == 1

    def __mul__(self, other: Shaper) -> Shaper:
        """The convolution of two shapers (one impulse per pair; equal delays merged)."""
        A = np.outer(self.amplitudes, other.amplitudes).ravel()
        tau = np.add.outer(self.delays, other.delays).ravel()
        order = np.argsort(tau, kind="stable")
        A, tau = A[order], tau[order]
        keep = np.concatenate([[True], np.diff(tau) > 1e-12])
        groups = np.cumsum(keep) - 1
        merged = np.bincount(groups, weights=A)
        return Shaper(
            merged / merged.sum(), tau[keep], self.modes + other.modes, max(self.band, other.band)
        )

    @classmethod
    def from_modes(cls, modes: Sequence[tuple[str, float, float]], band: float = 0.0) -> Shaper:
        """The product of one shaper per (kind, frequency [Hz], zeta); ``band`` for SI."""
        out = IDENTITY
        for kind, f, z in modes:
            out = out * make_shaper(kind, [f], z, band=band)
        return out

    def quantized(self, h: float) -> tuple[Shaper, NDArray[np.int64]]:
        """(shaper, delays in intervals): every delay a whole number of intervals of ``h``.

        A shaper made of modes keeps its structure: each factor's half damped period is
        rounded to a multiple of h, so each factor still cancels its mode, at the frequency
        that period implies (``modes`` holds it). A bare impulse train has each delay rounded."""
        if not (math.isfinite(h) and h > 0):
            raise InputError(f"interval must be > 0 s, got {h!r}")
        if self.modes:
            modes = []
            for kind, f, z in self.modes:
                half, _ = _damped(f, z)
                m = max(1, round(half / h))
                modes.append((kind, 0.5 / (m * h * math.sqrt(1.0 - z**2)), z))
            q = Shaper.from_modes(modes, self.band)
        else:
            q = Shaper(self.amplitudes, np.round(self.delays / h) * h)
        return q, np.round(q.delays / h).astype(np.int64)

    def time_scaled(self, c: float) -> Shaper:
        """The same impulses with every delay times ``c`` (mode frequencies divided by c)."""
        return Shaper(
            self.amplitudes,
            self.delays * c,
            tuple((k, f / c, z) for k, f, z in self.modes),
            self.band,
        )

    def frequency_error(self, other: Shaper) -> float:
        """Largest relative frequency difference between this shaper's modes and ``other``'s
        (the same modes, e.g. quantized); 0 for shapers without modes."""
        if not self.modes:
            return 0.0
        return max(abs(b[1] / a[1] - 1.0) for a, b in zip(self.modes, other.modes, strict=True))

    def describe(self) -> dict[str, Any]:
        return {
            "amplitudes": self.amplitudes.tolist(),
            "delays_s": self.delays.tolist(),
            "modes": [{"kind": k, "frequency_hz": f, "damping_ratio": z} for k, f, z in self.modes],
            "duration_s": self.duration,
            **({"band": self.band} if self.band else {}),
        }

    @classmethod
    def from_description(cls, d: dict[str, Any]) -> Shaper:
        modes = tuple(
            (m["kind"], float(m["frequency_hz"]), float(m["damping_ratio"]))
            for m in d.get("modes", [])
        )
        return cls(
            np.asarray(d["amplitudes"]), np.asarray(d["delays_s"]), modes, float(d.get("band", 0.0))
        )

    def shape(self, x: Callable[[FloatArray], FloatArray], t: ArrayLike) -> FloatArray:
        """sum_i A_i x(t - tau_i) for a signal evaluator x(t) (any leading shape, time on axis
        1, e.g. (5, n, d) derivatives) that holds its end values outside its time span."""
        tt = np.asarray(t, dtype=float)
        out: FloatArray | None = None
        for a, d in zip(self.amplitudes, self.delays, strict=True):
            term = a * x(tt - d)
            out = term if out is None else out + term
        assert out is not None
        return out


IDENTITY = Shaper(np.ones(1), np.zeros(1))


def _damped(frequency_hz: float, zeta: float) -> tuple[float, float]:
    """(half damped period [s], K) of a mode."""
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise InputError(f"shaper frequency must be > 0 Hz, got {frequency_hz!r}")
    if not (math.isfinite(zeta) and 0 <= zeta < 1):
        raise InputError(f"shaper damping ratio must be in [0, 1), got {zeta!r}")
    root = math.sqrt(1.0 - zeta**2)
    return 0.5 / (frequency_hz * root), math.exp(-zeta * math.pi / root)


def _ei2(V: float) -> list[float]:
    X = (V**2 * (math.sqrt(1.0 - V**2) + 1.0)) ** (1.0 / 3.0)
    a1 = (3 * X**2 + 2 * X + 3 * V**2) / (16 * X)
    return [a1, 0.5 - a1, 0.5 - a1, a1]


def _ei3(V: float) -> list[float]:
    a1 = (1 + 3 * V + 2 * math.sqrt(2 * V * (V + 1))) / 16
    a2 = (1 - V) / 4
    return [a1, a2, 1 - 2 * (a1 + a2), a2, a1]


def si_amplitudes(
    frequency_hz: float, zeta: float, band: float, tolerance: float = EI_TOLERANCE
) -> FloatArray:
    """The SI shaper's amplitudes (module doc): for n = 2, 3, ... impulses at k T_d / 2, the
    linear program min t s.t. the residual's projection on 16 directions <= t at 41
    frequencies over f (1 -+ band), sum A = 1, A >= 0; the first n whose optimum is within
    ``tolerance``.

    Raises:
        ValueError: a band no train of :data:`SI_MAX_IMPULSES` impulses covers."""
    from scipy.optimize import linprog

    if not (math.isfinite(band) and 0 < band < 1):
        raise InputError(f"SI shaper band must be a fraction in (0, 1), got {band!r}")
    half, _ = _damped(frequency_hz, zeta)
    f = frequency_hz * np.linspace(1 - band, 1 + band, 41)
    w = 2 * np.pi * f
    wd = w * math.sqrt(1.0 - zeta**2)
    dirs = np.exp(-1j * np.pi * np.arange(16) / 8)
    for n in range(2, SI_MAX_IMPULSES + 1):
        tau = np.arange(n) * half
        # residual(f) = exp(-zeta w tau_n) |sum_i A_i exp((zeta w + i w_d) tau_i)|
        E = np.exp(np.outer(zeta * w, tau - tau[-1]) + 1j * np.outer(wd, tau))
        rows = (dirs[:, None, None] * E[None, :, :]).real.reshape(-1, n)
        A_ub = np.hstack([rows, -np.ones((rows.shape[0], 1))])
        cost = np.zeros(n + 1)
        cost[-1] = 1.0
        res = linprog(
            cost,
            A_ub=A_ub,
            b_ub=np.zeros(rows.shape[0]),
            A_eq=np.hstack([np.ones((1, n)), np.zeros((1, 1))]),
            b_eq=[1.0],
            bounds=[(0, None)] * n + [(0, None)],
            method="highs",
        )
        if res.success and res.x[-1] <= tolerance / 1.02:
            A = np.maximum(res.x[:n], 0.0)
            return np.asarray(A / A.sum())
    raise InputError(
        f"no SI shaper of up to {SI_MAX_IMPULSES} impulses keeps the residual "
        f"<= {tolerance:g} over +-{100 * band:.0f} % of {frequency_hz:g} Hz; "
        "ask for a narrower band (--shaper-band)"
    )


def insensitivity(
    shaper: Shaper, frequency_hz: float, zeta: float = 0.0, tolerance: float = EI_TOLERANCE
) -> float:
    """The half width (fraction of ``frequency_hz``) of the band around it in which the
    shaper's residual stays <= ``tolerance`` (searched on a 0.1 % grid up to +-90 %)."""
    frac = np.linspace(0.0, 0.9, 901)
    ok = np.ones_like(frac, dtype=bool)
    for sign in (1.0, -1.0):
        res = residual_ratio(shaper, frequency_hz * (1 + sign * frac), zeta)
        ok &= res <= tolerance * (1 + 1e-9)  # EI's residual at its frequency is the tolerance
    bad = np.flatnonzero(~ok)
    return float(frac[bad[0] - 1]) if bad.size and bad[0] > 0 else (0.0 if bad.size else 0.9)


def make_shaper(
    kind: str,
    frequencies_hz: Sequence[float] | float = (),
    damping: Sequence[float] | float = 0.0,
    *,
    band: float = 0.0,
) -> Shaper:
    """The ``kind`` shaper (:data:`SHAPERS`) for every frequency, multiplied together.

    Args:
        frequencies_hz: natural frequencies of the modes [Hz].
        damping: their damping ratios (one for all, or one per frequency).
        band: for "si", the frequency band to cover, a fraction of each frequency.
    Raises:
        ValueError: an unknown kind, no frequency for a shaper, a bad frequency, damping or
            band.
    """
    if kind not in SHAPERS:
        raise InputError(f"unknown shaper {kind!r}; valid: {', '.join(SHAPERS)}")
    freqs = [float(f) for f in np.atleast_1d(np.asarray(frequencies_hz, dtype=float))]
    if kind == "none":
        return IDENTITY
    if not freqs:
        raise InputError(f"shaper {kind!r} needs at least one frequency (--shaper-freq HZ)")
    zetas = [float(z) for z in np.atleast_1d(np.asarray(damping, dtype=float))]
    if len(zetas) == 1:
        zetas *= len(freqs)
    if len(zetas) != len(freqs):
        raise InputError(
            f"give one damping ratio or one per frequency: {len(freqs)} "
            f"frequencies, {len(zetas)} damping ratios"
        )
    out = IDENTITY
    for f, z in zip(freqs, zetas, strict=True):
        half, K = _damped(f, z)
        V = EI_TOLERANCE
        undamped = {
            "zv": [1.0, 1.0],
            "zvd": [1.0, 2.0, 1.0],
            "zvdd": [1.0, 3.0, 3.0, 1.0],
            "ei": [(1 + V) / 4, (1 - V) / 2, (1 + V) / 4],
        }
        if kind == "si":
            a = si_amplitudes(f, z, band)
        else:
            base = undamped.get(kind) or (_ei2(V) if kind == "ei2" else _ei3(V))
            a = np.asarray(base) * K ** np.arange(len(base))
        tau = np.arange(len(a), dtype=float) * half
        out = out * Shaper(a / a.sum(), tau, ((kind, f, z),), band if kind == "si" else 0.0)
    return out


def residual_ratio(shaper: Shaper, frequency_hz: ArrayLike, zeta: float = 0.0) -> FloatArray:
    """Residual vibration of a mode (frequency_hz, zeta) after the shaper's impulses, relative to
    a single unit impulse, each read just after its last impulse (Singer & Seering's V):
    exp(-zeta w tau_n) |sum A_i exp((zeta w + i w_d) tau_i)|."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    w = 2 * np.pi * f
    wd = w * np.sqrt(1.0 - zeta**2)
    tau = shaper.delays
    terms = shaper.amplitudes[None, :] * np.exp(np.outer(zeta * w, tau) + 1j * np.outer(wd, tau))
    return np.asarray(np.exp(-zeta * w * tau[-1]) * np.abs(terms.sum(axis=1)))


@dataclass(frozen=True)
class ShapedChain:
    """A chain evaluator (t (n,) -> (5, n, d) derivatives, rest outside [0, T]) shaped."""

    source: Callable[[FloatArray], FloatArray]
    source_duration: float
    shaper: Shaper

    @property
    def duration(self) -> float:
        return self.source_duration + self.shaper.duration

    def derivatives(self, t: ArrayLike) -> FloatArray:
        T = self.source_duration

        def held(tt: FloatArray) -> FloatArray:
            x = np.array(self.source(np.clip(tt, 0.0, T)))
            outside = (tt < 0.0) | (tt > T)
            x[1:, outside] = 0.0  # at rest before and after: only the position is held
            return x

        return self.shaper.shape(held, t)

"""Input shapers (flexsim.motion.shaping): known analytic answers on a linear oscillator."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from flexsim.motion.chain import ChainSpline
from flexsim.motion.shaping import ShapedChain, Shaper, insensitivity, make_shaper, residual_ratio


def _residual_amplitude(f_hz: float, zeta: float, shaper: Shaper, *, t_move: float) -> float:
    """Amplitude of the free vibration x'' + 2 zeta w x' + w^2 x = w^2 u(t) left after a shaped
    ramp-to-step input u (a fast linear ramp of length t_move, shaped), integrated exactly by
    the matrix exponential of the linear system."""
    w = 2 * np.pi * f_hz
    sys = scipy.signal.StateSpace(
        [[0, 1], [-(w**2), -2 * zeta * w]], [[0], [w**2]], [[1, 0]], [[0]]
    )
    T_end = t_move + shaper.duration
    t = np.linspace(0.0, T_end + 3.0 / f_hz, 20001)
    ramp = np.clip(t / t_move, 0.0, 1.0)
    u = sum(
        a * np.clip((t - d) / t_move, 0.0, 1.0)
        for a, d in zip(shaper.amplitudes, shaper.delays, strict=True)
    )
    assert np.isclose(u[-1], ramp[-1])
    _, _, x = scipy.signal.lsim(sys, u, t)
    after = t > T_end
    # free vibration about the final value 1: amplitude from position and velocity
    e, v = x[after, 0] - 1.0, x[after, 1]
    wd = w * np.sqrt(1 - zeta**2)
    amp = np.sqrt(e**2 + ((v + zeta * w * e) / wd) ** 2)
    return float(amp[0])


@pytest.mark.parametrize("kind", ["zv", "zvd", "ei"])
@pytest.mark.parametrize("zeta", [0.0, 0.08])
def test_shaped_step_leaves_no_vibration(kind: str, zeta: float) -> None:
    # a step (a ramp much shorter than the period) through the shaper: ZV and ZVD leave no
    # residual vibration at the design frequency; EI leaves what residual_ratio says (5 %
    # undamped). Each amplitude is read just after its input ends (the classical definition:
    # the shaper gets no credit for the decay during its delay).
    f = 10.0
    t_move = 1e-3
    shaper = make_shaper(kind, f, zeta)
    unshaped = _residual_amplitude(f, zeta, Shaper(np.ones(1), np.zeros(1)), t_move=t_move)
    assert unshaped > 0.9  # a step excites the oscillator fully
    ratio = _residual_amplitude(f, zeta, shaper, t_move=t_move) / unshaped
    expected = residual_ratio(shaper, f, zeta)[0]
    if kind == "ei":
        assert ratio == pytest.approx(expected, abs=2e-3)
        assert expected == pytest.approx(0.05, abs=0.015)
    else:
        assert ratio < 2e-3


def test_residual_vibration_formula() -> None:
    zv = make_shaper("zv", 10.0)
    zvd = make_shaper("zvd", 10.0)
    ei = make_shaper("ei", 10.0)
    np.testing.assert_allclose(residual_ratio(zv, 10.0), 0.0, atol=1e-12)
    np.testing.assert_allclose(residual_ratio(zvd, 10.0), 0.0, atol=1e-12)
    assert residual_ratio(ei, 10.0)[0] == pytest.approx(0.05, abs=1e-12)
    # insensitivity: 10 % off the design frequency, ZV leaves ~16 %, ZVD ~2.4 %, EI < 5 %
    assert residual_ratio(zv, 11.0)[0] == pytest.approx(np.abs(np.cos(np.pi / 2 * 1.1)), rel=1e-9)
    assert residual_ratio(zvd, 11.0)[0] == pytest.approx(np.cos(np.pi / 2 * 1.1) ** 2, rel=1e-9)
    assert residual_ratio(ei, 11.0)[0] < 0.05
    # damped: the damped shapers cancel the damped mode
    assert residual_ratio(make_shaper("zvd", 14.0, 0.08), 14.0, 0.08)[0] < 1e-12


def test_shaper_algebra_and_errors() -> None:
    a = make_shaper("zv", 10.0)
    b = make_shaper("zv", 14.0)
    ab = a * b
    assert ab.amplitudes.sum() == pytest.approx(1.0)
    assert ab.duration == pytest.approx(a.duration + b.duration)
    assert len(ab.modes) == 2
    # equal delays merge: ZV * ZV at one frequency is ZVD
    np.testing.assert_allclose((a * a).amplitudes, make_shaper("zvd", 10.0).amplitudes)
    assert make_shaper("none").is_identity
    with pytest.raises(ValueError, match="unknown shaper 'zz'"):
        make_shaper("zz", 10.0)
    with pytest.raises(ValueError, match="needs at least one frequency"):
        make_shaper("zvd", [])
    with pytest.raises(ValueError, match="frequency must be > 0"):
        make_shaper("zv", -3.0)
    with pytest.raises(ValueError, match="damping ratio"):
        make_shaper("zv", 3.0, 1.5)
    with pytest.raises(ValueError, match="sum to 1"):
        Shaper(np.array([0.5, 0.6]), np.array([0.0, 0.1]))


def test_quantized_shaper_keeps_its_structure() -> None:
    s = make_shaper("zvd", 13.95, 0.077)
    q, shifts = s.quantized(3e-3)
    assert shifts.tolist() == [0, 12, 24]
    np.testing.assert_allclose(q.delays, shifts * 3e-3)
    # the quantized shaper cancels its mode at the frequency the rounded period implies
    assert residual_ratio(q, q.modes[0][1], 0.077)[0] < 1e-12
    assert s.frequency_error(q) == pytest.approx(abs(q.modes[0][1] / 13.95 - 1.0))


def _rest_to_rest(u: np.ndarray) -> ChainSpline:
    """A chain from rest whose controls are corrected (least norm) to end at rest."""
    n = u.shape[0]
    E = np.stack(
        [
            ChainSpline.from_controls(1.0, np.zeros((4, 1)), np.eye(n)[:, [k]]).nodes[-1, 1:, 0]
            for k in range(n)
        ],
        axis=1,
    )  # (3, n): end derivatives 1..3 per unit control
    u = u - E.T @ np.linalg.solve(E @ E.T, E @ u)
    spl = ChainSpline.from_controls(1.0, np.zeros((4, u.shape[1])), u)
    assert np.max(np.abs(spl.nodes[-1, 1:])) < 1e-9
    return spl


def test_shaped_chain_is_a_chain() -> None:
    # a shaped chain with delays on its grid has the same end points, every derivative shaped,
    # and lasts the shaper's delay longer
    rng = np.random.default_rng(1)
    spl = _rest_to_rest(rng.normal(size=(20, 2)))
    shaper = make_shaper("zvd", 1.0 / (2 * 0.15))  # half period 0.15 s = 3 intervals
    sc = ShapedChain(spl.derivatives, spl.T, shaper)
    assert sc.duration == pytest.approx(1.3)
    t = np.linspace(0.0, 1.3, 301)
    y = sc.derivatives(t)
    h = 1e-6
    for j in range(3):  # the fourth derivative jumps at the knots: checked directly below
        fd = (sc.derivatives(t[1:-1] + h)[j] - sc.derivatives(t[1:-1] - h)[j]) / (2 * h)
        np.testing.assert_allclose(y[j + 1, 1:-1], fd, atol=1e-4 * (1 + np.abs(fd).max()))
    direct = sum(
        a * spl.derivatives(t - d)[4] * ((t - d >= 0) & (t - d <= 1.0))[:, None]
        for a, d in zip(shaper.amplitudes, shaper.delays, strict=True)
    )
    np.testing.assert_allclose(y[4], direct, atol=1e-12)
    np.testing.assert_allclose(y[0, -1], spl.derivatives([1.0])[0, 0], atol=1e-12)
    np.testing.assert_allclose(y[1:4][:, [0, -1]], 0.0, atol=1e-9)


def test_robust_shapers_closed_forms() -> None:
    """ZVDD is ZVD convolved with ZV; EI2 and EI3 have the closed forms of Singhose, Seering and
    Singer (1997) at V = 5 %, and their published insensitivities: the normalised widths of
    the band with residual <= 5 % are 0.40 (EI), 0.72 (EI2), 0.96 (EI3); ZVDD 0.48."""
    f = 10.0
    np.testing.assert_allclose(make_shaper("zvdd", f).amplitudes, [1 / 8, 3 / 8, 3 / 8, 1 / 8])
    zvdd_damped = make_shaper("zvdd", f, 0.08)
    product = make_shaper("zvd", f, 0.08) * make_shaper("zv", f, 0.08)
    np.testing.assert_allclose(zvdd_damped.amplitudes, product.amplitudes)
    V = 0.05
    X = (V**2 * (np.sqrt(1 - V**2) + 1)) ** (1 / 3)
    a1 = (3 * X**2 + 2 * X + 3 * V**2) / (16 * X)
    np.testing.assert_allclose(make_shaper("ei2", f).amplitudes, [a1, 0.5 - a1, 0.5 - a1, a1])
    b1, b2 = (1 + 3 * V + 2 * np.sqrt(2 * V * (V + 1))) / 16, (1 - V) / 4
    np.testing.assert_allclose(
        make_shaper("ei3", f).amplitudes, [b1, b2, 1 - 2 * (b1 + b2), b2, b1]
    )
    for kind, width in (("ei", 0.40), ("ei2", 0.72), ("ei3", 0.96), ("zvdd", 0.48)):
        s = make_shaper(kind, f)
        assert 2 * insensitivity(s, f) == pytest.approx(width, abs=0.01), kind
        band = np.linspace(1 - insensitivity(s, f), 1 + insensitivity(s, f), 401) * f
        if kind != "zvdd":  # the humps reach the tolerance exactly
            assert np.max(residual_ratio(s, band)) == pytest.approx(V, rel=1e-3)
    # a shaped step on the oscillator leaves what the formula says (EI2 at 1.2 f)
    s = make_shaper("ei2", f, 0.05)
    unshaped = _residual_amplitude(12.0, 0.05, Shaper(np.ones(1), np.zeros(1)), t_move=1e-3)
    ratio = _residual_amplitude(12.0, 0.05, s, t_move=1e-3) / unshaped
    assert ratio == pytest.approx(residual_ratio(s, 12.0, 0.05)[0], abs=2e-3)


@pytest.mark.parametrize("band", [0.1, 0.25, 0.4])
def test_si_shaper_keeps_the_band_at_the_least_duration(band: float) -> None:
    """The SI shaper keeps the residual within 5 % over f (1 -+ band) with the mode's damping,
    and is no longer than the shortest closed-form shaper that does (one impulse fewer would
    not: its linear program's optimum exceeds the tolerance)."""
    f, zeta = 9.0, 0.06
    s = make_shaper("si", f, zeta, band=band)
    grid = f * np.linspace(1 - band, 1 + band, 401)
    assert np.max(residual_ratio(s, grid, zeta)) <= 0.05
    covering = [
        k
        for k in ("zvd", "ei", "zvdd", "ei2", "ei3")
        if insensitivity(make_shaper(k, f, zeta), f, zeta) >= band
    ]
    shortest = min(make_shaper(k, f, zeta).duration for k in covering)
    assert s.duration <= shortest + 1e-12
    q, shifts = s.quantized(s.delays[1] / 3)  # planned in: the band survives quantization
    assert q.band == band and shifts.tolist() == [3 * k for k in range(len(s.delays))]
    with pytest.raises(ValueError, match="band must be a fraction"):
        make_shaper("si", f, zeta, band=0.0)
    with pytest.raises(ValueError, match="narrower band"):
        make_shaper("si", f, zeta, band=0.95)

"""Controllers: the derivative filter, the eq.-(20) estimator, the gain rule, the compiled step."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from flexsim.codegen.library import BoundFunction, compile_function
from flexsim.controllers.estimator import fit_lumped_masses
from flexsim.controllers.filters import derivative_filter
from flexsim.controllers.gains import axis_damping, design_gains
from flexsim.controllers.laws import make_controller
from flexsim.model.reduced import ReducedModel


def test_derivative_filter_differentiates_with_the_stated_delay() -> None:
    f = derivative_filter(4e-4, cutoff_hz=40.0, order=2)
    # second-order Butterworth: group delay sqrt(2) / (2 pi f_c) at low frequency
    assert f.delay_s == pytest.approx(np.sqrt(2) / (2 * np.pi * 40.0), rel=0.02)
    t = np.arange(0.0, 2.0, 4e-4)
    w = 2 * np.pi * 3.0
    y = f.apply(np.sin(w * t))
    ideal = w * np.cos(w * (t - f.delay_s))
    settled = t > 0.2
    assert np.max(np.abs(y - ideal)[settled]) < 0.01 * w
    # above the cutoff it attenuates instead of amplifying like a backward difference
    assert abs(f.gain(200.0)) < 0.1 * 2 * np.pi * 200.0
    # a constant input from the steady state gives exactly zero derivative
    np.testing.assert_allclose(f.apply(np.full(100, 37.0)), 0.0, atol=1e-9)


def test_offline_filter_equals_the_state_space_recursion_the_controller_runs() -> None:
    f = derivative_filter(4e-4)
    u = np.cumsum(np.random.default_rng(0).normal(size=(400, 2)), axis=0)
    y = f.apply(u)
    for c in range(2):
        x = f.steady_state(u[0, c])
        for k in range(len(u)):
            assert y[k, c] == pytest.approx(f.C @ x + f.D * u[k, c], abs=1e-9 * (1 + abs(y[k, c])))
            x = f.A @ x + f.B * u[k, c]


def test_derivative_filter_rejects_bad_cutoff() -> None:
    with pytest.raises(ValueError, match=r"cutoff_hz must be in \(0, 1250\) Hz .* got 2000"):
        derivative_filter(4e-4, cutoff_hz=2000.0)


def test_lumped_masses_reproduce_the_exact_joint_torque(model: ReducedModel) -> None:
    m = fit_lumped_masses(model)
    p = model.params
    tubes = p.tube.mass_per_length * float(np.sum(p.link_lengths))
    lumped = p.bodies.elbow_housing.mass + p.bodies.tip.mass
    # the two points carry the housings and most of the tubes, never more than all of it
    assert m.m2 > p.bodies.elbow_housing.mass and m.m3 > p.bodies.tip.mass
    assert lumped < m.m2 + m.m3 < lumped + tubes
    # eq. (20)'s only approximation (point masses) costs a few percent of Q_A
    assert np.all(m.fit_rms < 0.03 * m.Q_A_rms)


def test_gain_rule_is_stable_and_the_torque_loop_adds_damping(model: ReducedModel) -> None:
    g = design_gains(model)
    zeta_ac, zeta_pd = (
        np.array(g.rule[k]) for k in ("min_damping_ratio_ac", "min_damping_ratio_pd")
    )
    assert np.all(zeta_pd > 0) and np.all(zeta_ac >= zeta_pd - 1e-9)
    assert zeta_ac[2] > 2 * zeta_pd[2]  # axis 3: the light link, where PD alone damps badly
    z = axis_damping(1.5, 10.0, 5000.0, 1000.0, 100.0, 1.0, 0.0)
    assert np.all(z > 0)
    assert np.min(axis_damping(1.5, 10.0, 5000.0, -1000.0, 0.0, 0.0, 0.0)) < 0  # unstable: seen
    with pytest.raises(ValueError, match="bandwidth_ratio"):
        design_gains(model, bandwidth_ratio=0.0)


def test_unknown_controller_is_named(model: ReducedModel) -> None:
    with pytest.raises(ValueError, match="unknown controller 'lqr'; valid: pd, ac"):
        make_controller("lqr", model)


def test_bound_function_matches_a_plain_call() -> None:
    x, y = ca.SX.sym("x", 4), ca.SX.sym("y", 2)
    f = ca.Function("bound_test", [x, y], [ca.sin(x) * y[0], ca.vertcat(y, x[0] ** 2)])
    b = BoundFunction(compile_function(f))
    b.inputs[0][:] = [0.1, 0.2, 0.3, 0.4]
    b.inputs[1][:] = [2.0, 3.0]
    b()
    ref = f(b.inputs[0], b.inputs[1])
    np.testing.assert_allclose(b.outputs[0], np.asarray(ref[0]).ravel(), atol=1e-15)
    np.testing.assert_allclose(b.outputs[1], np.asarray(ref[1]).ravel(), atol=1e-15)
    target = np.zeros(4)
    b.bind_output(0, target)
    b()
    np.testing.assert_allclose(target, np.asarray(ref[0]).ravel(), atol=1e-15)
    with pytest.raises(ValueError, match="contiguous float64"):
        b.bind_output(0, np.zeros(3))


def test_codegen_optimisation_level_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """FLEXSIM_CODEGEN_OPT raises the level of large generated code (the planners' point
    libraries); small code is always -O1; a bad value is named."""
    from flexsim.codegen import library as codegen

    monkeypatch.delenv(codegen.OPT_ENV, raising=False)
    assert codegen._opt_level(10**6) == "-O0"
    assert codegen._opt_level(100) == "-O1"
    monkeypatch.setenv(codegen.OPT_ENV, "1")
    assert codegen._opt_level(10**6) == "-O1"
    monkeypatch.setenv(codegen.OPT_ENV, "fast")
    with pytest.raises(ValueError, match=r"FLEXSIM_CODEGEN_OPT must be 0, 1 or 2.*'fast'"):
        codegen._opt_level(10**6)


def test_cached_library_prefers_the_optimised_build(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, loaded_libraries: list[str]
) -> None:
    """A library built once with FLEXSIM_CODEGEN_OPT=1 is what later runs load."""
    from flexsim.codegen import library as codegen

    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 2)
    builds: list[int] = []

    def build() -> list[ca.Function]:
        builds.append(1)
        return [ca.Function("tiny_g", [x], [ca.sin(x) * 60000.0])]

    loaded = loaded_libraries
    monkeypatch.delenv(codegen.OPT_ENV, raising=False)
    f0 = codegen.cached_library("tiny", "k" * 20, ["tiny_g"], build)["tiny_g"]
    monkeypatch.setenv(codegen.OPT_ENV, "1")
    codegen.cached_library("tiny", "k" * 20, ["tiny_g"], build)
    monkeypatch.delenv(codegen.OPT_ENV)
    f = codegen.cached_library("tiny", "k" * 20, ["tiny_g"], build)["tiny_g"]
    assert len(builds) == 2  # -O0 once, -O1 once, then a hit
    assert loaded[-1].endswith("-O1.so") and not loaded[0].endswith("-O1.so")
    np.testing.assert_allclose(np.asarray(f([0.1, 0.2])), np.asarray(f0([0.1, 0.2])))

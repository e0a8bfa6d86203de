"""Reduced model of eqs. (12)-(14) and the flatness maps (15)-(16): verified, not assumed."""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.model.params import RobotParams, with_overrides
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.path import Path
from flexsim.planners.polynomial import PathPolynomial

T_REF = 1.05  # the paper's figure-6 reference duration [s]


def _poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(-3, 3, n), rng.uniform(-1.3, 1.3, n), rng.uniform(-2.9, 2.9, n)]
    )


def test_mass_matrix_symmetric_positive_definite(model: ReducedModel) -> None:
    for q in _poses(200):
        M = model.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 1e-3


def test_mass_matrix_is_the_linear_part_of_the_inverse_dynamics(model: ReducedModel) -> None:
    f = model.functions["Q_A_inv"]
    rng = np.random.default_rng(3)
    for q in _poses(20, 1):
        dq = rng.normal(size=3)
        ddq = rng.normal(size=3)
        lin = np.asarray(f(q, dq, ddq) - f(q, dq, np.zeros(3))).ravel()
        np.testing.assert_allclose(lin, model.mass_matrix(q) @ ddq, atol=1e-10)


def test_gravity_is_minus_gradient_of_potential(model: ReducedModel) -> None:
    V = model.functions["energy"]  # with zero velocities and q_M = q_A: just V(q_A)
    h = 1e-6
    for q in _poses(20, 2):
        grad = np.zeros(3)
        for j in range(3):
            dq = np.zeros(3)
            dq[j] = h
            xp = np.concatenate([q + dq, np.zeros(3), q + dq, np.zeros(3)])
            xm = np.concatenate([q - dq, np.zeros(3), q - dq, np.zeros(3)])
            grad[j] = (float(V(xp)) - float(V(xm))) / (2 * h)
        np.testing.assert_allclose(model.gravity_torque(q), -grad, atol=1e-6)
        static = np.asarray(model.functions["Q_A_inv"](q, np.zeros(3), np.zeros(3))).ravel()
        np.testing.assert_allclose(static, -model.gravity_torque(q), atol=1e-10)


def test_gravity_torque_by_hand(model: ReducedModel, params: RobotParams) -> None:
    """Outstretched horizontal arm: axis-2 torque is the sum of m g x over the moving bodies."""
    m_tube = params.tube.mass_per_length
    b = params.bodies
    expect = 9.81 * (m_tube * 0.5 + b.elbow_housing.mass * 1.0 + m_tube * 1.5 + b.tip.mass * 2.0)
    Q_G = model.gravity_torque([0.3, 0.0, 0.0])
    assert Q_G[0] == pytest.approx(0.0, abs=1e-12)
    assert -Q_G[1] == pytest.approx(expect, rel=1e-12)
    assert -Q_G[2] == pytest.approx(9.81 * (m_tube * 0.5 + b.tip.mass * 1.0), rel=1e-12)


def test_static_state_is_an_equilibrium(model: ReducedModel) -> None:
    for q in _poses(10, 4):
        x = model.static_state(q)
        dx = model.rhs(x, -model.gravity_torque(q))  # motor holds the spring torque
        np.testing.assert_allclose(dx, 0.0, atol=1e-9)


def test_energy_conserved_without_input(params: RobotParams) -> None:
    """The paper's lumped model (eq. 14 with one K) conserves its energy; with the beams'
    quasi-static out-of-plane deflection (flexsim.model.lateral) the model has no potential for
    it."""
    lumped = with_overrides(params, {"reduced.beam_compliance": False})
    model = build_reduced_model(lumped)  # friction is zero in the default file
    q0 = np.array([0.2, 0.3, -1.0])
    x0 = model.static_state(q0)
    x0[3:6] = [0.5, -0.4, 0.8]  # motor velocity kick
    x0[9:12] = [-0.3, 0.6, 0.2]  # link velocity kick
    _, x = model.simulate((0.0, 2.0), x0, t_eval=np.linspace(0, 2, 401), rtol=1e-12, atol=1e-13)
    E = np.array([model.energy(xi) for xi in x])
    kinetic0 = E[0] - model.energy(np.concatenate([x0[:3], np.zeros(3), x0[6:9], np.zeros(3)]))
    # drift normalised by the energy that is really exchanged (the initial kinetic energy),
    # which is stricter than normalising by E, whose gravity zero is arbitrary
    drift = np.max(np.abs(E - E[0])) / kinetic0
    assert drift < 1e-6
    assert np.ptp(x[:, 6:9]) > 0.05  # it really moved


def _reference(line: Path) -> PathPolynomial:
    return PathPolynomial(line, T_REF)


@pytest.mark.parametrize("friction", [False, True])
def test_flatness_is_exact(params: RobotParams, line: Path, friction: bool) -> None:
    """Q_M from eq. (16), fed to the forward dynamics, reproduces z = q_A (eq. 15 consistent)."""
    p = params
    if friction:
        p = with_overrides(
            params,
            {
                "drives.friction_viscous": [2.0, 3.0, 1.0],
                "drives.friction_coulomb": [1.0, 2.0, 0.5],
            },
        )
    model = build_reduced_model(p)
    ref = _reference(line)

    def Q_M(t: float, x: np.ndarray) -> np.ndarray:
        return model.flat_outputs(ref.flat_output(np.array([t]))[:, 0, :])["Q_M"]

    x0 = model.consistent_state(ref.flat_output(np.array([0.0]))[:, 0, :])
    t_eval = np.linspace(0.0, T_REF, 211)
    _, x = model.simulate((0.0, T_REF), x0, Q_M, t_eval=t_eval, rtol=1e-11, atol=1e-12)
    z = ref.flat_output(t_eval)
    err = np.max(np.abs(x[:, 6:9] - z[0]))
    assert err < 1e-6
    assert np.max(np.abs(x[:, 0:3] - model.flat_outputs(z)["q_M"])) < 1e-6
    assert np.ptp(z[0][:, 0]) > 0.5  # the reference really moves


def _central(f: np.ndarray, h: float) -> np.ndarray:
    return (f[2:] - f[:-2]) / (2 * h)


def test_flat_map_derivatives_match_finite_differences(model: ReducedModel, line: Path) -> None:
    ref = _reference(line)
    h = 1e-5
    t = np.linspace(0.05, T_REF - 0.05, 40)
    for ti in t:
        tt = np.array([ti - h, ti, ti + h])
        f = model.flat_outputs(ref.flat_output(tt))
        for val, der in (("q_M", "dq_M"), ("dq_M", "ddq_M"), ("Q_A", "dQ_A"), ("dQ_A", "ddQ_A")):
            fd = _central(f[val], h)[0]
            scale = np.max(np.abs(f[der])) + 1.0
            np.testing.assert_allclose(f[der][1], fd, atol=2e-6 * scale, err_msg=der)
    # Q_M = M_M ddq_M + Q_A, and Q_A = K (q_M - q_A - e1 w): eqs. (12), (14), (15')
    z = ref.flat_output(t)
    f = model.flat_outputs(z)
    lateral = model.functions["lateral"]
    w = np.array([float(lateral(*(zk[i] for zk in z[:3]))) for i in range(len(t))])
    assert model.beam_compliance and np.max(np.abs(w)) > 1e-3  # the beams' share is there
    defl = f["q_M"] - z[0]
    defl[:, 0] -= w
    np.testing.assert_allclose(f["Q_A"], defl @ model.K_spring.T, atol=1e-9)
    np.testing.assert_allclose(f["Q_M"], model.M_M * f["ddq_M"] + f["Q_A"], atol=1e-9)
    np.testing.assert_allclose(f["Q_M_motor"], f["Q_M"] / model.params.drives.gear_ratio)


def test_path_chain_rule_matches_finite_differences(line: Path) -> None:
    ref = _reference(line)
    h = 1e-5
    for ti in np.linspace(0.05, T_REF - 0.05, 25):
        z = ref.flat_output(np.array([ti - h, ti, ti + h]))
        for k in range(4):
            fd = _central(z[k], h)[0]
            scale = np.max(np.abs(z[k + 1])) + 1.0
            np.testing.assert_allclose(z[k + 1][1], fd, atol=2e-6 * scale, err_msg=f"order {k + 1}")
    # TCP on the line at every sample, at rest at both ends
    z = ref.flat_output(np.linspace(0, T_REF, 101))
    _, tcp = line.kinematics.fk(z[0])
    sig = ref.sigma_derivatives(np.linspace(0, T_REF, 101))[0]
    np.testing.assert_allclose(tcp, line.points(sig), atol=1e-12)
    for k in range(1, 5):
        np.testing.assert_allclose(z[k][[0, -1]], 0.0, atol=1e-9)


def test_imu_outputs(model: ReducedModel, line: Path) -> None:
    ref = _reference(line)
    h = 1e-5
    kin = model.kinematics
    for ti in np.linspace(0.05, T_REF - 0.05, 15):
        tt = np.array([ti - h, ti, ti + h])
        z = ref.flat_output(tt)
        imu = model.imu(z[0], z[1], z[2])
        elbow, tcp = kin.fk(z[0])
        fd_e = (elbow[2] - 2 * elbow[1] + elbow[0]) / h**2
        fd_t = (tcp[2] - 2 * tcp[1] + tcp[0]) / h**2
        np.testing.assert_allclose(imu["acc_elbow_world"][1], fd_e, atol=2e-3)
        np.testing.assert_allclose(imu["acc_tcp_world"][1], fd_t, atol=2e-3)
        # gyro: body rates from finite differences of the link-2 rotation
        R = [np.asarray(kin.frames(q)[2]) for q in z[0]]
        W = R[1].T @ (R[2] - R[0]) / (2 * h)
        np.testing.assert_allclose(imu["gyro2"][1], [W[2, 1], W[0, 2], W[1, 0]], atol=1e-6)
    # at rest an accelerometer reads +g upward, whatever its orientation
    q = kin.ik(line.points([0.3])[0])
    imu = model.imu(q, np.zeros(3), np.zeros(3))
    for k in ("a1", "a2"):
        assert np.linalg.norm(imu[k]) == pytest.approx(9.81)


def test_flat_outputs_shapes(model: ReducedModel) -> None:
    z = np.zeros((5, 7, 3))
    z[0] = [0.1, 0.2, -1.0]
    out = model.flat_outputs(z)
    assert all(v.shape == (7, 3) for v in out.values())
    single = model.flat_outputs(z[:, 0, :])
    np.testing.assert_allclose(single["q_M"], out["q_M"][0])
    with pytest.raises(ValueError, match="shape"):
        model.flat_outputs(np.zeros((4, 3)))


def test_repeated_rows_are_evaluated_once_with_the_same_result(
    model: ReducedModel, line: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A trajectory at rest repeats one sample (settle and hold of a run): flat_outputs and imu
    evaluate it once and give exactly what a row-by-row evaluation gives."""
    ref = _reference(line)
    z = ref.flat_output(np.linspace(0.1, 0.4, 6))
    zr = np.concatenate(
        [np.repeat(z[:, :1], 4, axis=1), z, np.repeat(z[:, -1:], 5, axis=1)], axis=1
    )
    rows: list[int] = []
    inner = model.flat_compiled

    def counting(*a: np.ndarray) -> list[np.ndarray]:
        rows.append(len(a[0]))
        return inner(*a)

    monkeypatch.setitem(model._shared, "flat_compiled", counting)  # shared by every payload
    out = model.flat_outputs(zr)
    assert rows == [6]
    for i in range(zr.shape[1]):
        one = model.flat_outputs(zr[:, i])
        for k, v in out.items():
            np.testing.assert_array_equal(v[i], one[k])
    imu = model.imu(zr[0], zr[1], zr[2])
    for i in (0, 3, 4, 9, 14):
        one = model.imu(zr[0, i], zr[1, i], zr[2, i])
        for k, v in imu.items():
            np.testing.assert_array_equal(v[i], one[k])
    with pytest.raises(ValueError, match="dq_A must have shape"):
        model.imu(zr[0], zr[1, :3], zr[2])


def test_a_cached_flat_map_loads_without_the_symbolic_model(
    params: RobotParams, line: Path
) -> None:
    """A new model of the same robot (as in a new process) loads the compiled maps by their
    key, without building the symbolic model, and gives exactly the first model's numbers;
    another K is another library (the key holds the model's arrays), and the uncompiled map
    agrees with the compiled one."""
    z = _reference(line).flat_output(np.linspace(0.0, 0.5, 9))
    first = build_reduced_model(params)
    ref = first.flat_outputs(z)
    again = build_reduced_model(params)
    out = again.flat_outputs(z)
    q = z[0]
    np.testing.assert_array_equal(again.static_torque(q), first.static_torque(q))
    assert "parametric" not in again._shared
    for k, v in ref.items():
        np.testing.assert_array_equal(out[k], v)
    stiffer = build_reduced_model(params, K=2.0 * np.asarray(first.K))
    # half the wind-up of axes 2 and 3 (axis 1 adds the beams' deflection, not K's)
    wind_up = (stiffer.flat_outputs(z)["q_M"] - z[0])[:, 1:]
    np.testing.assert_allclose(wind_up, 0.5 * (ref["q_M"] - z[0])[:, 1:], rtol=1e-9, atol=1e-15)
    vm = build_reduced_model(params, compiled=False).flat_outputs(z)
    for k, v in ref.items():
        np.testing.assert_allclose(vm[k], v, rtol=1e-12, atol=1e-9 * np.abs(v).max())


def test_static_torque_is_the_flat_map_at_rest(model: ReducedModel, line: Path) -> None:
    q = model.kinematics.ik(line.points(np.linspace(0.0, 1.0, 7)))
    z = np.stack([q, *np.zeros((4, 7, 3))])
    np.testing.assert_allclose(
        model.static_torque(q), model.flat_outputs(z)["Q_A"], rtol=1e-12, atol=1e-9
    )
    np.testing.assert_allclose(model.static_torque(q)[2], -model.gravity_torque(q[2]))


def test_bad_stiffness(params: RobotParams) -> None:
    with pytest.raises(ValueError, match="3 positive stiffnesses"):
        build_reduced_model(params, K=[1.0, -2.0, 3.0])

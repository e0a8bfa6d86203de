"""The MJCF "real robot": beam theory, mass properties, sensors, stability, generated files."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from flexsim.model.identify import Identification, identify
from flexsim.model.mjcf import (
    ROTOR_BODY_MASS,
    MjcfOptions,
    Robot,
    SimulationUnstableError,
    build_robot,
    default_xml_path,
    model_xml,
    simulate_passive,
)
from flexsim.model.params import ParameterError, RobotParams, load_params, models_dir
from flexsim.model.reduced import build_reduced_model
from flexsim.model.statics import solve_equilibrium
from flexsim.model.validate import cantilever_roots, validate_beam


@pytest.fixture(scope="module")
def robot(params: RobotParams) -> Robot:
    return build_robot(params)


@pytest.fixture(scope="module")
def identification() -> Identification:
    return identify(load_params(reduced_path=None))


def test_cantilever_roots() -> None:
    np.testing.assert_allclose(cantilever_roots(0.0), [1.8751040687, 4.6940911330], rtol=1e-9)
    # a heavy tip mass lowers the first root towards (3 / mu)^(1/4)
    mu = 100.0
    assert cantilever_roots(mu, 1)[0] == pytest.approx((3 / (mu + 0.2357)) ** 0.25, rel=1e-3)


def test_beam_against_euler_bernoulli(params: RobotParams) -> None:
    rows = validate_beam(params, (4, 8, 16))
    by = {(r.quantity, r.N): r for r in rows}
    quantities = sorted({r.quantity for r in rows})
    assert len(quantities) == 7
    for q in quantities:
        assert abs(by[(q, 8)].error_pct) < 1.0, (q, by[(q, 8)].error_pct)
        e = [abs(by[(q, n)].error_pct) for n in (4, 8, 16)]
        if q == "tip_deflection_load_m":
            # exact at every N by the hinge-stiffness factor of add_beam (a check of it)
            assert max(e) < 1e-6
        else:
            assert e[0] > e[1] > e[2], (q, e)


def test_total_mass_and_centre_of_mass(robot: Robot, params: RobotParams) -> None:
    m, d = robot.model, mujoco.MjData(robot.model)
    assert robot.moving_mass == pytest.approx(params.total_moving_mass, rel=1e-12)
    arm = m.body("shoulder_housing").id
    # rotor 2's small body mass is taken from the shoulder housing, so the sum is exact
    assert m.body_subtreemass[arm] == pytest.approx(
        params.total_moving_mass + params.bodies.shoulder_housing.mass, rel=1e-12
    )
    q = np.array([0.4, 0.3, -0.9])
    robot.set_pose(d, q)
    kin = robot.kinematics
    elbow, tcp = kin.fk(q)
    mt = params.tube.mass_per_length
    b = params.bodies
    parts = [
        (mt * 1.0, 0.5 * elbow),
        (b.elbow_housing.mass, elbow),
        (mt * 1.0, 0.5 * (elbow + tcp)),
        (b.tip.mass, tcp),
        (ROTOR_BODY_MASS, np.zeros(3)),  # rotor 2's body, on axis 2 (taken from the shoulder)
    ]
    com = sum(mi * ci for mi, ci in parts) / sum(mi for mi, _ in parts)
    np.testing.assert_allclose(d.subtree_com[m.body("rotor2").id], com, atol=1e-12)
    np.testing.assert_allclose(robot.tcp(d), tcp, atol=1e-12)
    np.testing.assert_allclose(robot.link_angles(d), q, atol=1e-12)


def test_payload_adds_mass_at_the_tcp(params: RobotParams) -> None:
    r = build_robot(params, MjcfOptions(overrides={"payload.mass": 3.0}))
    assert r.moving_mass == pytest.approx(params.total_moving_mass + 3.0, rel=1e-12)
    r = build_robot(params, MjcfOptions(payload=2.5))
    assert r.moving_mass == pytest.approx(params.total_moving_mass + 2.5, rel=1e-12)
    assert r.params.payload_mass == 2.5
    with pytest.raises(ParameterError, match=r"payload\.mass.*exceeds"):
        build_robot(params, MjcfOptions(payload=9.0))


def test_actuators_apply_gear_ratio_and_limit(robot: Robot, params: RobotParams) -> None:
    m, d = robot.model, mujoco.MjData(robot.model)
    robot.set_pose(d, np.zeros(3))
    d.ctrl[:] = [1.0, -2.0, 10.0]  # the last beyond the 2.8 Nm limit
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(
        d.qfrc_actuator[robot.motor_dofs], [100.0, -200.0, 2.8 * 160.0], rtol=1e-12
    )


def test_sensors_agree_with_reduced_model_at_rest(robot: Robot, params: RobotParams) -> None:
    """At the gravity equilibrium both models' accelerometers read g in the same sensor frames."""
    m, d = robot.model, mujoco.MjData(robot.model)
    red = build_reduced_model(params)
    q_M = robot.kinematics.ik(params.path.start)
    robot.set_pose(d, q_M)
    solve_equilibrium(m, d, np.array(d.qpos), robot.elastic_dofs)
    mujoco.mj_forward(m, d)
    imu = red.imu(robot.link_angles(d), np.zeros(3), np.zeros(3))
    for name in ("a1", "a2"):
        meas = robot.sensor(d, name)
        assert np.linalg.norm(meas) == pytest.approx(9.81, rel=1e-6)
        # the beams' end slopes tilt the real sensor frames by a few mrad against the rigid ones
        np.testing.assert_allclose(meas, imu[name], atol=0.15)
    np.testing.assert_allclose(robot.sensor(d, "q_M1"), q_M[0], atol=1e-12)


def test_passive_run_stays_finite(robot: Robot, params: RobotParams) -> None:
    d = mujoco.MjData(robot.model)
    robot.set_pose(d, robot.kinematics.ik(params.path.start))
    simulate_passive(robot, d, 2.0)
    assert d.time == pytest.approx(2.0)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number == 0


def test_unstable_timestep_raises_naming_time_and_joint(params: RobotParams) -> None:
    r = build_robot(params, MjcfOptions(timestep=5e-3, integrator="euler"))
    d = mujoco.MjData(r.model)
    r.set_pose(d, r.kinematics.ik(params.path.start))
    with pytest.raises(SimulationUnstableError, match=r"between t = [\d.]+ s .* in joint '\w+'"):
        simulate_passive(r, d, 2.0)


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        ({"segments": 0}, ValueError, "segments must be an integer >= 1, got 0"),
        ({"timestep": -1e-4}, ValueError, "timestep must be > 0"),
        ({"integrator": "rk5"}, ValueError, "integrator must be one of"),
        (
            {"overrides": {"drives.gear_stiffness": [5e4, -1.0, 2e4]}},
            ParameterError,
            r"drives\.gear_stiffness.*must be > 0",
        ),
        (
            {"overrides": {"tube.wal_thickness": 0.002}},
            ParameterError,
            r"unknown parameter override 'tube\.wal_thickness'",
        ),
    ],
)
def test_bad_options(params: RobotParams, options: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        build_robot(params, MjcfOptions(**options))


def test_generated_xml_is_in_sync(params: RobotParams) -> None:
    path = default_xml_path()
    assert path.read_text() == model_xml(params), "models/elrob.xml is stale: flexsim model build"
    m = mujoco.MjModel.from_xml_path(str(path))
    built = build_robot(params).model
    assert (m.nq, m.nv, m.nu, m.nsensor, m.nbody) == (
        built.nq,
        built.nv,
        built.nu,
        built.nsensor,
        built.nbody,
    )
    np.testing.assert_allclose(m.body_subtreemass[0], built.body_subtreemass[0], rtol=1e-5)


def test_reduced_toml_is_in_sync(identification: Identification) -> None:
    assert (models_dir() / "reduced.toml").exists()
    K_file = load_params().stiffness
    np.testing.assert_allclose(
        K_file,
        identification.K,
        rtol=1e-5,
        atol=1e-6,
        err_msg="models/reduced.toml is stale: flexsim identify",
    )


def test_identified_pair_agrees(identification: Identification) -> None:
    K = identification.K
    assert np.linalg.eigvalsh(K).min() > 0
    assert K[1, 2] < 0 and abs(K[1, 2]) > 0.1 * np.sqrt(K[1, 1] * K[2, 2])  # real coupling
    for p in identification.poses:
        assert np.all(p.mac > 0.9), p.mac
        assert np.all(np.abs(p.eig_error_pct) < 10.0), (p.sigma, p.eig_error_pct)
        assert p.gravity_error_pct < 2.0
        # the two in-plane modes come from the static identification alone: an independent check
        in_plane = np.delete(p.eig_error_pct, p.axis1_mode)
        assert np.all(np.abs(in_plane) < 2.0), (p.sigma, in_plane)

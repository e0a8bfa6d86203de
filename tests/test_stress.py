"""The beams' section moments and the tube-corner stress of eq. (34') (flexsim.model.stress) against
eq. (13) and the MJCF robot, and the planners' corner bound."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest
import scipy.signal

from flexsim.controllers.laws import make_controller
from flexsim.model.identify import LOAD_ACCELERATION, _dalembert_load, _equilibrium
from flexsim.model.mjcf import MjcfOptions, Robot, build_robot
from flexsim.model.params import RobotParams
from flexsim.model.reduced import ReducedModel
from flexsim.model.stress import section_moments, thin_wall_section_modulus
from flexsim.motion.path import Path
from flexsim.planners.bounds import dense_check, plan_limits
from flexsim.planners.cases import plan_case
from flexsim.planners.points import CORNER, point_type_for
from flexsim.planners.polynomial import polynomial_trajectory
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.problems import ptptom_problem
from flexsim.sim.plants import MjcfPlant
from flexsim.sim.simulation import SimOptions, simulate

#: link angles over the workspace: stretched, folded, raised, lowered
POSES = [(0.2, -0.3, -0.7), (0.2, 0.5, -1.0), (-0.4, 1.06, -0.4), (0.6, 0.0, -1.5)]


@pytest.fixture(scope="module")
def robot(params: RobotParams) -> Robot:
    return build_robot(params, MjcfOptions(timestep=4e-4))


def _moments(params: RobotParams, sections: tuple[float, float] = (0.0, 0.0)) -> ca.Function:
    z = [ca.SX.sym(f"z{k}", 3) for k in range(3)]
    return ca.Function("M", z, [section_moments(params, z, sections=sections)])


def _first_hinges(robot: Robot) -> list[int]:
    """The dofs of M_in,1, M_out,1, M_in,2, M_out,2 on the MJCF robot: each beam's first
    in-plane and out-of-plane hinge."""
    return [int(robot.beam_dofs(b, kind)[0]) for b in (0, 1) for kind in ("bend_y", "bend_z")]


def test_in_plane_moment_at_a_root_is_the_gear_torque_of_eq_13(
    params: RobotParams, model: ReducedModel
) -> None:
    """At each beam's root everything the joint moves is outboard: M_in,1 = Q_A2 and
    M_in,2 = Q_A3 of eq. (13) exactly, at random states (the Newton-Euler sum of eq. 34'
    against the Projection Equation)."""
    M = _moments(params)
    z = [ca.SX.sym(f"z{k}", 3) for k in range(3)]
    Q_A = ca.Function("Q_A", z, [model.link_torque_expr(*z)])
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, dq, ddq = rng.uniform(-1, 1, 3), rng.normal(size=3), rng.normal(size=3) * 5
        m, tau = np.asarray(M(q, dq, ddq)).ravel(), np.asarray(Q_A(q, dq, ddq)).ravel()
        np.testing.assert_allclose(m[[0, 2]], tau[[1, 2]], rtol=1e-12, atol=1e-9)
        assert abs(m[1]) > 1.0  # out of the plane: not zero, and not a gear torque


def test_moments_match_the_mjcf_robot_under_static_and_dalembert_loads(
    params: RobotParams, robot: Robot
) -> None:
    """Motors locked, the MJCF robot in equilibrium under gravity and under the d'Alembert load
    of a rigid acceleration of each axis: its first hinges' spring moments against eq. (34')
    at the same sections (hinge 0 sits half a segment from the root). Gravity alone within
    0.02 N m; each load case's moments within 2 % of the case's largest (measured 1.3 %: the
    MJCF robot's beams deflect under the load, eq. 34' is of the rigid pose)."""
    x = (float(robot.beams[0].node_x[0]), float(robot.beams[1].node_x[0]))
    M = _moments(params, x)
    dofs = _first_hinges(robot)
    for q in POSES:
        d = mujoco.MjData(robot.model)
        robot.set_pose(d, np.array(q))
        q0 = _equilibrium(robot, d, np.array(d.qpos))
        static = d.qfrc_spring[dofs].copy()
        q_A = robot.link_angles(d)
        np.testing.assert_allclose(static, np.asarray(M(q_A, 0, 0)).ravel(), atol=0.02)
        for axis in range(3):
            load = _dalembert_load(robot, d, axis, LOAD_ACCELERATION)
            _equilibrium(robot, d, q0, load)
            plus = d.qfrc_spring[dofs].copy()
            _equilibrium(robot, d, q0, -load)
            minus = d.qfrc_spring[dofs].copy()
            _equilibrium(robot, d, q0)
            # the load is m a of the acceleration: the hinges carry what -a would need
            acc = np.zeros(3)
            acc[axis] = -LOAD_ACCELERATION
            ours = np.asarray(M(q_A, 0, acc) - M(q_A, 0, 0)).ravel()
            theirs = (plus - minus) / 2
            assert np.max(np.abs(ours - theirs)) < 0.02 * np.max(np.abs(theirs)), (q, axis)


def test_moments_match_the_mjcf_robot_along_a_closed_loop_run(
    params: RobotParams, model: ReducedModel, robot: Robot, line: Path
) -> None:
    """The fig. 6 polynomial on the MJCF robot (AC): the first hinges' measured moments against
    eq. (34') of the desired motion. The RMS difference is within 2 % of each moment's peak
    (measured 0.1-1.2 %: the vibration the rigid motion has not), below 4 Hz within 4 %
    (measured 0.4-3.1 %), and the corner stress's peak within 2 % (measured 0.6 %)."""
    traj = polynomial_trajectory(model, line, 1.05)
    run = simulate(MjcfPlant(robot), make_controller("ac", model), traj, SimOptions(hold=0.3))
    x = (float(robot.beams[0].node_x[0]), float(robot.beams[1].node_x[0]))
    z = traj.flat_output_at(np.clip(run.t, 0.0, traj.duration), kinematics=model.kinematics)
    ours = np.asarray(_moments(params, x).map(len(run.t))(z[0].T, z[1].T, z[2].T)).T
    m_in, m_out = run["bending_moment"], run["bending_moment_out"]
    n = m_in.shape[1] // 2
    theirs = np.stack([m_in[:, 0], m_out[:, 0], m_in[:, n], m_out[:, n]], axis=1)
    keep = ~run.phase("settle")
    ours, theirs = ours[keep], theirs[keep]
    peak = np.max(np.abs(theirs), axis=0)
    assert np.all(np.sqrt(np.mean((ours - theirs) ** 2, axis=0)) < 0.02 * peak)
    b, a = scipy.signal.butter(4, 4.0, fs=1.0 / float(params.sensors.control_cycle))
    slow = scipy.signal.filtfilt(b, a, ours - theirs, axis=0)
    assert np.all(np.max(np.abs(slow), axis=0) < 0.04 * peak)

    def corner(m: np.ndarray) -> np.ndarray:
        return np.max(np.abs(m[:, [0, 2]]) + np.abs(m[:, [1, 3]]), axis=0)

    np.testing.assert_allclose(corner(ours), corner(theirs), rtol=0.02)


def test_thin_wall_section_modulus(params: RobotParams) -> None:
    """W = I / (b / 2) of a square tube with the wall (1 - tolerance) thick, in closed form."""
    t = params.tube
    b, w = t.outer_width, t.wall_thickness * 0.9
    expected = (b**4 - (b - 2 * w) ** 4) / 12 / (b / 2)
    assert thin_wall_section_modulus(t, 0.1) == pytest.approx(expected, rel=1e-12)
    assert thin_wall_section_modulus(t, 0.0) == pytest.approx(t.section_modulus, rel=1e-12)
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ValueError, match=r"wall tolerance must be a fraction in \[0, 1\)"):
            thin_wall_section_modulus(t, bad)


def test_corner_rows_derivatives_match_finite_differences(model: ReducedModel) -> None:
    """The compiled point library with the corner rows: its Jacobian against central
    differences of its rows, its Hessian of lam^T g against central differences of J^T lam."""
    problem = ptptom_problem(np.array([0.2, -0.3, -0.7]), np.array([0.9, 0.4, -1.2]))
    point = point_type_for(problem, model, corner=True)
    r = point.rows[CORNER]
    rng = np.random.default_rng(0)
    theta = problem.point_parameters(model.payload)
    nu = point.g.size1_in(0)
    u = rng.normal(size=nu) * 0.3
    u[5 * problem.d] = 0.8  # the duration
    J = np.asarray(point.jac(u, theta).full())[r]
    lam = np.zeros(point.m)
    lam[r] = rng.normal(size=4)
    H = np.asarray(point.hess(u, theta, lam)[0].full())
    h = 1e-6
    J_fd, H_fd = np.zeros((4, nu)), np.zeros((nu, nu))
    for j in range(nu):
        e = np.zeros(nu)
        e[j] = h
        J_fd[:, j] = (
            np.asarray(point.g(u + e, theta)).ravel()[r]
            - np.asarray(point.g(u - e, theta)).ravel()[r]
        ) / (2 * h)
        gp = np.asarray(point.jac(u + e, theta).full()).T @ lam
        gm = np.asarray(point.jac(u - e, theta).full()).T @ lam
        H_fd[:, j] = (gp - gm) / (2 * h)
    scale = np.max(np.abs(J))
    np.testing.assert_allclose(J, J_fd, atol=1e-6 * scale)
    np.testing.assert_allclose(H, H_fd, atol=1e-5 * np.max(np.abs(H)))


def test_corner_bound_holds_on_dense_samples_and_costs_time(model: ReducedModel) -> None:
    """PTPTOM with the elastic bounds and the corner stress within sigma_max at a 10 % thinner
    wall: (|M_in| + |M_out|) / W_thin at each beam's root is within 1 % of sigma_max on the
    plan's 0.4 ms samples (between the N = 50 grid's points, like every bound: measured
    0.29 %) and the plan's own dense check says the same, the plan is slower than without
    it, and without it the corner is far over (1.6 sigma_max at the nominal wall)."""
    opts = PlannerOptions(N=50)
    corner = PlannerOptions(N=50, limits={"sigma_corner": 1.0}, wall_tolerance=0.1)
    free = plan_case(model, "ptptom_elastic", opts)
    held = plan_case(model, "ptptom_elastic", corner)
    tube = model.params.tube
    W = thin_wall_section_modulus(tube, 0.1)

    def ratio(traj_z: np.ndarray) -> float:
        rows = model.corner_rows(traj_z)
        return float(np.max(np.abs(rows)) / (W * tube.sigma_max))

    excess = ratio(held.trajectory.z) - 1.0
    assert excess < 0.01
    assert held.violations_pct[CORNER] == pytest.approx(100 * excess, abs=1e-6)
    assert ratio(free.trajectory.z) > 1.3
    assert held.t_e > free.t_e * 1.02
    assert held.trajectory.meta["limits"][CORNER] == pytest.approx([W * tube.sigma_max] * 2)
    names = list(held.trajectory.meta["limits"])
    check = dense_check(model, held.trajectory.z, names, plan_limits(model, corner))
    assert check[CORNER] == pytest.approx(100 * excess, abs=1e-6)


def test_corner_bound_options_are_checked(model: ReducedModel) -> None:
    with pytest.raises(ValueError, match=r"bound sigma_corner must be one positive finite"):
        PlannerOptions(limits={"sigma_corner": -1.0})
    with pytest.raises(ValueError, match=r"bound M_corner must be one or two"):
        PlannerOptions(limits={"M_corner": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match=r"give the corner bound once"):
        PlannerOptions(limits={"M_corner": 200.0, "sigma_corner": 1.0})
    with pytest.raises(ValueError, match=r"wall_tolerance must be a fraction in \[0, 1\)"):
        PlannerOptions(wall_tolerance=1.2)
    with pytest.raises(
        ValueError,
        match=r"wall_tolerance 0.1 is the wall the tube-corner bound "
        r"holds for: give the mode-aware options .* or limits\['sigma_corner'\]",
    ):
        plan_limits(model, PlannerOptions(wall_tolerance=0.1))

"""The beams' quasi-static out-of-plane compliance (flexsim.model.lateral) against the MJCF
robot."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from flexsim.model.identify import LOAD_ACCELERATION, _dalembert_load, _equilibrium
from flexsim.model.lateral import elbow_offset, lateral_deflection, tcp_compliance
from flexsim.model.mjcf import MjcfOptions, Robot, build_robot
from flexsim.model.params import RobotParams, with_overrides
from flexsim.model.reduced import ReducedModel
from flexsim.model.statics import static_residual

#: poses (q_A2, q_A3) over the workspace: stretched, folded, raised, lowered
POSES = [
    (-0.3, -0.7),
    (0.0, -1.5),
    (0.24, -2.4),
    (0.5, -1.0),
    (0.8, -1.8),
    (1.06, -0.4),
    (1.33, -1.26),
    (0.3, -0.4),
]


@pytest.fixture(scope="module")
def robot(params: RobotParams) -> Robot:
    return build_robot(params, MjcfOptions(segments=8))


def _mjcf_axis1_stiffness(robot: Robot, q_M: np.ndarray) -> float:
    """K11 of the MJCF robot under the d'Alembert load of a rigid axis-1 acceleration (motors
    locked): gear torque over the TCP azimuth's change (flexsim.model.identify's load case)."""
    m, d = robot.model, mujoco.MjData(robot.model)
    robot.set_pose(d, q_M)
    q0 = _equilibrium(robot, d, np.array(d.qpos))
    static_residual(m, d, q0)
    load = _dalembert_load(robot, d, 0, LOAD_ACCELERATION)
    _equilibrium(robot, d, q0, load)
    a, A = robot.link_angles(d), robot.gear_torques(d)
    _equilibrium(robot, d, q0, -load)
    b, B = robot.link_angles(d), robot.gear_torques(d)
    return float(-(A[0] - B[0]) / (a[0] - b[0]))


def test_axis1_stiffness_matches_the_mjcf_robot_over_the_workspace(
    params: RobotParams, model: ReducedModel, robot: Robot
) -> None:
    """The gear in series with the beams' deflection under a rigid axis-1 acceleration, M_A11
    over (M_A11 / k_gear + w per unit q1''), against the MJCF robot's static K11 at poses from
    stretched to folded: measured within 0.8 % (60-pose grid: median 0.27 %), while K11 itself
    spans 2700 ... 7000 N m/rad here (the lumped model's one value: 5801)."""
    z = [ca.SX.sym(f"z{k}", 3) for k in range(3)]
    w = ca.Function("w", z, [lateral_deflection(params, z)])
    k_gear = float(params.drives.gear_stiffness[0])
    ours, theirs = [], []
    for q2, q3 in POSES:
        q = np.array([0.2, q2, q3])
        M11 = model.mass_matrix(q)[0, 0]
        per_acc = float(w(q, np.zeros(3), np.array([1.0, 0.0, 0.0])))
        ours.append(M11 / (M11 / k_gear + per_acc))
        theirs.append(_mjcf_axis1_stiffness(robot, q))
    ours_a, theirs_a = np.array(ours), np.array(theirs)
    np.testing.assert_allclose(ours_a, theirs_a, rtol=0.01)
    assert theirs_a.max() / theirs_a.min() > 2.0  # the pose dependence the lumped K11 lacks


def test_tcp_compliance_is_euler_bernoulli_exact_against_the_mjcf_beams(
    params: RobotParams,
) -> None:
    """A sideways force at the TCP, motors locked, gravity off: the TCP's sideways displacement
    on the MJCF robot (its beams are exact for tip loads by construction) against the gear's
    rho^2 / k plus C(TCP, TCP) of the closed form, measured within 0.18 % (with gravity its
    geometric stiffness moves the MJCF robot's by up to 1 %)."""
    params = with_overrides(params, {"environment.gravity": 0.0})
    robot = build_robot(params, MjcfOptions(segments=8))
    m, d = robot.model, mujoco.MjData(robot.model)
    k_gear = float(params.drives.gear_stiffness[0])
    q_sym = ca.SX.sym("q", 3)
    _, c_tt = tcp_compliance(params, q_sym)
    c_fun = ca.Function("c", [q_sym], [c_tt])
    tcp = robot.site_ids["tcp"]
    for q2, q3 in POSES[:4]:
        q = np.array([0.1, q2, q3])
        robot.set_pose(d, q)
        q0 = _equilibrium(robot, d, np.array(d.qpos))
        n = np.array([-np.sin(q[0]), np.cos(q[0]), 0.0])
        disp = []
        for sign in (1.0, -1.0):
            jac = np.zeros((3, m.nv))
            static_residual(m, d, q0)
            mujoco.mj_jacSite(m, d, jac, None, tcp)
            _equilibrium(robot, d, q0, jac.T @ (sign * 20.0 * n))
            disp.append(d.site_xpos[tcp] @ n)
        measured = (disp[0] - disp[1]) / 40.0
        rho = float(np.hypot(*d.site_xpos[tcp][:2]))
        expected = rho**2 / k_gear + float(c_fun(q))
        assert measured == pytest.approx(expected, rel=3e-3)


def test_elbow_offset_vanishes_at_rest_and_for_a_rigid_rotation_of_a_stretched_arm(
    params: RobotParams,
) -> None:
    """At rest nothing loads the beams sideways; the elbow offset is the TCP's turn of the arm
    less the elbow's own deflection, so it is not zero under an axis-1 acceleration."""
    z = [ca.SX.sym(f"z{k}", 3) for k in range(3)]
    f = ca.Function("e", z, [elbow_offset(params, z), lateral_deflection(params, z)])
    q = np.array([0.3, 0.5, -1.2])
    e0, w0 = (float(v) for v in f(q, np.zeros(3), np.zeros(3)))
    assert e0 == 0.0 and w0 == 0.0
    e1, w1 = (float(v) for v in f(q, np.zeros(3), np.array([10.0, 0.0, 0.0])))
    assert w1 > 0  # the TCP lags: motor 1 leads it
    assert e1 > 0  # the elbow lags less than the arm turned by the TCP's lag

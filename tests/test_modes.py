"""Modal analysis (flexsim.sim.modes): a clamped beam against Euler-Bernoulli, and the linearised
closed loop against the continuous free-motor modes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from flexsim.controllers.gains import Gains
from flexsim.controllers.laws import make_controller
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import RobotParams
from flexsim.model.reduced import ReducedModel
from flexsim.model.validate import build_clamped_beam, cantilever_roots
from flexsim.sim.modes import (
    closed_loop_modes,
    linear_modes,
    locked_modes,
    modes_along_path,
    plane_normal,
    rest_pose,
    tcp_jacobian,
)


def test_clamped_beam_modes(params: RobotParams) -> None:
    t = params.tube
    L = float(params.link_lengths[0])
    model = build_clamped_beam(t, L, 16)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jac, None, model.site("tip").id)
    bending = np.array(
        [model.jnt_dofadr[j] for j in range(model.njnt) if "bend" in model.joint(j).name]
    )
    modes = linear_modes(
        model, data, data.qpos.copy(), bending, jac, np.array([0.0, 0.0, 1.0]), n_modes=4
    )
    x1 = cantilever_roots(0.0, 1)[0]
    f1 = (
        x1**2
        / (2 * np.pi * L**2)
        * np.sqrt(t.youngs_modulus * t.second_moment / (t.density * t.area))
    )
    # the square tube bends alike both ways: two first modes, one per direction
    for m in modes[:2]:
        assert m.frequency_hz == pytest.approx(f1, rel=2e-3)
        # stiffness-proportional damping: zeta = beta omega / 2 exactly
        assert m.damping_ratio == pytest.approx(t.damping_time * np.pi * m.frequency_hz, rel=1e-6)
    labels = sorted(m.label for m in modes[:2])
    assert labels == ["in-plane", "out-of-plane"]  # one moves the tip along z, one along y
    assert {round(m.out_of_plane) for m in modes[:2]} == {0, 1}
    # the first pair carries almost all of the tip's static compliance
    assert sum(m.tcp_share for m in modes[:2]) > 0.95


@pytest.fixture(scope="module")
def robot(params: RobotParams):  # type: ignore[no-untyped-def]
    return build_robot(params, MjcfOptions(timestep=4e-4))


def test_closed_loop_without_gains_is_the_free_robot(
    robot, model: ReducedModel, params: RobotParams
) -> None:  # type: ignore[no-untyped-def]
    # with every gain zero the loop is open and the motors float: the discrete closed loop's
    # oscillating modes are the continuous free-motor modes (implicitfast at 0.4 ms: its
    # numerical damping shifts them a little)
    law = make_controller("pd", model, gains=Gains(*(np.zeros(3) for _ in range(4))))
    q = model.kinematics.ik(0.5 * (params.path.start + params.path.end))
    cl = closed_loop_modes(robot, law, q, sensor_delay=0.0, max_frequency_hz=20.0)
    data = mujoco.MjData(robot.model)
    qpos = rest_pose(robot, model, q, data)
    free = np.arange(robot.model.nv)  # motors free too
    free_modes = [
        m
        for m in linear_modes(
            robot.model, data, qpos, free, tcp_jacobian(robot, data), plane_normal(q), n_modes=12
        )
        if 0.2 < m.frequency_hz <= 20.0
    ]
    assert len(cl) == len(free_modes)
    for a, b in zip(cl, free_modes, strict=True):
        assert a.frequency_hz == pytest.approx(b.frequency_hz, rel=5e-3)
        assert a.label == b.label


def test_modes_along_path_end_pose(robot, model: ReducedModel) -> None:  # type: ignore[no-untyped-def]
    # the end pose's modes: two out-of-plane and two in-plane below 20 Hz with the motors
    # locked; in closed loop (AC, one cycle delay) the second out-of-plane mode is the one left
    # lightly damped
    (pm,) = modes_along_path(robot, model, [1.0], law=make_controller("ac", model))
    low = [m for m in pm.locked if m.frequency_hz < 20.0]
    assert [m.label for m in low].count("out-of-plane") == 2
    assert [m.label for m in low].count("in-plane") == 2
    light = [m for m in pm.closed_loop if m.damping_ratio < 0.2]
    assert len(light) == 1 and light[0].label == "out-of-plane"
    assert 12.0 < light[0].frequency_hz < 16.0
    with pytest.raises(ValueError, match="sigma must be in"):
        modes_along_path(robot, model, [1.5])
    assert locked_modes(robot, model, pm.q_A, n_modes=3)[0].frequency_hz == pytest.approx(
        pm.locked[0].frequency_hz
    )

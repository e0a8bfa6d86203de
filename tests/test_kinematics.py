"""Forward / inverse kinematics and Jacobians."""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.model.kinematics import Kinematics, UnreachableError
from flexsim.model.params import RobotParams


@pytest.fixture(scope="module")
def kin(params: RobotParams) -> Kinematics:
    return Kinematics.from_params(params)


def _random_poses(rng: np.random.Generator, n: int, elbow_up: bool) -> np.ndarray:
    q = np.column_stack(
        [
            rng.uniform(-np.pi + 0.1, np.pi - 0.1, n),
            rng.uniform(-1.2, 1.2, n),
            rng.uniform(-2.8, -0.1, n) if elbow_up else rng.uniform(0.1, 2.8, n),
        ]
    )
    # the IK is the front branch: the TCP lies in front of axis 1 (radial reach > 0)
    radial = np.cos(q[:, 1]) + np.cos(q[:, 1] + q[:, 2])
    return q[radial > 0.05]


@pytest.mark.parametrize("elbow_up", [True, False])
def test_ik_inverts_fk(kin: Kinematics, elbow_up: bool) -> None:
    rng = np.random.default_rng(1)
    k = Kinematics(kin.shoulder, kin.l1, kin.l2, elbow_up)
    q = _random_poses(rng, 500, elbow_up)
    _, tcp = k.fk(q)
    np.testing.assert_allclose(k.ik(tcp), q, atol=1e-9)


def test_fk_geometry(kin: Kinematics) -> None:
    elbow, tcp = kin.fk([0.0, 0.0, 0.0])
    np.testing.assert_allclose(elbow, [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(tcp, [2.0, 0.0, 0.0], atol=1e-15)
    # positive q2 lifts link 1; q1 turns about +z
    elbow, tcp = kin.fk([np.pi / 2, np.pi / 2, -np.pi / 2])
    np.testing.assert_allclose(elbow, [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(tcp, [0.0, 1.0, 1.0], atol=1e-15)


def test_elbow_up_branch_on_the_path(kin: Kinematics, params: RobotParams) -> None:
    for p in (params.path.start, params.path.end):
        q = kin.ik(p)
        elbow, _ = kin.fk(q)
        assert q[2] < 0
        # the elbow lies above the shoulder-TCP line
        frac = np.dot(elbow, p) / np.dot(p, p)
        assert elbow[2] > frac * p[2]


def test_jacobians_match_finite_differences(kin: Kinematics) -> None:
    rng = np.random.default_rng(2)
    h = 1e-6
    for q in _random_poses(rng, 20, True):
        J_fd_t = np.zeros((3, 3))
        J_fd_e = np.zeros((3, 3))
        for j in range(3):
            dq = np.zeros(3)
            dq[j] = h
            ep, tp = kin.fk(q + dq)
            em, tm = kin.fk(q - dq)
            J_fd_t[:, j] = (tp - tm) / (2 * h)
            J_fd_e[:, j] = (ep - em) / (2 * h)
        np.testing.assert_allclose(kin.jacobian_tcp(q), J_fd_t, atol=1e-8)
        np.testing.assert_allclose(kin.jacobian_elbow(q), J_fd_e, atol=1e-8)


@pytest.mark.parametrize(
    ("point", "why"),
    [
        ([2.5, 0.0, 0.0], "out of reach"),
        ([0.0, 0.0, 1.5], "vertical axis"),
        ([2.0, 0.0, 0.0], "out of reach"),
    ],
)
def test_unreachable_point_raises(kin: Kinematics, point: list[float], why: str) -> None:
    with pytest.raises(UnreachableError, match=why) as err:
        kin.ik(point)
    assert str(point[0]) in str(err.value) and "2 m" in str(err.value)


def test_unreachable_names_the_point_in_a_batch(kin: Kinematics) -> None:
    pts = np.array([[1.4, 0.0, 0.0], [1.4, 0.2, 0.0], [3.0, 0.0, 0.0]])
    with pytest.raises(UnreachableError, match=r"point 2 = \[3\.0, 0\.0, 0\.0\]") as err:
        kin.ik(pts)
    assert err.value.index == 2


def test_bad_shape(kin: Kinematics) -> None:
    with pytest.raises(ValueError, match=r"shape \(3,\) or \(n, 3\)"):
        kin.ik([1.0, 2.0])

"""The planner's chain in the trajectory file: exact between samples and at both sides of a knot
(Q_M jumps at the knots t_e k / N, which sampled files cannot show)."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

from flexsim.model.reduced import ReducedModel
from flexsim.motion.chain import ChainSpline, PlanChain
from flexsim.motion.path import Path
from flexsim.motion.trajectory import Trajectory, TrajectoryFileError
from flexsim.planners.pctom import plan_pctom
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.ptptom import plan_ptptom
from flexsim.planners.results import PlanResult, SplineSource


@pytest.fixture(scope="module")
def ptp(model: ReducedModel) -> PlanResult:
    p = model.params.path
    return plan_ptptom(model, PlannerOptions(N=30), start_tcp=p.start, end_tcp=p.end)


@pytest.fixture(scope="module")
def pc(model: ReducedModel, line: Path) -> PlanResult:
    return plan_pctom(model, line, PlannerOptions(N=30))


def _mid_and_knots(res: PlanResult) -> tuple[np.ndarray, np.ndarray]:
    traj = res.trajectory
    mid = 0.5 * (traj.t[:-1] + traj.t[1:])
    return mid, res.spline.knots[1:-1]


@pytest.mark.parametrize("which", ["ptp", "pc"])
def test_chain_is_exact_between_samples(
    which: str, request: pytest.FixtureRequest, model: ReducedModel
) -> None:
    res: PlanResult = request.getfixturevalue(which)
    traj = res.trajectory
    assert traj.chain is not None
    assert traj.chain.variable == ("q_A" if which == "ptp" else "sigma")
    np.testing.assert_allclose(traj.chain.t_grid, res.spline.knots + traj.t[0], atol=1e-12)
    mid, _ = _mid_and_knots(res)
    exact = SplineSource(res.spline, res.problem, {}).flat_output(mid - traj.t[0])
    got = traj.flat_output_at(mid, kinematics=model.kinematics)
    scale = np.max(np.abs(exact), axis=(1, 2), keepdims=True)
    assert np.max(np.abs(got - exact) / scale) < 1e-11
    # the samples themselves are used as stored (the ends are held at rest)
    inner = traj.t[1:-1]
    np.testing.assert_array_equal(
        traj.flat_output_at(inner, kinematics=model.kinematics), traj.z[:, 1:-1]
    )


def test_both_sides_of_a_knot(ptp: PlanResult) -> None:
    traj, spl = ptp.trajectory, ptp.spline
    k = spl.N // 2
    tk = np.array([spl.knots[k]]) + traj.t[0]
    right = traj.flat_output_at(tk, side="right")[:, 0]
    left = traj.flat_output_at(tk, side="left")[:, 0]
    np.testing.assert_allclose(right[4], spl.u[k], rtol=1e-12)
    np.testing.assert_allclose(left[4], spl.u[k - 1], rtol=1e-12)
    np.testing.assert_allclose(right[:4], left[:4], rtol=1e-9, atol=1e-12)  # continuous
    assert np.max(np.abs(spl.u[k] - spl.u[k - 1])) > 1.0  # there is a jump to resolve


def test_interpolation_smooths_the_jumps_the_chain_keeps(ptp: PlanResult) -> None:
    """Without the chain (a file of samples only) the snap is interpolated across a knot."""
    traj = ptp.trajectory
    bare = Trajectory(**traj.arrays(), meta=traj.meta)
    mid, _ = _mid_and_knots(ptp)
    exact, interp = traj.flat_output_at(mid), bare.flat_output_at(mid)
    rel = np.max(np.abs(interp[4] - exact[4])) / np.max(np.abs(exact[4]))
    assert rel > 1e-3  # the samples alone cannot give the jumps


def test_save_load_keeps_the_chain(
    ptp: PlanResult, pc: PlanResult, model: ReducedModel, tmp_path: FsPath
) -> None:
    for res in (ptp, pc):
        f = res.trajectory.save(tmp_path / f"{res.kind}.npz")
        back = Trajectory.load(f)
        assert back.chain is not None and back.chain.variable == res.trajectory.chain.variable
        mid, _ = _mid_and_knots(res)
        np.testing.assert_array_equal(
            back.flat_output_at(mid, kinematics=model.kinematics),
            res.trajectory.flat_output_at(mid, kinematics=model.kinematics),
        )
        with np.load(f) as d:
            meta = __import__("json").loads(str(d["meta"]))
        assert meta["units"]["t_grid"] == "s" and meta["units"]["Q_A"] == "N*m"


def test_old_files_and_bad_chains(ptp: PlanResult, tmp_path: FsPath) -> None:
    traj = ptp.trajectory
    old = Trajectory(**traj.arrays(), meta=traj.meta).save(tmp_path / "old.npz")
    assert Trajectory.load(old).chain is None
    f = traj.save(tmp_path / "plan.npz")
    with np.load(f) as d:
        arrays = dict(d.items())
    edited = {**arrays, "chain_u": arrays["chain_u"] * 1.5}
    np.savez(tmp_path / "edited.npz", **edited)
    with pytest.raises(TrajectoryFileError, match="does not match its samples"):
        Trajectory.load(tmp_path / "edited.npz")
    partial = {k: v for k, v in arrays.items() if k != "chain_u"}
    np.savez(tmp_path / "partial.npz", **partial)
    with pytest.raises(TrajectoryFileError, match="chain keys"):
        Trajectory.load(tmp_path / "partial.npz")
    uneven = {**arrays, "t_grid": arrays["t_grid"] ** 1.01}
    np.savez(tmp_path / "uneven.npz", **uneven)
    with pytest.raises(TrajectoryFileError, match="equally spaced"):
        Trajectory.load(tmp_path / "uneven.npz")


def test_plan_chain_checks_its_shape() -> None:
    spl = ChainSpline.from_controls(1.0, np.zeros((4, 3)), np.ones((4, 3)))
    with pytest.raises(ValueError, match="1 component and a line"):
        PlanChain(spl, "sigma")
    with pytest.raises(ValueError, match="must be one of"):
        PlanChain(spl, "tcp")
    with pytest.raises(ValueError, match="side must be"):
        spl.derivatives([0.5], side="middle")

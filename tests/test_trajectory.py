"""Trajectory type, the degree-9 polynomial reference and ``flexsim plan poly``."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

from flexsim.model.kinematics import UnreachableError
from flexsim.model.reduced import ReducedModel
from flexsim.motion.path import Path
from flexsim.motion.trajectory import REQUIRED_FIELDS, Trajectory, TrajectoryFileError
from flexsim.planners.polynomial import (
    PathPolynomial,
    polynomial_trajectory,
    rest_to_rest_polynomial,
)


def test_rest_to_rest_polynomial_boundary_conditions() -> None:
    s = rest_to_rest_polynomial(9)
    assert s(0.0) == pytest.approx(0.0, abs=1e-14)
    assert s(1.0) == pytest.approx(1.0, abs=1e-14)
    for k in range(1, 5):
        assert s.deriv(k)(0.0) == pytest.approx(0.0, abs=1e-10)
        assert s.deriv(k)(1.0) == pytest.approx(0.0, abs=1e-10)
    # the classic coefficients 126 t^5 - 420 t^6 + 540 t^7 - 315 t^8 + 70 t^9
    np.testing.assert_allclose(s.coef, [0, 0, 0, 0, 0, 126, -420, 540, -315, 70], atol=1e-8)
    with pytest.raises(ValueError, match="odd"):
        rest_to_rest_polynomial(8)


def test_paper_figure6_reference_peak_acceleration(model: ReducedModel, line: Path) -> None:
    """Degree-9 polynomial, T = 1.05 s on the 2.12 m line: 18.0 m/s^2 at the TCP (paper fig. 6)."""
    traj = polynomial_trajectory(model, line, 1.05)
    imu = model.imu(traj.q_A, traj.dq_A, traj.ddq_A)
    peak = np.linalg.norm(imu["acc_tcp_world"], axis=1).max()
    assert peak == pytest.approx(18.0, abs=0.05)
    assert PathPolynomial(line, 1.05).peak_path_acceleration() == pytest.approx(peak, rel=1e-3)
    assert traj.duration == pytest.approx(1.05)
    np.testing.assert_allclose(np.diff(traj.t), 400e-6, atol=1e-12)
    np.testing.assert_allclose(traj.tcp[0], line.points([0.0])[0], atol=1e-12)
    np.testing.assert_allclose(traj.tcp[-1], line.points([1.0])[0], atol=1e-12)
    assert traj.sigma is not None and traj.sigma.shape == (len(traj.t), 4)
    assert traj.meta["kind"] == "polynomial"


def test_save_load_roundtrip(model: ReducedModel, line: Path, tmp_path: FsPath) -> None:
    traj = polynomial_trajectory(model, line, 1.05, dt=2e-3)
    path = traj.save(tmp_path / "poly.npz")
    back = Trajectory.load(path)
    for k, v in traj.arrays().items():
        np.testing.assert_array_equal(getattr(back, k), v)
    assert back.meta == traj.meta
    assert [p.name for p in tmp_path.iterdir()] == ["poly.npz"]  # no temp file left


def test_load_missing_key(model: ReducedModel, line: Path, tmp_path: FsPath) -> None:
    arrays = polynomial_trajectory(model, line, 1.05, dt=5e-3).arrays()
    del arrays["Q_A"]
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(TrajectoryFileError, match=r"missing key\(s\) \['Q_A'\]"):
        Trajectory.load(tmp_path / "bad.npz")


def test_load_wrong_shape(model: ReducedModel, line: Path, tmp_path: FsPath) -> None:
    arrays = polynomial_trajectory(model, line, 1.05, dt=5e-3).arrays()
    arrays["dq_M"] = arrays["dq_M"][:, :2]
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(TrajectoryFileError, match=r"'dq_M' must have shape \(\d+, 3\)"):
        Trajectory.load(tmp_path / "bad.npz")


def test_load_not_a_file(tmp_path: FsPath) -> None:
    with pytest.raises(TrajectoryFileError, match="does not exist"):
        Trajectory.load(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(TrajectoryFileError, match=r"is not an \.npz archive"):
        Trajectory.load(tmp_path / "junk.npz")


def test_constructor_validates() -> None:
    n = 5
    fields = {k: np.zeros((n, 3)) for k in REQUIRED_FIELDS}
    with pytest.raises(TrajectoryFileError, match="strictly increasing"):
        Trajectory(t=np.zeros(n), **fields)
    fields["Q_M"][2, 1] = np.nan
    with pytest.raises(TrajectoryFileError, match="'Q_M' contains NaN"):
        Trajectory(t=np.arange(n, dtype=float), **fields)


def test_unreachable_path_names_sigma(line: Path) -> None:
    with pytest.raises(UnreachableError, match=r"sigma = 0\.\d+"):
        Path.line([1.4, 0.0, 0.0], [2.5, 0.0, 0.0], line.kinematics)
    with pytest.raises(ValueError, match="end points are equal"):
        Path.line([1.4, 0.0, 0.0], [1.4, 0.0, 0.0], line.kinematics)


def test_atomic_write_leaves_no_partial_file(tmp_path: FsPath) -> None:
    from flexsim.infra.atomic import atomic_write

    target = tmp_path / "out.npz"
    target.write_bytes(b"old")

    def boom(f: object) -> None:
        f.write(b"half")  # type: ignore[attr-defined]
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, boom)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.npz"]


def test_interpolation_between_samples_is_accurate_to_the_snap(
    model: ReducedModel, line: Path
) -> None:
    """Midway between the 0.4 ms samples of the fig.-6 line, every derivative agrees with the
    exactly sampled trajectory (BPoly's degree-9 interpolant, differentiated, was 4.5 % off in
    the snap from rounding)."""
    coarse = polynomial_trajectory(model, line, 1.05)
    fine = polynomial_trajectory(model, line, 1.05, dt=2e-4)
    n = len(coarse.t) - 1
    got = coarse.flat_output_at(fine.t[1 : 2 * n : 2])
    truth = fine.z[:, 1 : 2 * n : 2]
    for k in range(5):
        scale = np.max(np.abs(truth[k]))
        assert np.max(np.abs(got[k] - truth[k])) < 1e-5 * scale, k

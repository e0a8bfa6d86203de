"""The ``flexsim`` command line, run as a user would (a subprocess)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexsim.motion.trajectory import Trajectory


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "flexsim.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


def test_plan_poly(tmp_path: Path) -> None:
    out = tmp_path / "poly.npz"
    res = _cli("plan", "poly", "--duration", "1.05", "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["peak_tcp_acceleration"] == pytest.approx(18.0, abs=0.05)
    assert summary["units"]["peak_tcp_acceleration"] == "m/s^2"
    assert not [k for k in summary if k.endswith(("_m_s2", "_Nm", "_Nm_s", "_s"))]
    traj = Trajectory.load(out)
    np.testing.assert_allclose(np.diff(traj.t), 400e-6, atol=1e-12)
    assert len(traj.t) == 2626


def test_errors_are_clear(tmp_path: Path) -> None:
    res = _cli("plan", "poly", "--duration", "-1", "--out", str(tmp_path / "x.npz"))
    assert res.returncode == 2
    assert "--duration must be in (0, 400] s, got -1.0" in res.stderr
    assert "Traceback" not in res.stderr
    res = _cli("model", "build", "--segments", "0", "--out", str(tmp_path / "x.xml"))
    assert res.returncode == 2 and "segments must be an integer >= 1, got 0" in res.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry\n")
    res = _cli("--params", str(bad), "model", "params")
    assert res.returncode == 2 and "not valid TOML" in res.stderr


def test_help_and_params() -> None:
    res = _cli("--help")
    assert res.returncode == 0
    for cmd in ("plan", "model", "identify", "view"):
        assert cmd in res.stdout
    res = _cli("model", "params", "--json")
    rows = {r["name"]: r for r in json.loads(res.stdout)}
    assert rows["tube.youngs_modulus"]["unit"] == "Pa"
    # typed: numbers as numbers, vectors as lists, flags as booleans
    W = rows["derived.tube.section_modulus"]["value"]
    assert isinstance(W, float) and W == pytest.approx(1.5476e-6, rel=1e-3)
    assert rows["geometry.link_lengths"]["value"] == [1.0, 1.0]
    assert isinstance(rows["path.elbow_up"]["value"], bool)


def test_model_build(tmp_path: Path) -> None:
    out = tmp_path / "robot.xml"
    res = _cli("model", "build", "--segments", "4", "--out", str(out))
    assert res.returncode == 0, res.stderr
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(out))
    # motors, gears, per node two bending hinges (+ torsion in beam 1 only, by default)
    assert m.nu == 3 and m.nv == 3 + 3 + 4 * 3 + 4 * 2
    res = _cli("model", "build", "--segments", "4", "--torsion-link2", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert mujoco.MjModel.from_xml_path(str(out)).nv == 3 + 3 + 2 * 4 * 3


def test_model_validate_json() -> None:
    res = _cli("model", "validate", "--json")
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert {r["N"] for r in rows} == {4, 8, 16}
    assert set(rows[0]) == {"quantity", "N", "model", "analytic", "error_pct"}
    assert all(abs(r["error_pct"]) < 1.0 for r in rows if r["N"] == 8)


def test_identify_json(tmp_path: Path) -> None:
    out = tmp_path / "reduced.toml"
    res = _cli("identify", "--json", "--out", str(out))
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert np.shape(data["K"]) == (3, 3)
    assert len(data["poses"]) >= 3
    for pose in data["poses"]:
        assert len(pose["eig_mjcf_hz"]) == 3 and len(pose["eig_reduced_hz"]) == 3
        assert len(pose["q_M"]) == 3
    assert out.exists() and "stiffness_coupling" in out.read_text()


def test_view_without_display() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    res = _cli("view", env=env)
    assert res.returncode == 2
    assert "no display" in res.stderr and "Traceback" not in res.stderr


def test_plan_pctom_json(tmp_path: Path) -> None:
    out = tmp_path / "pctom.npz"
    res = _cli("plan", "pctom", "--grid", "50", "--out", str(out), "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    # everything the plain output prints, on one line
    assert {
        "t_e",
        "status",
        "iterations",
        "build_s",
        "solve_s",
        "violations_pct",
        "limits",
        "shaper",
        "out",
    } <= set(data)
    assert data["status"] == "solved" and 0.6 < data["t_e"] < 1.0
    assert data["out"] == str(out) and data["shaper"] is None
    traj = Trajectory.load(out)
    assert traj.meta["kind"] == "pctom" and traj.meta["elastic_limits"] is True
    assert traj.t[-1] == pytest.approx(data["t_e"])


def test_plan_table_json() -> None:
    res = _cli("plan", "table", "--grid", "50", "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    cases = data["cases"]
    assert set(cases) == {"pctom_elastic", "pctom_none", "ptptom_elastic", "ptptom_none"}
    assert cases["pctom_elastic"]["t_e"] > cases["pctom_none"]["t_e"]
    assert cases["ptptom_elastic"]["t_e"] < cases["pctom_elastic"]["t_e"]
    assert data["paper"]["improvement_pct"] == 18.7
    assert 5.0 < data["improvement_pct"] < 35.0


def test_simulate(tmp_path: Path) -> None:
    traj = tmp_path / "poly.npz"
    assert _cli("plan", "poly", "--out", str(traj)).returncode == 0
    out = tmp_path / "run.npz"
    res = _cli(
        "simulate",
        str(traj),
        "--controller",
        "ac",
        "--plant",
        "reduced",
        "--out",
        str(out),
        "--hold",
        "0.2",
        "--rrd",
        str(tmp_path / "run.rrd"),
        "--json",
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    # the reduced plant's elbow sensor lacks the beam model's elbow offset that AC's torque
    # reference predicts (flexsim.sim.plants.ReducedPlant): measured 0.085 m/s^2 RMS here
    assert summary["rms_tcp_acc_error"] < 0.15
    assert summary["units"]["rms_tcp_acc_error"] == "m/s^2"
    # a 0.2 s hold is shorter than the residual window: no residual, but the stop error
    assert summary["residual_low"] is None and summary["residual_axis_share"] is None
    assert summary["stop_error"] >= 0
    # no key carries its unit: one convention, plain names and a units map, in every command
    assert not [k for k in summary if k.endswith(("_m_s2", "_Nm", "_s"))]
    assert out.exists() and (tmp_path / "run.rrd").stat().st_size > 1000


def test_simulate_bad_input(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, t=np.arange(3.0), q_A=np.zeros((3, 3)))
    res = _cli("simulate", str(bad), "--controller", "pd", "--out", str(tmp_path / "r.npz"))
    assert res.returncode == 2 and "missing key(s)" in res.stderr and "dq_A" in res.stderr
    assert "Traceback" not in res.stderr
    traj = tmp_path / "poly.npz"
    assert _cli("plan", "poly", "--out", str(traj)).returncode == 0
    with np.load(traj) as d:
        arrays = dict(d.items())
    arrays["Q_A"] = arrays["Q_A"][:, :2]
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, **arrays)
    res = _cli("simulate", str(wrong), "--controller", "pd", "--out", str(tmp_path / "r.npz"))
    assert res.returncode == 2 and "'Q_A' must have shape (2626, 3), got (2626, 2)" in res.stderr
    res = _cli("simulate", str(traj), "--controller", "lqr", "--out", str(tmp_path / "r.npz"))
    assert res.returncode == 2 and "invalid choice: 'lqr'" in res.stderr
    assert not (tmp_path / "r.npz").exists()


@pytest.mark.slow
def test_simulate_adaptive_writes_the_adaptation_record(tmp_path: Path) -> None:
    traj = tmp_path / "p.npz"
    res = _cli("plan", "pctom", "--grid", "50", "--out", str(traj))
    assert res.returncode == 0, res.stderr
    out = tmp_path / "run.npz"
    res = _cli(
        "simulate",
        str(traj),
        "--controller",
        "ac",
        "--payload",
        "2",
        "--hold",
        "0.2",
        "--adaptive",
        "--out",
        str(out),
        "--json",
    )
    assert res.returncode == 0, res.stderr
    a = json.loads(res.stdout)["adaptation"]
    for key in (
        "payload_identified_kg",
        "payload_sigma_kg",
        "identify_s",
        "replan_s",
        "total_s",
        "fell_back",
        "t_e_nominal",
        "t_e_adapted",
    ):
        assert key in a, key
    assert abs(a["payload_identified_kg"] - 2.0) < 0.15 and not a["fell_back"]
    assert a["t_e_adapted"] > a["t_e_nominal"]
    # a polynomial reference has no plan to re-time: one line, before any simulation
    poly = tmp_path / "poly.npz"
    assert _cli("plan", "poly", "--duration", "1.0", "--out", str(poly)).returncode == 0
    res = _cli("simulate", str(poly), "--controller", "ac", "--adaptive", "--out", str(out))
    assert res.returncode == 2 and "planned trajectory" in res.stderr
    assert "Traceback" not in res.stderr

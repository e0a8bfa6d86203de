"""Rerun recordings: the entity tree (named robot parts, IMUs, ground, z up), series with names
and units, bounds and stresses as series, distinct colours per run, and a file rerun accepts
(``rerun rrd verify``)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from flexsim.analysis.rerun_log import _colour, record_runs, write_rrd
from flexsim.controllers.laws import make_controller
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import RobotParams
from flexsim.model.reduced import ReducedModel
from flexsim.motion.path import Path as FlexPath
from flexsim.planners.polynomial import polynomial_trajectory
from flexsim.sim.plants import MjcfPlant, ReducedPlant
from flexsim.sim.runlog import RunLog
from flexsim.sim.simulation import SimOptions, simulate


def _rerun(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rerun", *args], capture_output=True, text=True, timeout=120
    )


def _entities(rrd: Path) -> dict[str, set[str]]:
    """Entity path -> its data columns, from ``rerun rrd print``."""
    res = _rerun("rrd", "print", str(rrd))
    assert res.returncode == 0, res.stderr
    out: dict[str, set[str]] = {}
    for m in re.finditer(r" - (/\S*) - data columns: \[([^\]]*)\]", res.stdout):
        out.setdefault(m.group(1), set()).update(m.group(2).split())
    return out


@pytest.fixture(scope="module")
def runs(params: RobotParams, model: ReducedModel, line: FlexPath) -> dict[str, object]:
    traj = polynomial_trajectory(model, line, 0.6)
    robot = build_robot(params, MjcfOptions(timestep=4e-4))
    opts = SimOptions(settle=0.05, hold=0.1)
    ac = simulate(MjcfPlant(robot, record_qpos=True), make_controller("ac", model), traj, opts)
    pd = simulate(MjcfPlant(robot, record_qpos=True), make_controller("pd", model), traj, opts)
    red = simulate(ReducedPlant(model), make_controller("ac", model), traj, opts)
    return {"ac": ac, "pd": pd, "reduced": red, "robot": robot}


def test_entity_tree_series_and_bounds(
    runs: dict[str, object], params: RobotParams, model: ReducedModel, tmp_path: Path
) -> None:
    robot = runs["robot"]
    rrd = write_rrd(
        tmp_path / "two.rrd",
        {"ac": (runs["ac"], robot), "pd": (runs["pd"], robot)},  # type: ignore[dict-item]
        kinematics=model.kinematics,
        params=params,
        stress=True,
    )
    assert _rerun("rrd", "verify", str(rrd)).returncode == 0
    ent = _entities(rrd)
    assert "ViewCoordinates:xyz" in ent["/world"]  # z up
    assert "/world/ground/floor" in ent and "/world/path" in ent
    for label in ("ac", "pd"):
        for part in (
            "link1/b1_p0",
            "link1/elbow_housing",
            "link2/b2_p8",
            "tip/tip",
            "base/shoulder_housing",
        ):
            assert f"/world/{label}/robot/{part}" in ent, (label, part)
        assert {"/world/" + label + "/imu/elbow", "/world/" + label + "/imu/tcp"} <= set(ent)
    # series: each run, the desired signal once, the bounds; names (with units) on each
    for q, ax in (("a2", "x"), ("Q_A", "axis1"), ("dQ_A", "axis3"), ("u_motor", "axis2")):
        base = f"/plots/{q}/{ax}"
        assert f"{base}/des" in ent or q == "u_motor"
        assert any(e.startswith(f"{base}/pd") for e in ent)
        assert "SeriesLines:names" in ent[next(e for e in ent if e.startswith(f"{base}/ac"))]
    for q in ("Q_A", "dQ_A", "u_motor", "sigma_b"):
        assert any(e.startswith(f"/plots/{q}/") and e.endswith("/bound_upper") for e in ent), q
    assert "/plots/sigma_b/beam1_out_of_plane/ac_true" in ent
    assert "/plots/sigma_corner/beam2/ac" in ent
    text = _rerun("rrd", "print", "-vvv", str(rrd)).stdout
    for unit in ("[m/s^2]", "[N m]", "[N m/s]", "[N/mm^2]"):
        assert unit in text, unit
    assert "bound 185 N m" in text and "bound 2.8 N m" in text


def test_reduced_model_run_is_a_skeleton(
    runs: dict[str, object], model: ReducedModel, tmp_path: Path
) -> None:
    rrd = write_rrd(
        tmp_path / "red.rrd",
        {"sim": (runs["reduced"], None)},  # type: ignore[dict-item]
        kinematics=model.kinematics,
    )
    ent = _entities(rrd)
    assert "/world/sim/robot/skeleton" in ent and "/world/sim/imu/tcp" in ent
    assert not any(e.endswith("bound_upper") for e in ent)  # no params, no bounds
    assert not any("/sigma_b/" in e for e in ent)


def test_runs_get_distinct_colours(runs: dict[str, RunLog]) -> None:
    ac, pd = runs["ac"], runs["pd"]
    assert _colour("a", ac, 0) != _colour("b", pd, 1)
    assert _colour("x", ac, 0) == _colour("y", ac, 3)  # by controller, whatever the label
    cyc = {_colour(f"l{i}", None, i) for i in range(4)}
    assert len(cyc) == 4


def test_recording_is_atomic_and_needs_a_target(runs: dict[str, object], tmp_path: Path) -> None:
    red = runs["reduced"]
    with pytest.raises(ValueError, match="needs a file"):
        record_runs({"sim": (red, None)})  # type: ignore[dict-item]
    target = tmp_path / "x.rrd"
    # an error while logging (stresses asked for without the parameters) leaves nothing
    with pytest.raises(ValueError, match="need the robot parameters"):
        record_runs({"sim": (red, None)}, path=target, stress=True)  # type: ignore[dict-item]
    assert not target.exists() and not list(tmp_path.iterdir())

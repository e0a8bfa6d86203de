"""Rerun recordings of closed-loop runs: the robot in 3D, the path, the TCP trail, time series.

Layout (entity paths, one ``<label>`` per run, e.g. ``mjcf`` and ``reduced``):

* ``world/path`` the desired TCP path; ``world/<label>/robot/geom_<i>`` the MJCF robot's boxes
  and cylinders posed at display rate (a reduced-model run is drawn as its link skeleton
  ``world/<label>/skeleton``); ``world/<label>/tcp_trail`` the TCP trail so far;
* ``plots/a2/<axis>/<label>`` and ``plots/a1/...`` accelerometers (``des`` the desired one),
  ``plots/Q_A/<axis>/<label>_true|_est`` and ``.../des``, ``plots/dQ_A/...``,
  ``plots/u_motor/<axis>/<label>``.

Time series go in with ``send_columns`` (one call per series, every control cycle); the 3D
scene at ``display_hz``. The blueprint (:func:`blueprint`) puts the 3D view left and the plots
right. Files are written atomically (memory sink, then temp file and rename).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from flexsim.atomic import atomic_write
from flexsim.kinematics import Kinematics
from flexsim.mjcf import Robot
from flexsim.runlog import RunLog

__all__ = ["blueprint", "log_run", "new_recording", "write_rrd", "write_scene_rrd"]

AXES = ("x", "y", "z")
JOINTS = ("axis1", "axis2", "axis3")
TIMELINE = "t"


def new_recording(name: str = "flexsim", *, spawn: bool = False) -> rr.RecordingStream:
    """A recording stream (``spawn=True``: also stream to a live viewer)."""
    rec = rr.RecordingStream(application_id=name)
    if spawn:
        rec.spawn()
    return rec


def _series(
    rec: rr.RecordingStream, path: str, t: NDArray[np.float64], v: NDArray[np.float64]
) -> None:
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn(TIMELINE, duration=t)],
        columns=rr.Scalars.columns(scalars=np.asarray(v, dtype=float)),
    )


def _geom_archetype(m: mujoco.MjModel, g: int) -> object | None:
    """The rerun archetype of MJCF geom ``g`` (box, cylinder or sphere) in its own frame."""
    size = m.geom_size[g]
    color = [int(255 * c) for c in m.geom_rgba[g]]
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color])
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color])
    return None


def _geom_poses(robot: Robot, qpos: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """(n, ngeom, 3) positions and (n, ngeom, 3, 3) orientations of every geom for each qpos."""
    m = robot.model
    d = mujoco.MjData(m)
    pos = np.zeros((len(qpos), m.ngeom, 3))
    mat = np.zeros((len(qpos), m.ngeom, 3, 3))
    for j, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos[j] = d.geom_xpos
        mat[j] = d.geom_xmat.reshape(-1, 3, 3)
    return pos, mat


def _moving_geoms(m: mujoco.MjModel) -> list[tuple[int, object]]:
    """(geom id, archetype) of every drawable geom that moves (the floor and pedestal don't)."""
    out = []
    for g in range(m.ngeom):
        arch = _geom_archetype(m, g) if int(m.geom_bodyid[g]) != 0 else None
        if arch is not None:
            out.append((g, arch))
    return out


def _log_geoms(
    rec: rr.RecordingStream, label: str, run: RunLog, robot: Robot, frames: NDArray[np.int_]
) -> None:
    assert run.qpos is not None
    pos, mat = _geom_poses(robot, run.qpos[frames])
    tcol = rr.TimeColumn(TIMELINE, duration=run.t[frames])
    for g, arch in _moving_geoms(robot.model):
        path = f"world/{label}/robot/geom_{g}"
        rec.log(path, arch, static=True)  # type: ignore[arg-type]
        rec.send_columns(
            path,
            indexes=[tcol],
            columns=rr.Transform3D.columns(translation=pos[:, g], mat3x3=mat[:, g]),
        )


def _save(rec: rr.RecordingStream, mem: object, path: str | os.PathLike[str]) -> Path:
    """Flush ``rec`` and write what its memory sink holds to ``path`` atomically."""
    rec.flush()
    data = mem.drain_as_bytes()  # type: ignore[attr-defined]
    return atomic_write(Path(path), lambda f: f.write(data))


def write_scene_rrd(
    path: str | os.PathLike[str],
    robot: Robot,
    poses: Mapping[str, NDArray[np.float64]],
    path_points: NDArray[np.float64],
    *,
    name: str = "flexsim",
) -> Path:
    """A static scene: the desired path and the MJCF robot at each named pose (label -> qpos),
    e.g. the start and the end of a motion (fig. 7)."""
    rec = new_recording(name)
    mem = rec.memory_recording()
    rec.send_blueprint(rrb.Blueprint(rrb.Spatial3DView(origin="world", name="path")))
    rec.log("world/path", rr.LineStrips3D([path_points], radii=0.006, colors=[[40, 180, 40]]),
            static=True)  # fmt: skip
    pos, mat = _geom_poses(robot, np.stack(list(poses.values())))
    for j, label in enumerate(poses):
        for g, arch in _moving_geoms(robot.model):
            p = f"world/{label}/robot/geom_{g}"
            rec.log(p, arch, static=True)  # type: ignore[arg-type]
            rec.log(p, rr.Transform3D(translation=pos[j, g], mat3x3=mat[j, g]), static=True)
    return _save(rec, mem, path)


def _log_skeleton(
    rec: rr.RecordingStream, label: str, run: RunLog, kin: Kinematics, frames: NDArray[np.int_]
) -> None:
    q = run["q_A"][frames]
    elbow, tcp = kin.fk(q)
    shoulder = np.broadcast_to(kin.shoulder, elbow.shape)
    for j, k in enumerate(frames):
        rec.set_time(TIMELINE, duration=float(run.t[k]))
        rec.log(
            f"world/{label}/skeleton",
            rr.LineStrips3D(
                [np.stack([shoulder[j], elbow[j], tcp[j]])], radii=0.015, colors=[[90, 140, 220]]
            ),
        )


def log_run(
    rec: rr.RecordingStream,
    label: str,
    run: RunLog,
    *,
    robot: Robot | None = None,
    kinematics: Kinematics | None = None,
    display_hz: float = 50.0,
    desired: bool = True,
) -> None:
    """Log one run under ``label``: the MJCF geometry if ``robot`` is given and the run has
    ``qpos``, else the skeleton (``kinematics`` needed), the TCP trail and every time series."""
    t = run.t
    step = max(1, round(1.0 / (display_hz * (t[1] - t[0]))))
    frames = np.arange(0, len(t), step)
    if desired:
        rec.log(
            "world/path",
            rr.LineStrips3D([run["tcp_des"]], radii=0.004, colors=[[40, 180, 40]]),
            static=True,
        )
    if robot is not None and run.qpos is not None:
        _log_geoms(rec, label, run, robot, frames)
    elif kinematics is not None:
        _log_skeleton(rec, label, run, kinematics, frames)
    tcp = run["tcp"]
    for k in frames:
        rec.set_time(TIMELINE, duration=float(t[k]))
        rec.log(
            f"world/{label}/tcp_trail",
            rr.LineStrips3D([tcp[: k + 1 : step]], radii=0.006, colors=[[230, 80, 40]]),
        )
    for sensor in ("a1", "a2"):
        for i, ax in enumerate(AXES):
            _series(rec, f"plots/{sensor}/{ax}/{label}", t, run[sensor][:, i])
            if desired:
                _series(rec, f"plots/{sensor}/{ax}/des", t, run[f"{sensor}_des"][:, i])
    for i, jn in enumerate(JOINTS):
        _series(rec, f"plots/Q_A/{jn}/{label}_true", t, run["Q_A_true"][:, i])
        _series(rec, f"plots/Q_A/{jn}/{label}_est", t, run["Q_A_est"][:, i])
        _series(rec, f"plots/dQ_A/{jn}/{label}_est", t, run["dQ_A_est"][:, i])
        _series(rec, f"plots/u_motor/{jn}/{label}", t, run["u_motor"][:, i])
        if desired:
            _series(rec, f"plots/Q_A/{jn}/des", t, run["Q_A_des"][:, i])
            _series(rec, f"plots/dQ_A/{jn}/des", t, run["dQ_A_des"][:, i])


def blueprint() -> rrb.Blueprint:
    """3D view on the left, the accelerometer, joint-torque and command plots on the right."""

    def tabs(group: str, names: tuple[str, ...]) -> rrb.Tabs:
        return rrb.Tabs(
            *[rrb.TimeSeriesView(origin=f"plots/{group}/{n}", name=f"{group} {n}") for n in names]
        )

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="robot"),
            rrb.Vertical(
                tabs("a2", AXES),
                tabs("a1", AXES),
                tabs("Q_A", JOINTS),
                tabs("dQ_A", JOINTS),
                tabs("u_motor", JOINTS),
            ),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


def write_rrd(
    path: str | os.PathLike[str],
    runs: Mapping[str, tuple[RunLog, Robot | None]],
    *,
    kinematics: Kinematics | None = None,
    name: str = "flexsim",
    spawn: bool = False,
) -> Path:
    """Write one ``.rrd`` with every run of ``runs`` (label -> (run, MJCF robot or None)).

    The first run also logs the desired signals. ``spawn=True`` also streams to a viewer."""
    rec = new_recording(name, spawn=spawn)
    mem = rec.memory_recording()
    rec.send_blueprint(blueprint())
    for j, (label, (run, robot)) in enumerate(runs.items()):
        log_run(rec, label, run, robot=robot, kinematics=kinematics, desired=j == 0)
    return _save(rec, mem, path)

"""Rerun recordings of closed-loop runs: the robot in 3D, the path, the TCP trail, time series.

Entity tree (one ``<label>`` per run, e.g. ``ac`` and ``pd``, or ``meas`` and ``sim``):

* ``world`` (z up, :class:`rerun.ViewCoordinates`), ``world/ground`` the floor and the
  pedestal, ``world/path`` the desired TCP path;
* ``world/<label>/robot/<part>/<body>`` the MJCF robot's bodies by name (parts ``base``,
  ``link1``, ``link2``, ``tip``), coloured per run so that two robots in one view differ; a
  reduced-model run is its link skeleton ``world/<label>/robot/skeleton``;
  ``world/<label>/imu/elbow`` and ``imu/tcp`` the two IMUs; ``world/<label>/tcp_trail``;
* ``plots/<quantity>/<axis>/<series>``: quantities ``a2``, ``a1`` (accelerometers, sensor
  frames), ``Q_A``, ``dQ_A``, ``u_motor`` and with ``stress=True`` ``sigma_b`` (eq. 34) and
  ``sigma_corner``; series ``<label>`` (or ``<label>_true`` / ``_est``), ``des`` the desired
  signal, ``bound_upper`` / ``bound_lower`` the bounds; every series named with its unit.

A run is sent as columns (one call per series, every control cycle); the 3D scene at
``display_hz``. The blueprint puts the 3D view left and the plots right. A file is written
through a temporary file and renamed at the end; ``spawn`` and ``connect`` also stream to a
viewer (a new one, or one running at an address) and fail at once when none can be reached.
"""

from __future__ import annotations

import os
import socket
import sys
import time
import urllib.parse
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from flexsim.infra.atomic import note_written, temp_prefix
from flexsim.infra.errors import FlexsimError, InputError
from flexsim.model.kinematics import Kinematics
from flexsim.model.mjcf import Robot
from flexsim.model.params import RobotParams
from flexsim.sim.runlog import RunLog

__all__ = [
    "DEFAULT_VIEWER",
    "Bounds",
    "RecordingWriteError",
    "ViewerUnavailableError",
    "blueprint",
    "log_run",
    "record_runs",
    "recording",
    "write_rrd",
    "write_scene_rrd",
]

FloatArray = NDArray[np.float64]
AXES = ("x", "y", "z")
JOINTS = ("axis1", "axis2", "axis3")
TIMELINE = "t"
#: where ``rr.spawn`` starts its viewer, and the default of ``--connect``
DEFAULT_VIEWER = "rerun+http://127.0.0.1:9876/proxy"
#: the longest a recording's final flush may wait [s]: the file writer writes while the run is
#: logged, so little is left at the end; one that died mid-file (a full disk) never finishes
FLUSH_TIMEOUT = 30.0
#: colours of the runs in one recording, by controller or label (others cycle through _CYCLE)
_COLOURS = {
    "ac": (60, 120, 220),
    "pd": (235, 140, 30),
    "meas": (60, 120, 220),
    "sim": (120, 120, 120),
    "des": (20, 20, 20),
}
_CYCLE = ((60, 120, 220), (235, 140, 30), (50, 170, 90), (200, 60, 160))
_BOUND = (200, 40, 40)
#: quantity -> (title, unit, axis names, scale from SI to the unit shown)
QUANTITIES = {
    "a2": ("TCP acceleration a2 (sensor frame)", "m/s^2", AXES, 1.0),
    "a1": ("third-joint acceleration a1 (sensor frame)", "m/s^2", AXES, 1.0),
    "Q_A": ("gear torque Q_A", "N m", JOINTS, 1.0),
    "dQ_A": ("gear torque rate dQ_A/dt", "N m/s", JOINTS, 1.0),
    "u_motor": ("motor torque command (motor side)", "N m", JOINTS, 1.0),
    "sigma_b": (
        "bending stress sigma_b (eq. 34)",
        "N/mm^2",
        ("beam1_out_of_plane", "beam1_in_plane", "beam2_in_plane"),
        1e-6,
    ),
    "sigma_corner": (
        "stress at the tube corner, (|M_in| + |M_out|) / W",
        "N/mm^2",
        ("beam1", "beam2"),
        1e-6,
    ),
}


class ViewerUnavailableError(FlexsimError, ConnectionError):
    """No rerun viewer can be started or reached (no display, or nothing at the address)."""

    exit_code = 2


class RecordingWriteError(FlexsimError, OSError):
    """A recording's file could not be written (rerun's file writer stopped: a full disk, a
    removed folder). With rerun-sdk 0.46.1 the stream of such a writer can hang when it is
    dropped and at interpreter exit, so a program that gets this error should end with
    ``os._exit`` (the ``flexsim`` command does)."""

    exit_code = 2


@dataclass(frozen=True)
class Bounds:
    """The bounds drawn as series: |Q_A|, |dQ_A|, |u_motor| (motor side) per axis, sigma_max."""

    Q_A: FloatArray
    dQ_A: FloatArray
    u_motor: FloatArray
    sigma_max: float

    @classmethod
    def from_params(cls, params: RobotParams) -> Bounds:
        lim = params.limits
        return cls(
            np.asarray(lim.Q_A),
            np.asarray(lim.dQ_A),
            np.asarray(lim.Q_M_motor),
            float(params.tube.sigma_max),
        )

    def of(self, quantity: str) -> FloatArray | None:
        if quantity in ("sigma_b", "sigma_corner"):
            return np.full(len(QUANTITIES[quantity][2]), self.sigma_max)
        return getattr(self, quantity, None)


def _colour(label: str, run: RunLog | None, index: int) -> tuple[int, int, int]:
    ctrl = (run.meta.get("controller") or {}).get("controller") if run is not None else None
    return _COLOURS.get(label) or _COLOURS.get(str(ctrl)) or _CYCLE[index % len(_CYCLE)]


# -- sinks -------------------------------------------------------------------------------------
def _reachable(url: str, timeout: float) -> bool:
    u = urllib.parse.urlparse(url)
    host, port = u.hostname or "127.0.0.1", u.port or 9876
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection((host, port), timeout=0.5):
                return True
        except OSError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.2)


def _check_display() -> None:
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ViewerUnavailableError(
            "--spawn needs a display for the rerun viewer (DISPLAY / WAYLAND_DISPLAY unset); "
            "write a file with --rrd and open it with `rerun FILE` elsewhere, or stream to a "
            "running viewer with --connect ADDR"
        )


def check_viewer(*, spawn: bool = False, connect: str | None = None) -> None:
    """Fail at once (before any work) when ``spawn`` or ``connect`` cannot work:
    :class:`ViewerUnavailableError` saying why and what would."""
    if spawn:
        _check_display()
    if connect is not None and not _reachable(connect, 2.0):
        raise ViewerUnavailableError(
            f"no rerun viewer at {connect}: start one with `rerun` (it listens on "
            f"{DEFAULT_VIEWER}) or pass its address to --connect"
        )


@contextmanager
def recording(
    name: str,
    path: str | os.PathLike[str] | None = None,
    *,
    spawn: bool = False,
    connect: str | None = None,
) -> Iterator[rr.RecordingStream]:
    """A recording stream to a file (``path``, written as a hidden ``.part`` file beside it,
    :func:`flexsim.infra.atomic.temp_prefix`, and renamed when the block ends without an error), a
    new viewer (``spawn``) and/or a running one (``connect``).

    Raises:
        ViewerUnavailableError: ``spawn`` without a display, or nothing listening at
            ``connect`` (or where a spawned viewer should be after 10 s).
        OSError: the file could not be written (a full disk: rerun's file writer stops),
            naming it; nothing of it is left.
    """
    check_viewer(spawn=spawn, connect=connect)
    rec = rr.RecordingStream(application_id=name)
    sinks: list[object] = []
    if spawn:
        rec.spawn(connect=False)
        if not _reachable(DEFAULT_VIEWER, 10.0):
            raise ViewerUnavailableError(
                f"the rerun viewer did not start (nothing at {DEFAULT_VIEWER} after 10 s)"
            )
        sinks.append(rr.GrpcSink(DEFAULT_VIEWER))
    if connect is not None:
        sinks.append(rr.GrpcSink(connect))
    part = None
    if path is not None:
        part = Path(path).with_name(f"{temp_prefix(Path(path).name)}.part")
        part.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(part)))
    if not sinks:
        raise InputError("a recording needs a file, --spawn or --connect")
    rec.set_sinks(*sinks)  # type: ignore[arg-type]
    try:
        yield rec
        try:
            # bounded: a file writer that died mid-file (a full disk) can leave rerun's
            # default flush (no time limit) waiting for ever
            rec.flush(timeout_sec=FLUSH_TIMEOUT)
            rec.disconnect()
        except RuntimeError as e:  # rerun's file writer stopped (ENOSPC, a removed folder)
            if part is None:
                raise
            raise RecordingWriteError(
                f"cannot write the recording {path}: {e} (is the disk full?)"
            ) from None
        if part is not None:
            os.replace(part, Path(path))  # type: ignore[arg-type]
            note_written(Path(path))  # type: ignore[arg-type]
    finally:
        if part is not None:
            part.unlink(missing_ok=True)


# -- the 3D scene ------------------------------------------------------------------------------
def _name(m: mujoco.MjModel, obj: mujoco.mjtObj, i: int, default: str) -> str:
    return mujoco.mj_id2name(m, obj, i) or default


def _part(body: str) -> str:
    """The part a body belongs to: link1 (beam 1's pieces ``b1_*`` and the elbow housing at its
    end), link2 (``b2_*``), tip, or base (the shoulder)."""
    if body.startswith("b1_") or body == "elbow_housing":
        return "link1"
    if body.startswith("b2_"):
        return "link2"
    return "tip" if body == "tip" else "base"


def _geom_archetype(m: mujoco.MjModel, g: int, tint: tuple[int, int, int] | None) -> object | None:
    """The rerun archetype of MJCF geom ``g`` (box, cylinder or sphere) in its own frame."""
    size = m.geom_size[g]
    rgb = np.asarray(m.geom_rgba[g][:3]) * 255
    if tint is not None:  # the run's colour over the model's, so two robots differ
        rgb = 0.35 * rgb + 0.65 * np.asarray(tint)
    color = [int(c) for c in rgb] + [255]
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color])
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color])
    return None


def _poses(robot: Robot, qpos: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Geom positions (n, ngeom, 3) and orientations (n, ngeom, 3, 3), site positions
    (n, nsite, 3) for each row of qpos."""
    m = robot.model
    d = mujoco.MjData(m)
    pos = np.zeros((len(qpos), m.ngeom, 3))
    mat = np.zeros((len(qpos), m.ngeom, 3, 3))
    site = np.zeros((len(qpos), m.nsite, 3))
    for j, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos[j], mat[j] = d.geom_xpos, d.geom_xmat.reshape(-1, 3, 3)
        site[j] = d.site_xpos
    return pos, mat, site


def _moving_geoms(m: mujoco.MjModel) -> list[tuple[int, str]]:
    """(geom id, entity path below ``robot``) of every drawable geom that moves."""
    out = []
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b == 0 or _geom_archetype(m, g, None) is None:
            continue
        body = _name(m, mujoco.mjtObj.mjOBJ_BODY, b, f"body{b}")
        geom = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g, "")
        out.append((g, f"{_part(body)}/{body}" + (f"/{geom}" if geom else "")))
    return out


def _log_world(rec: rr.RecordingStream, robot: Robot | None) -> None:
    """z up; the floor (the model's plane, or a 3 m square at z = -1.2 m) and the pedestal."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    z, half = -1.2, 3.0
    if robot is not None:
        m = robot.model
        for g in range(m.ngeom):
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                z, half = float(m.geom_pos[g][2]), float(max(m.geom_size[g][:2]))
            elif int(m.geom_bodyid[g]) == 0:
                arch = _geom_archetype(m, g, None)
                if arch is not None:
                    rec.log("world/ground/pedestal", arch, static=True)  # type: ignore[arg-type]
                    rec.log(
                        "world/ground/pedestal",
                        rr.Transform3D(translation=m.geom_pos[g], mat3x3=_quat_mat(m.geom_quat[g])),
                        static=True,
                    )
    rec.log(
        "world/ground/floor",
        rr.Boxes3D(
            centers=[[0, 0, z - 0.005]],
            half_sizes=[[half, half, 0.005]],
            colors=[[215, 215, 215]],
            fill_mode="solid",
        ),
        static=True,
    )


def _quat_mat(q: FloatArray) -> FloatArray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, dtype=float))
    return out.reshape(3, 3)


def write_scene_rrd(
    path: str | os.PathLike[str],
    robot: Robot,
    poses: Mapping[str, FloatArray],
    path_points: FloatArray,
    *,
    name: str = "flexsim",
) -> Path:
    """A static scene: the desired path and the MJCF robot at each named pose (label -> qpos),
    e.g. the start and the end of a motion (fig. 7)."""
    with recording(name, path) as rec:
        rec.send_blueprint(rrb.Blueprint(rrb.Spatial3DView(origin="world", name="path")))
        _log_world(rec, robot)
        rec.log(
            "world/path",
            rr.LineStrips3D([path_points], radii=0.006, colors=[[40, 180, 40]]),
            static=True,
        )
        pos, mat, _ = _poses(robot, np.stack(list(poses.values())))
        for j, label in enumerate(poses):
            tint = _CYCLE[j % len(_CYCLE)]
            for g, sub in _moving_geoms(robot.model):
                p = f"world/{label}/robot/{sub}"
                rec.log(p, _geom_archetype(robot.model, g, tint), static=True)  # type: ignore[arg-type]
                rec.log(p, rr.Transform3D(translation=pos[j, g], mat3x3=mat[j, g]), static=True)
    return Path(path)


def _log_robot(
    rec: rr.RecordingStream,
    label: str,
    run: RunLog,
    robot: Robot,
    frames: NDArray[np.int_],
    tint: tuple[int, int, int],
) -> None:
    assert run.qpos is not None
    m = robot.model
    pos, mat, site = _poses(robot, run.qpos[frames])
    tcol = rr.TimeColumn(TIMELINE, duration=run.t[frames])
    for g, sub in _moving_geoms(m):
        p = f"world/{label}/robot/{sub}"
        rec.log(p, _geom_archetype(m, g, tint), static=True)  # type: ignore[arg-type]
        rec.send_columns(
            p,
            indexes=[tcol],
            columns=rr.Transform3D.columns(translation=pos[:, g], mat3x3=mat[:, g]),
        )
    for name, sid in (("elbow", "imu_elbow"), ("tcp", "imu_tcp")):
        s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, sid)
        if s >= 0:
            _imu(rec, label, name, run.t[frames], site[:, s], tint)


def _imu(
    rec: rr.RecordingStream,
    label: str,
    name: str,
    t: FloatArray,
    xyz: FloatArray,
    tint: tuple[int, int, int],
) -> None:
    p = f"world/{label}/imu/{name}"
    rec.log(
        p, rr.Points3D.from_fields(radii=0.025, colors=[tint], labels=[f"IMU {name}"]), static=True
    )
    rec.send_columns(
        p, indexes=[rr.TimeColumn(TIMELINE, duration=t)], columns=rr.Points3D.columns(positions=xyz)
    )


def _log_skeleton(
    rec: rr.RecordingStream,
    label: str,
    run: RunLog,
    kin: Kinematics,
    frames: NDArray[np.int_],
    tint: tuple[int, int, int],
) -> None:
    elbow, tcp = kin.fk(run["q_A"][frames])
    shoulder = np.broadcast_to(kin.shoulder, elbow.shape)
    for j, k in enumerate(frames):
        rec.set_time(TIMELINE, duration=float(run.t[k]))
        rec.log(
            f"world/{label}/robot/skeleton",
            rr.LineStrips3D(
                [np.stack([shoulder[j], elbow[j], tcp[j]])], radii=0.015, colors=[tint]
            ),
        )
    _imu(rec, label, "elbow", run.t[frames], elbow, tint)
    _imu(rec, label, "tcp", run.t[frames], tcp, tint)


# -- time series -------------------------------------------------------------------------------
def _series(
    rec: rr.RecordingStream,
    path: str,
    t: FloatArray,
    v: FloatArray,
    *,
    name: str,
    colour: tuple[int, int, int],
    width: float = 1.5,
) -> None:
    rec.log(path, rr.SeriesLines(names=[name], colors=[colour], widths=[width]), static=True)
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn(TIMELINE, duration=t)],
        columns=rr.Scalars.columns(scalars=np.asarray(v, dtype=float)),
    )


def _quantity(
    rec: rr.RecordingStream,
    q: str,
    label: str,
    t: FloatArray,
    series: Mapping[str, FloatArray],
    colour: tuple[int, int, int],
    desired: FloatArray | None,
    bound: FloatArray | None,
    des: str = "des",
) -> None:
    """One quantity of one run: each named series, the desired one (entity ``des``) and the
    bounds, per axis."""
    _, unit, axes, scale = QUANTITIES[q]
    for i, ax in enumerate(axes):
        base = f"plots/{q}/{ax}"
        for suffix, v in series.items():
            # an estimate in a lighter shade of the run's colour
            light = (
                int(0.55 * colour[0] + 100),
                int(0.55 * colour[1] + 100),
                int(0.55 * colour[2] + 100),
            )
            shade = colour if suffix in ("", "_true") else light
            _series(
                rec,
                f"{base}/{label}{suffix}",
                t,
                v[:, i] * scale,
                name=f"{label}{suffix.replace('_', ' ')} [{unit}]",
                colour=shade,
            )
        if desired is not None:
            _series(
                rec,
                f"{base}/{des}",
                t,
                desired[:, i] * scale,
                name=f"{'desired' if des == 'des' else des.replace('_', ' ')} [{unit}]",
                colour=_COLOURS["des"],
                width=1.0,
            )
        if bound is not None:
            for side, s in (("upper", 1.0), ("lower", -1.0)):
                _series(
                    rec,
                    f"{base}/bound_{side}",
                    t[[0, -1]],
                    np.full(2, s * bound[i] * scale),
                    name=f"{'+' if s > 0 else '-'}bound {bound[i] * scale:g} {unit}",
                    colour=_BOUND,
                    width=1.0,
                )


def log_run(
    rec: rr.RecordingStream,
    label: str,
    run: RunLog,
    *,
    robot: Robot | None = None,
    kinematics: Kinematics | None = None,
    bounds: Bounds | None = None,
    stress: bool = False,
    params: RobotParams | None = None,
    display_hz: float = 50.0,
    desired: bool = True,
    index: int = 0,
    own_desired: bool = False,
) -> None:
    """Log one run under ``label``: the MJCF robot if ``robot`` is given and the run has
    ``qpos``, else the skeleton (``kinematics`` needed), the IMUs, the TCP trail and every time
    series; ``desired`` adds the desired signals and the path (``own_desired``: as the run's
    own, ``<label>_des`` and ``world/<label>/path``, for runs of different plans in one
    recording), ``bounds`` the bound lines, ``stress`` (with ``params``) the bending stresses of
    figs. 16/17."""
    t = run.t
    step = max(1, round(1.0 / (display_hz * (t[1] - t[0]))))
    frames = np.arange(0, len(t), step)
    colour = _colour(label, run, index)
    des = f"{label}_des" if own_desired else "des"
    if desired:
        rec.log(
            f"world/{label}/path" if own_desired else "world/path",
            rr.LineStrips3D([run["tcp_des"]], radii=0.004, colors=[[40, 180, 40]]),
            static=True,
        )
    if robot is not None and run.qpos is not None:
        _log_robot(rec, label, run, robot, frames, colour)
    elif kinematics is not None:
        _log_skeleton(rec, label, run, kinematics, frames, colour)
    tcp = run["tcp"]
    for k in frames:
        rec.set_time(TIMELINE, duration=float(t[k]))
        rec.log(
            f"world/{label}/tcp_trail",
            rr.LineStrips3D([tcp[: k + 1 : step]], radii=0.006, colors=[colour]),
        )
    b = bounds if desired else None
    for sensor in ("a2", "a1"):
        _quantity(
            rec,
            sensor,
            label,
            t,
            {"": run[sensor]},
            colour,
            run[f"{sensor}_des"] if desired else None,
            None,
            des,
        )
    _quantity(
        rec,
        "Q_A",
        label,
        t,
        {"_true": run["Q_A_true"], "_est": run["Q_A_est"]},
        colour,
        run["Q_A_des"] if desired else None,
        b.of("Q_A") if b else None,
        des,
    )
    _quantity(
        rec,
        "dQ_A",
        label,
        t,
        {"_est": run["dQ_A_est"]},
        colour,
        run["dQ_A_des"] if desired else None,
        b.of("dQ_A") if b else None,
        des,
    )
    _quantity(
        rec, "u_motor", label, t, {"": run["u_motor"]}, colour, None, b.of("u_motor") if b else None
    )
    if stress:
        if params is None:
            raise InputError("stress traces need the robot parameters (params=...)")
        from flexsim.analysis.metrics import sigma_b_combined, sigma_b_est

        _quantity(
            rec,
            "sigma_b",
            label,
            t,
            {"_true": run["sigma_b"], "_est": sigma_b_est(run, params)},
            colour,
            None,
            b.of("sigma_b") if b else None,
        )
        _quantity(
            rec,
            "sigma_corner",
            label,
            t,
            {"": sigma_b_combined(run, params)},
            colour,
            None,
            b.of("sigma_corner") if b else None,
        )


def blueprint(*, stress: bool = False) -> rrb.Blueprint:
    """3D view on the left; right, one tab per quantity (accelerations, joint torques, commands
    and stresses) with its axes stacked as in the paper's figures."""

    def stacked(q: str) -> rrb.Vertical:
        title, unit, axes, _ = QUANTITIES[q]
        return rrb.Vertical(
            *[
                rrb.TimeSeriesView(origin=f"plots/{q}/{a}", name=f"{title}, {a} [{unit}]")
                for a in axes
            ],
            name=title,
        )

    names = ["a2", "a1", "Q_A", "dQ_A", "u_motor"] + (["sigma_b", "sigma_corner"] if stress else [])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="robot"),
            rrb.Tabs(*[stacked(q) for q in names]),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


def record_runs(
    runs: Mapping[str, tuple[RunLog, Robot | None]],
    *,
    path: str | os.PathLike[str] | None = None,
    kinematics: Kinematics | None = None,
    params: RobotParams | None = None,
    stress: bool = False,
    name: str = "flexsim",
    spawn: bool = False,
    connect: str | None = None,
    own_desired: bool = False,
) -> Path | None:
    """One recording of every run of ``runs`` (label -> (run, MJCF robot or None)) to ``path``
    and/or a viewer (``spawn``, ``connect``); returns the file written, if any.

    The first run also logs the desired signals and, with ``params``, the bounds (runs of one
    plan); ``own_desired=True``: every run logs its own (runs of different plans);
    ``stress=True`` adds the bending stresses (figs. 16/17)."""
    bounds = Bounds.from_params(params) if params is not None else None
    robot0 = next((r for _, r in runs.values() if r is not None), None)
    with recording(name, path, spawn=spawn, connect=connect) as rec:
        rec.send_blueprint(blueprint(stress=stress))
        _log_world(rec, robot0)
        for j, (label, (run, robot)) in enumerate(runs.items()):
            log_run(
                rec,
                label,
                run,
                robot=robot,
                kinematics=kinematics,
                bounds=bounds,
                stress=stress,
                params=params,
                desired=own_desired or j == 0,
                index=j,
                own_desired=own_desired,
            )
    return Path(path) if path is not None else None


def write_rrd(
    path: str | os.PathLike[str],
    runs: Mapping[str, tuple[RunLog, Robot | None]],
    *,
    kinematics: Kinematics | None = None,
    params: RobotParams | None = None,
    stress: bool = False,
    name: str = "flexsim",
    own_desired: bool = False,
) -> Path:
    """:func:`record_runs` to the file ``path`` (written atomically); returns it."""
    record_runs(
        runs,
        path=path,
        kinematics=kinematics,
        params=params,
        stress=stress,
        name=name,
        own_desired=own_desired,
    )
    return Path(path)

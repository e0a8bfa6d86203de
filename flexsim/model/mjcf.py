"""The "real robot": an MJCF model built with ``mujoco.MjSpec`` from the parameter dataclasses.

Structure (names in quotes are MJCF names):

* Each axis i is a motor rotor hinge ``motor{i}`` (armature = J_rotor i^2, link side; the torque
  actuator ``act{i}`` has gear i and ctrl in motor-side N m, ctrlrange +-Q_M,motor) in series with
  an elastic hinge ``gear{i}`` (Harmonic Drive stiffness and damping). Axis 1 is vertical, axes 2
  and 3 turn about the arm plane's -y axis, as in :mod:`flexsim.model.kinematics`.
* Each link is a composite beam of N rigid pieces of the hollow tube (:func:`add_beam`): hinges at
  the mid-points of N equal segments, a half segment at each end, each hinge with stiffness
  E I / l_seg (times the exact tip-compliance factor of :func:`add_beam`) about the two
  bending axes (``b{k}_bend_y{j}`` in the arm plane, ``b{k}_bend_z{j}``
  out of it) and G J / l_seg about the tube axis (``b{k}_twist{j}``, optional). Damping is
  stiffness-proportional (time constant ``tube.damping_time``).
* Elbow housing, tip body and an optional point payload are rigid bodies. The IMU sites
  ``imu_elbow`` (the paper's 2a1) and ``imu_tcp`` (3a2) carry accelerometer and gyro sensors;
  the motors have position and velocity sensors.

MuJoCo 4 has no ``composite`` element and no cable plugin; its 1D ``flexcomp`` rods cannot carry
an articulated body at the free end and were slower and less accurate here, hence the explicit
chain of hinged pieces. Contacts are disabled (the arm never touches anything).
"""

from __future__ import annotations

import copy
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from flexsim.infra.atomic import atomic_write_text
from flexsim.infra.errors import InputError, SimulationUnstableError
from flexsim.model.kinematics import Kinematics
from flexsim.model.params import RobotParams, Tube, models_dir, with_overrides

__all__ = [
    "ROTOR_BODY_INERTIA",
    "ROTOR_BODY_MASS",
    "BeamInfo",
    "MjcfOptions",
    "Robot",
    "SimulationUnstableError",
    "add_beam",
    "bad_acceleration_count",
    "build_robot",
    "build_spec",
    "default_xml_path",
    "diverged_dof",
    "joint_of_dof",
    "model_xml",
    "simulate_passive",
    "step_checked",
    "write_model_xml",
]

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]

#: MuJoCo needs mass on every moving body; the rotor bodies get this much, taken from the housing
#: that carries them, and their spin inertia is taken from the armature, so totals stay exact.
ROTOR_BODY_MASS = 1e-3
ROTOR_BODY_INERTIA = 1e-7

_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}

_HINGE = mujoco.mjtJoint.mjJNT_HINGE
AXIS_Y = (0.0, -1.0, 0.0)  # in-plane bending / joints 2, 3: positive lifts the link
AXIS_Z = (0.0, 0.0, 1.0)  # out-of-plane bending / joint 1
AXIS_X = (1.0, 0.0, 0.0)  # torsion


@dataclass(frozen=True)
class MjcfOptions:
    """Build options of the MJCF robot.

    Attributes:
        segments: segments per link N (>= 1); the beam has N hinges and N + 1 pieces.
        torsion: add a torsion hinge at every node of beam 1 (it carries link 2's out-of-plane
            moments as torque about its axis).
        torsion_link2: torsion hinges in beam 2 too. Off by default: nothing but the tip's own
            roll inertia twists beam 2; without them the first four eigenfrequencies of the arm
            agree to 1 mHz and every mode below 95 Hz is kept (measured at mid-path), and a
            physics step costs about a quarter less (46 instead of 54 dofs).
        timestep: physics time step [s].
        integrator: "implicitfast" (default), "euler", "implicit" or "rk4" (RK4 diverges with
            these stiff beams; kept for experiments).
        payload: payload mass at the TCP [kg] (shorthand for the override
            ``payload.mass``; None keeps the parameter file's value).
        overrides: dotted parameter keys -> values (see :data:`flexsim.model.params.SCHEMA`).
    """

    segments: int = 8
    torsion: bool = True
    torsion_link2: bool = False
    timestep: float = 2e-4
    integrator: str = "implicitfast"
    payload: float | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.segments, int) or self.segments < 1:
            raise InputError(f"segments must be an integer >= 1, got {self.segments!r}")
        if not np.isfinite(self.timestep) or self.timestep <= 0:
            raise InputError(f"timestep must be > 0 s, got {self.timestep!r}")
        if self.integrator not in _INTEGRATORS:
            raise InputError(
                f"integrator must be one of {sorted(_INTEGRATORS)}, got {self.integrator!r}"
            )

    @property
    def all_overrides(self) -> dict[str, Any]:
        """``overrides`` with the ``payload`` shorthand applied."""
        out = dict(self.overrides)
        if self.payload is not None:
            out["payload.mass"] = self.payload
        return out


@dataclass(frozen=True)
class BeamInfo:
    """Joint names of one composite beam, root to tip."""

    name: str
    length: float
    segments: int
    node_x: FloatArray  # hinge positions along the beam [m]
    bend_y: tuple[str, ...]  # in-plane bending hinges
    bend_z: tuple[str, ...]  # out-of-plane bending hinges
    twist: tuple[str, ...]  # torsion hinges (empty without torsion)
    bodies: tuple[str, ...]  # the N + 1 pieces


def add_beam(
    parent: Any,
    *,
    name: str,
    length: float,
    tube: Tube,
    segments: int,
    torsion: bool,
    root_joint: Mapping[str, Any] | None = None,
    rgba: tuple[float, float, float, float] = (0.75, 0.75, 0.78, 1.0),
) -> tuple[Any, float, BeamInfo]:
    """Add a composite beam along +x of ``parent``; return (last piece, its end x, info).

    The beam of length L is cut into N equal segments of l = L / N; a hinge sits at every
    segment mid-point ((j + 1/2) l), so the rigid pieces are a half segment at the root, N - 1
    full segments and a half segment at the tip. Each hinge has the bending stiffness of the
    segment it replaces, k = (E I / l) (1 - 1 / (4 N^2)), and G J / l in torsion, with
    stiffness-proportional damping. The factor is exact, not fitted: with k = E I / l the chain's
    tip deflection under a tip load F is sum_j F (L - x_j)^2 / k = F L^3 / (3 E I) (1 - 1/(4N^2)),
    so the factor makes the tip compliance equal Euler-Bernoulli's at every N (it also halves the
    frequency errors: f1 +0.13 %, f2 +0.83 % at N = 8, against +0.33 % and +1.03 % without).
    ``root_joint`` (MjsJoint attributes) adds a joint to the root piece, e.g. the gear spring.
    """
    if segments < 1:
        raise InputError(f"segments must be >= 1, got {segments}")
    l_seg = length / segments
    k_bend = tube.youngs_modulus * tube.second_moment / l_seg * (1.0 - 0.25 / segments**2)
    k_twist = tube.shear_modulus * tube.torsion_constant / l_seg
    beta = tube.damping_time
    half = tube.outer_width / 2.0
    node_x = (np.arange(segments) + 0.5) * l_seg
    piece_len = [l_seg / 2.0] + [l_seg] * (segments - 1) + [l_seg / 2.0]
    bend_y: list[str] = []
    bend_z: list[str] = []
    twist: list[str] = []
    bodies: list[str] = []
    body = parent
    x0 = 0.0
    for j, lp in enumerate(piece_len):
        body = body.add_body(name=f"{name}_p{j}", pos=[x0, 0.0, 0.0])
        m, inertia = tube.piece(lp)
        body.mass = m
        body.ipos = [lp / 2.0, 0.0, 0.0]
        body.inertia = inertia.tolist()
        body.explicitinertial = True
        bodies.append(body.name)
        if j == 0 and root_joint is not None:
            body.add_joint(type=_HINGE, **root_joint)
        if j > 0:  # the hinge at the piece's root, node j - 1
            specs = [("bend_y", AXIS_Y, k_bend, bend_y), ("bend_z", AXIS_Z, k_bend, bend_z)]
            if torsion:
                specs.append(("twist", AXIS_X, k_twist, twist))
            for kind, axis, k, names in specs:
                jn = f"{name}_{kind}{j - 1}"
                body.add_joint(
                    name=jn,
                    type=_HINGE,
                    axis=list(axis),
                    stiffness=[k, 0.0, 0.0],
                    damping=[beta * k, 0.0, 0.0],
                )
                names.append(jn)
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[lp / 2.0, half, half],
            pos=[lp / 2.0, 0, 0],
            rgba=list(rgba),
            contype=0,
            conaffinity=0,
            mass=0.0,
            group=1,
        )
        x0 = lp  # the next piece starts at this one's end (its frame is at the hinge)
    info = BeamInfo(
        name,
        length,
        segments,
        node_x.astype(float),
        tuple(bend_y),
        tuple(bend_z),
        tuple(twist),
        tuple(bodies),
    )
    return body, piece_len[-1], info


def _rigid(body: Any, mass: float, com: Any, inertia: Any) -> None:
    body.mass = float(mass)
    body.ipos = [float(c) for c in com]
    body.inertia = [max(float(i), 1e-9) for i in inertia]
    body.explicitinertial = True


def _add_rotor(parent: Any, i: int, axis: tuple[float, ...], armature: float) -> Any:
    rotor = parent.add_body(name=f"rotor{i}", pos=[0.0, 0.0, 0.0])
    _rigid(rotor, ROTOR_BODY_MASS, [0, 0, 0], [ROTOR_BODY_INERTIA] * 3)
    rotor.add_joint(
        name=f"motor{i}", type=_HINGE, axis=list(axis), armature=armature - ROTOR_BODY_INERTIA
    )
    return rotor


def _gear_joint(params: RobotParams, i: int, axis: tuple[float, ...]) -> dict[str, Any]:
    d = params.drives
    return {
        "name": f"gear{i}",
        "axis": list(axis),
        "stiffness": [float(d.gear_stiffness[i - 1]), 0.0, 0.0],
        "damping": [float(d.gear_damping[i - 1]), 0.0, 0.0],
    }


def build_spec(params: RobotParams, options: MjcfOptions) -> tuple[mujoco.MjSpec, list[BeamInfo]]:
    """The robot as an MjSpec (not compiled) and the two beams' joint names."""
    ov = options.all_overrides
    p = with_overrides(params, ov) if ov else params
    spec = mujoco.MjSpec()
    spec.modelname = p.name
    spec.option.timestep = options.timestep
    spec.option.integrator = _INTEGRATORS[options.integrator]
    spec.option.gravity = [0.0, 0.0, -p.gravity]
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    spec.compiler.autolimits = True
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    J = p.drives.rotor_inertia
    b = p.bodies
    world = spec.worldbody
    world.add_light(pos=[0.5, 0.0, 3.0], dir=[0.0, 0.0, -1.0])
    world.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[3, 3, 0.1],
        pos=[0, 0, -1.2],
        rgba=[0.9, 0.9, 0.9, 1],
        contype=0,
        conaffinity=0,
    )
    pedestal = [float(p.shoulder[0]), float(p.shoulder[1]), float(p.shoulder[2]) - 0.6]
    world.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.08, 0.6],
        pos=pedestal,
        rgba=[0.3, 0.3, 0.35, 1],
        contype=0,
        conaffinity=0,
    )
    base = world.add_body(name="base", pos=[float(x) for x in p.shoulder])

    # axis 1: rotor in the (fixed) base, gear spring, shoulder housing (carries motor 2)
    r1 = _add_rotor(base, 1, AXIS_Z, float(J[0]))
    shoulder = r1.add_body(name="shoulder_housing")
    shoulder.add_joint(type=_HINGE, **_gear_joint(p, 1, AXIS_Z))
    _rigid(
        shoulder,
        b.shoulder_housing.mass - ROTOR_BODY_MASS,
        b.shoulder_housing.com,
        b.shoulder_housing.inertia,
    )
    shoulder.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.07, 0.06],
        quat=[0.7071068, 0.7071068, 0, 0],
        rgba=[0.2, 0.35, 0.6, 1],
        contype=0,
        conaffinity=0,
        mass=0.0,
    )

    # axis 2 and beam 1
    r2 = _add_rotor(shoulder, 2, AXIS_Y, float(J[1]))
    last1, end1, beam1 = add_beam(
        r2,
        name="b1",
        length=float(p.link_lengths[0]),
        tube=p.tube,
        segments=options.segments,
        torsion=options.torsion,
        root_joint=_gear_joint(p, 2, AXIS_Y),
    )
    elbow = last1.add_body(name="elbow_housing", pos=[end1, 0.0, 0.0])
    _rigid(
        elbow, b.elbow_housing.mass - ROTOR_BODY_MASS, b.elbow_housing.com, b.elbow_housing.inertia
    )
    elbow.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.06, 0.075],
        quat=[0.7071068, 0.7071068, 0, 0],
        rgba=[0.2, 0.35, 0.6, 1],
        contype=0,
        conaffinity=0,
        mass=0.0,
    )
    elbow.add_site(
        name="imu_elbow",
        pos=[float(x) for x in p.sensors.imu_elbow_offset],
        size=[0.015, 0.015, 0.015],
        rgba=[1, 0.5, 0, 1],
    )

    # axis 3 and beam 2
    r3 = _add_rotor(elbow, 3, AXIS_Y, float(J[2]))
    last2, end2, beam2 = add_beam(
        r3,
        name="b2",
        length=float(p.link_lengths[1]),
        tube=p.tube,
        segments=options.segments,
        torsion=options.torsion and options.torsion_link2,
        root_joint=_gear_joint(p, 3, AXIS_Y),
    )
    tip = last2.add_body(name="tip", pos=[end2, 0.0, 0.0])
    _rigid(tip, b.tip.mass, b.tip.com, b.tip.inertia)
    tip.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.04, 0.04, 0.04],
        rgba=[0.8, 0.3, 0.2, 1],
        contype=0,
        conaffinity=0,
        mass=0.0,
    )
    tip.add_site(
        name="imu_tcp",
        pos=[float(x) for x in p.sensors.imu_tcp_offset],
        size=[0.015, 0.015, 0.015],
        rgba=[1, 0.5, 0, 1],
    )
    tip.add_site(name="tcp", size=[0.01, 0.01, 0.01], rgba=[0, 1, 0, 1])
    if p.payload_mass > 0:
        pl = tip.add_body(name="payload", pos=[p.payload_com_offset, 0.0, 0.0])
        _rigid(pl, p.payload_mass, [0, 0, 0], [1e-9] * 3)
        pl.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.05],
            rgba=[0.4, 0.4, 0.4, 1],
            contype=0,
            conaffinity=0,
            mass=0.0,
        )

    for i in (1, 2, 3):
        lim = float(p.limits.Q_M_motor[i - 1])
        spec.add_actuator(
            name=f"act{i}",
            target=f"motor{i}",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gear=[float(p.drives.gear_ratio[i - 1]), 0, 0, 0, 0, 0],
            ctrllimited=True,
            ctrlrange=[-lim, lim],
        )
    S = mujoco.mjtSensor
    site = mujoco.mjtObj.mjOBJ_SITE
    joint = mujoco.mjtObj.mjOBJ_JOINT
    for name, kind, obj, objtype in (
        *((f"q_M{i}", S.mjSENS_JOINTPOS, f"motor{i}", joint) for i in (1, 2, 3)),
        *((f"dq_M{i}", S.mjSENS_JOINTVEL, f"motor{i}", joint) for i in (1, 2, 3)),
        ("a1", S.mjSENS_ACCELEROMETER, "imu_elbow", site),
        ("a2", S.mjSENS_ACCELEROMETER, "imu_tcp", site),
        ("gyro1", S.mjSENS_GYRO, "imu_elbow", site),
        ("gyro2", S.mjSENS_GYRO, "imu_tcp", site),
    ):  # this order is flexsim.sim.plants.SAMPLE_LAYOUT: sensordata is the sample as it is
        spec.add_sensor(name=name, type=kind, objname=obj, objtype=objtype)
    return spec, [beam1, beam2]


@dataclass(frozen=True)
class Robot:
    """A compiled MJCF robot and the indices the simulator and the experiments need."""

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    params: RobotParams  # with the build overrides applied
    options: MjcfOptions
    beams: tuple[BeamInfo, BeamInfo]

    def _dof(self, joint: str) -> int:
        return int(self.model.jnt_dofadr[self.model.joint(joint).id])

    def _qpos(self, joint: str) -> int:
        return int(self.model.jnt_qposadr[self.model.joint(joint).id])

    @cached_property
    def motor_dofs(self) -> NDArray[np.int_]:
        return np.array([self._dof(f"motor{i}") for i in (1, 2, 3)])

    @cached_property
    def motor_qpos(self) -> NDArray[np.int_]:
        return np.array([self._qpos(f"motor{i}") for i in (1, 2, 3)])

    @cached_property
    def gear_dofs(self) -> NDArray[np.int_]:
        return np.array([self._dof(f"gear{i}") for i in (1, 2, 3)])

    @cached_property
    def gear_qpos(self) -> NDArray[np.int_]:
        return np.array([self._qpos(f"gear{i}") for i in (1, 2, 3)])

    @cached_property
    def elastic_dofs(self) -> NDArray[np.int_]:
        """All dofs except the motor rotors (gear springs and beam hinges)."""
        return np.setdiff1d(np.arange(self.model.nv), self.motor_dofs)

    def beam_dofs(self, beam: int, kind: str) -> NDArray[np.int_]:
        """Dofs of one beam's hinges of ``kind`` ('bend_y', 'bend_z', 'twist'), root to tip."""
        names: tuple[str, ...] = getattr(self.beams[beam], kind)
        return np.array([self._dof(n) for n in names], dtype=int)

    @cached_property
    def site_ids(self) -> dict[str, int]:
        return {n: self.model.site(n).id for n in ("imu_elbow", "imu_tcp", "tcp")}

    @cached_property
    def kinematics(self) -> Kinematics:
        return Kinematics.from_params(self.params)

    def sensor(self, data: mujoco.MjData, name: str) -> FloatArray:
        s = self.model.sensor(name)
        return np.array(data.sensordata[s.adr[0] : s.adr[0] + s.dim[0]])

    def motor_angles(self, data: mujoco.MjData) -> FloatArray:
        """q_M (link side) [rad]."""
        return np.array(data.qpos[self.motor_qpos])

    def tcp(self, data: mujoco.MjData) -> FloatArray:
        return np.array(data.site_xpos[self.site_ids["tcp"]])

    def link_angles(self, data: mujoco.MjData) -> FloatArray:
        """q_A of the real robot: the analytic IK of the real TCP position (docs/design.md)."""
        return self.kinematics.ik(self.tcp(data))

    def gear_torques(self, data: mujoco.MjData) -> FloatArray:
        """True Q_A: the gear spring torque acting on the link, K_gear (q_M - q_A,gear) [N m].

        The gear hinge angle is link minus motor, so its spring torque qfrc_spring (on the
        link side of the hinge) is the torque the gear transmits to the link."""
        return np.array(data.qfrc_spring[self.gear_dofs])

    def set_pose(self, data: mujoco.MjData, q: FloatArray) -> None:
        """Undeformed pose: motor angles q, every spring at rest, zero velocity."""
        data.qpos[:] = self.model.qpos0
        data.qpos[self.motor_qpos] = q
        data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, data)

    @property
    def moving_mass(self) -> float:
        """Mass carried by axis 2 (everything past rotor 2), to compare with the parameters."""
        b = self.model.body("rotor2").id
        return float(self.model.body_subtreemass[b] - self.model.body_mass[b])


def build_robot(params: RobotParams, options: MjcfOptions | None = None) -> Robot:
    """Compile the MJCF robot for ``params`` (see :class:`MjcfOptions`)."""
    options = options or MjcfOptions()
    spec, beams = build_spec(params, options)
    ov = options.all_overrides
    p = with_overrides(params, ov) if ov else params
    model = spec.compile()
    return Robot(model, spec, p, options, (beams[0], beams[1]))


def single_factorization_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``model`` that takes the same implicit-damping step with one factorisation.

    implicitfast (and Euler with implicit damping) solve (M + h D) qacc = f per step, where D
    is the joint damping and f includes the damping force -D qvel; MuJoCo factorises M in the
    forward pass and then M + h D again: two dense 46 x 46 factorisations, half of a step's
    time. Folding h D into the armature makes the forward pass factorise M + h D itself, and
    Euler without its own implicit damping (``mjDSBL_EULERDAMP``) then integrates that qacc:
    v+ = v + h qacc, q+ from v+, the same update. Only the accelerometers differ: they read
    the implicit qacc (the one integrated) instead of M^-1 f (0.001 % normalised RMS apart in
    the closed loop, tests/test_sim.py). Statics are unchanged; kinetic-energy and mass-matrix
    queries would see the extra armature, so the robot's own model stays physical and only a
    simulator steps this copy.

    The identity holds when joint damping is the only velocity derivative of the forces; for
    anything else (actuators with velocity terms, tendon damping, fluid forces, other
    integrators) ``model`` is returned unchanged.
    """
    opt = model.opt
    implicit_damping = opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST or (
        opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
        and not opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    )
    velocity_terms = (
        np.any(model.actuator_biastype != int(mujoco.mjtBias.mjBIAS_NONE))
        or np.any(model.actuator_dyntype != int(mujoco.mjtDyn.mjDYN_NONE))
        or np.any(model.actuator_gaintype != int(mujoco.mjtGain.mjGAIN_FIXED))
        or (model.ntendon > 0 and np.any(model.tendon_damping != 0))
        or opt.density != 0
        or opt.viscosity != 0
    )
    if not implicit_damping or velocity_terms or not np.any(model.dof_damping > 0):
        return model
    out = copy.deepcopy(model)
    out.dof_armature[:] = model.dof_armature + opt.timestep * model.dof_damping
    out.opt.integrator = int(mujoco.mjtIntegrator.mjINT_EULER)
    out.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    return out


def bad_acceleration_count(data: mujoco.MjData) -> int:
    """How often MuJoCo has warned of a bad acceleration so far (the count
    :func:`diverged_dof` compares with)."""
    return int(data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number)


def diverged_dof(data: mujoco.MjData, warnings_before: int, *, vmax: float = 1e4) -> int | None:
    """The dof a diverged simulation names, or None: MuJoCo's bad-acceleration warning since
    ``warnings_before`` (MuJoCo then resets the state and records the dof in ``lastinfo``) or a
    non-finite or exploding velocity (|qvel| > vmax rad/s, the largest one)."""
    warn = data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]
    if warn.number > warnings_before:
        return int(warn.lastinfo)
    if not np.all(np.isfinite(data.qvel)) or np.max(np.abs(data.qvel)) > vmax:
        return int(np.argmax(np.nan_to_num(np.abs(data.qvel), nan=np.inf)))
    return None


def joint_of_dof(model: mujoco.MjModel, dof: int) -> str:
    return str(model.joint(int(model.dof_jntid[min(max(dof, 0), model.nv - 1)])).name)


def step_checked(robot: Robot, data: mujoco.MjData, nstep: int = 1, *, vmax: float = 1e4) -> None:
    """``mj_step`` ``nstep`` times, then raise :class:`SimulationUnstableError` if it diverged.

    Divergence is MuJoCo's bad-acceleration warning (MuJoCo then resets the state, so the dof it
    records in ``lastinfo`` names the joint and the chunk's start time locates it) or a finite
    but exploding velocity (|qvel| > vmax rad/s)."""
    m = robot.model
    n0, t0 = bad_acceleration_count(data), data.time
    mujoco.mj_step(m, data, nstep)
    dof = diverged_dof(data, n0, vmax=vmax)
    if dof is None:
        return
    jname = joint_of_dof(m, dof)
    raise SimulationUnstableError(
        f"simulation unstable between t = {t0:.6g} s and {t0 + nstep * m.opt.timestep:.6g} s in "
        f"joint '{jname}' (dof {dof}); timestep {m.opt.timestep:g} s with integrator "
        f"{robot.options.integrator}: use implicitfast or euler with a timestep of at most "
        f"twice the beam damping time ({2 * robot.params.tube.damping_time:g} s)"
    )


def simulate_passive(
    robot: Robot, data: mujoco.MjData, duration: float, *, chunk: int = 10
) -> None:
    """Step with zero motor torque for ``duration`` seconds, checking for divergence."""
    data.ctrl[:] = 0.0
    for _ in range(round(duration / robot.model.opt.timestep / chunk)):
        step_checked(robot, data, chunk)


def default_xml_path() -> Path:
    return models_dir() / "elrob.xml"


def model_xml(params: RobotParams, options: MjcfOptions | None = None) -> str:
    """The MJCF text of the robot (what ``flexsim model build`` writes)."""
    spec, _ = build_spec(params, options or MjcfOptions())
    header = (
        "<!-- Generated by `flexsim model build` from models/elrob.toml "
        f"(robot digest {params.robot_digest()[:16]}); do not edit: rebuild. -->\n"
    )
    return header + str(spec.to_xml())


def write_model_xml(
    params: RobotParams,
    path: str | os.PathLike[str] | None = None,
    options: MjcfOptions | None = None,
) -> Path:
    """Write the MJCF atomically (temp file, then rename)."""
    out = Path(path) if path is not None else default_xml_path()
    return atomic_write_text(out, model_xml(params, options))

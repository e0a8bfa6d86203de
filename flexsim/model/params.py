"""Robot parameters: load and validate ``models/elrob.toml`` into frozen dataclasses.

The TOML file is the single source of truth for both the reduced model and the MJCF robot. Each
entry is ``{value, unit, source}``; the unit is checked against :data:`SCHEMA`. Derived section
values (area A, second moment I, section modulus W, torsion constant J, mass per length,
sigma_max of eq. (35)) are properties of :class:`Tube`.

Overrides (used by the mismatch studies and the MJCF builder) are dotted keys such as
``"drives.gear_stiffness"`` applied to the flat value table before the dataclasses are built, so
an overridden parameter set is validated exactly like a file.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.atomic import jsonable
from flexsim.infra.errors import InputError
from flexsim.infra.files import read_toml

__all__ = [
    "DEFAULT_PARAMS_PATH",
    "REDUCED_KEYS",
    "SCHEMA",
    "Bodies",
    "Drives",
    "Limits",
    "ParameterError",
    "PathSpec",
    "RigidBody",
    "RobotParams",
    "Sensors",
    "StiffnessEstimateWarning",
    "Tube",
    "format_value",
    "load_params",
    "models_dir",
    "parameter_table",
    "with_overrides",
]

FloatArray = NDArray[np.float64]


class ParameterError(InputError):
    """A parameter file or override is malformed; the message names the key and the value."""


def models_dir() -> Path:
    """The folder of the shipped parameter files and the generated MJCF, the package
    ``flexsim.models``: ``flexsim/models`` in the wheel, the repository's top-level ``models/`` in
    a checkout (mapped by ``[tool.setuptools.package-dir]``)."""
    return Path(str(importlib.resources.files("flexsim.models")))


DEFAULT_PARAMS_PATH = models_dir() / "elrob.toml"


@dataclass(frozen=True)
class _Spec:
    unit: str
    shape: tuple[int, ...]  # () for a scalar
    check: str  # "pos", "nonneg", "any", "bool"


# key -> expected unit, shape, sign check. Every key is required.
SCHEMA: dict[str, _Spec] = {
    "environment.gravity": _Spec("m/s^2", (), "nonneg"),
    "geometry.shoulder": _Spec("m", (3,), "any"),
    "geometry.link_lengths": _Spec("m", (2,), "pos"),
    "tube.outer_width": _Spec("m", (), "pos"),
    "tube.wall_thickness": _Spec("m", (), "pos"),
    "tube.youngs_modulus": _Spec("Pa", (), "pos"),
    "tube.shear_modulus": _Spec("Pa", (), "pos"),
    "tube.density": _Spec("kg/m^3", (), "pos"),
    "tube.sigma_bS": _Spec("Pa", (), "pos"),
    "tube.safety_factor": _Spec("1", (), "pos"),
    "tube.damping_time": _Spec("s", (), "nonneg"),
    **{
        f"bodies.{b}.{k}": spec
        for b in ("shoulder_housing", "elbow_housing", "tip")
        for k, spec in (
            ("mass", _Spec("kg", (), "nonneg")),
            ("com", _Spec("m", (3,), "any")),
            ("inertia", _Spec("kg*m^2", (3,), "nonneg")),
        )
    },
    "payload.mass": _Spec("kg", (), "nonneg"),
    "payload.max_mass": _Spec("kg", (), "nonneg"),
    "payload.com_offset": _Spec("m", (), "any"),
    "drives.gear_ratio": _Spec("1", (3,), "pos"),
    "drives.rotor_inertia_motor": _Spec("kg*m^2", (3,), "pos"),
    "drives.gear_stiffness": _Spec("N*m/rad", (3,), "pos"),
    "drives.gear_damping": _Spec("N*m*s/rad", (3,), "nonneg"),
    "drives.friction_viscous": _Spec("N*m*s/rad", (3,), "nonneg"),
    "drives.friction_coulomb": _Spec("N*m", (3,), "nonneg"),
    "sensors.imu_elbow_offset": _Spec("m", (3,), "any"),
    "sensors.imu_tcp_offset": _Spec("m", (3,), "any"),
    "sensors.control_cycle": _Spec("s", (), "pos"),
    "sensors.sensor_delay": _Spec("s", (), "nonneg"),
    "limits.Q_M_motor": _Spec("N*m", (3,), "pos"),
    "limits.Q_A": _Spec("N*m", (3,), "pos"),
    "limits.dQ_A": _Spec("N*m/s", (3,), "pos"),
    "limits.dq_M": _Spec("rad/s", (3,), "pos"),
    "limits.d3q_A": _Spec("rad/s^3", (3,), "pos"),
    "path.start": _Spec("m", (3,), "any"),
    "path.end": _Spec("m", (3,), "any"),
    "path.elbow_up": _Spec("1", (), "bool"),
    "reduced.stiffness": _Spec("N*m/rad", (3,), "pos"),
    "reduced.stiffness_coupling": _Spec("N*m/rad", (3,), "any"),
    "reduced.beam_compliance": _Spec("1", (), "bool"),
}
#: keys that ``models/reduced.toml`` (written by ``flexsim identify``) replaces
REDUCED_KEYS = ("reduced.stiffness", "reduced.stiffness_coupling")


def _frozen(a: Any) -> FloatArray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Tube:
    """Square hollow section of both links (outer width b, wall t), S235 steel."""

    outer_width: float
    wall_thickness: float
    youngs_modulus: float
    shear_modulus: float
    density: float
    sigma_bS: float
    safety_factor: float
    damping_time: float

    @property
    def inner_width(self) -> float:
        return self.outer_width - 2.0 * self.wall_thickness

    @property
    def area(self) -> float:
        """Cross-section area A = b^2 - (b - 2t)^2 [m^2]."""
        return self.outer_width**2 - self.inner_width**2

    @property
    def second_moment(self) -> float:
        """Second moment of area about either principal axis, I = (b^4 - b_i^4) / 12 [m^4]."""
        return (self.outer_width**4 - self.inner_width**4) / 12.0

    @property
    def section_modulus(self) -> float:
        """Section modulus W = I / (b / 2) [m^3] of eq. (34)."""
        return self.second_moment / (0.5 * self.outer_width)

    @property
    def polar_moment(self) -> float:
        """Polar second moment I_p = 2 I [m^4] (mass moment of inertia per density and length)."""
        return 2.0 * self.second_moment

    def piece(self, length: float) -> tuple[float, NDArray[np.float64]]:
        """Mass [kg] and principal inertia about the centre [kg m^2] of a piece of tube of
        ``length`` along its x axis: rho l I_p about the axis, m l^2 / 12 + rho l I across
        (thin-walled; the MJCF beam pieces and the reduced model's links alike)."""
        m = self.mass_per_length * length
        across = m * length**2 / 12.0 + self.density * length * self.second_moment
        return m, np.array([self.density * length * self.polar_moment, across, across])

    @property
    def torsion_constant(self) -> float:
        """Saint-Venant torsion constant of a thin-walled closed square tube (Bredt):
        J = 4 A_m^2 t / s = t (b - t)^3 with the mid-line width b - t [m^4]."""
        b_m = self.outer_width - self.wall_thickness
        return self.wall_thickness * b_m**3

    @property
    def mass_per_length(self) -> float:
        """rho * A [kg/m]."""
        return self.density * self.area

    @property
    def sigma_max(self) -> float:
        """Maximum permissible bending stress sigma_bS / SF, eq. (35) [Pa]."""
        return self.sigma_bS / self.safety_factor


@dataclass(frozen=True)
class RigidBody:
    """A rigid body: mass, centre of mass and principal inertia (about the COM) in its frame."""

    mass: float
    com: FloatArray
    inertia: FloatArray


@dataclass(frozen=True)
class Bodies:
    shoulder_housing: RigidBody
    elbow_housing: RigidBody
    tip: RigidBody


@dataclass(frozen=True)
class Drives:
    """Motors and Harmonic Drive gears. Everything link side except ``rotor_inertia_motor``."""

    gear_ratio: FloatArray
    rotor_inertia_motor: FloatArray
    gear_stiffness: FloatArray
    gear_damping: FloatArray
    friction_viscous: FloatArray
    friction_coulomb: FloatArray

    @property
    def rotor_inertia(self) -> FloatArray:
        """Rotor inertia reflected to the link side, J_rotor * i^2 (the diagonal of M_M, eq. 12)."""
        return self.rotor_inertia_motor * self.gear_ratio**2


@dataclass(frozen=True)
class Sensors:
    imu_elbow_offset: FloatArray
    imu_tcp_offset: FloatArray
    control_cycle: float
    sensor_delay: float


@dataclass(frozen=True)
class Limits:
    """Bounds of eqs. (29) and (31), symmetric (lb = -ub)."""

    Q_M_motor: FloatArray
    Q_A: FloatArray
    dQ_A: FloatArray
    dq_M: FloatArray
    d3q_A: FloatArray
    gear_ratio: FloatArray = field(repr=False)

    @property
    def Q_M(self) -> FloatArray:
        """Motor torque bound on the link side, Q_M,motor * i [N m]."""
        return self.Q_M_motor * self.gear_ratio


@dataclass(frozen=True)
class PathSpec:
    """The straight line of eq. (32) and the elbow branch used along it."""

    start: FloatArray
    end: FloatArray
    elbow_up: bool

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))


@dataclass(frozen=True)
class RobotParams:
    """All robot parameters, validated. Build with :func:`load_params`."""

    name: str
    gravity: float
    shoulder: FloatArray
    link_lengths: FloatArray
    tube: Tube
    bodies: Bodies
    payload_mass: float
    payload_max_mass: float
    #: the payload's centre of mass along the tip axis (link 2's x axis), from the TCP [m]
    payload_com_offset: float
    drives: Drives
    sensors: Sensors
    limits: Limits
    path: PathSpec
    stiffness: FloatArray  # reduced-model K of eq. (14), (3, 3) symmetric positive definite
    stiffness_source: str
    #: the reduced model carries the beams' quasi-static out-of-plane deflection
    #: (:mod:`flexsim.model.lateral`) instead of lumping it into K11
    beam_compliance: bool
    values: Mapping[str, Any] = field(repr=False)  # flat key -> value table it was built from

    @property
    def link_masses(self) -> FloatArray:
        """Masses of the two tubes, rho A l [kg]."""
        return self.tube.mass_per_length * self.link_lengths

    @property
    def total_moving_mass(self) -> float:
        """Everything carried by axis 2: both tubes, elbow housing, tip body and payload [kg]."""
        b = self.bodies
        return float(self.link_masses.sum() + b.elbow_housing.mass + b.tip.mass + self.payload_mass)

    def digest(self, *, without: tuple[str, ...] = ()) -> str:
        """SHA-256 of the canonical value table: the cache key of everything built from it
        (``without``: leave out the keys starting with these prefixes, e.g. ``"limits."``)."""
        vals = {k: v for k, v in self.values.items() if not k.startswith(without)}
        canon = json.dumps(jsonable(vals), sort_keys=True)
        return hashlib.sha256(canon.encode()).hexdigest()

    def robot_digest(self) -> str:
        """SHA-256 of the robot's values without the reduced model's (K and how it models the
        beams: what the MJCF robot and the identification of K depend on)."""
        vals = {k: v for k, v in self.values.items() if not k.startswith("reduced.")}
        canon = json.dumps(jsonable(vals), sort_keys=True)
        return hashlib.sha256(canon.encode()).hexdigest()


def _flatten_file(data: Mapping[str, Any], where: str) -> tuple[dict[str, Any], dict[str, str]]:
    """Walk the TOML tables, collecting ``{value, unit, source}`` leaves under dotted keys."""
    values: dict[str, Any] = {}
    units: dict[str, str] = {}

    def walk(node: Mapping[str, Any], prefix: str) -> None:
        for k, v in node.items():
            key = f"{prefix}{k}"
            if not isinstance(v, Mapping):
                if prefix.startswith("meta."):
                    continue
                raise ParameterError(
                    f"{where}: key '{key}' = {v!r} must be a table {{value, unit, source}}"
                )
            if "value" in v or "unit" in v:
                for part in ("value", "unit", "source"):
                    if part not in v:
                        raise ParameterError(f"{where}: key '{key}' has no '{part}'")
                values[key] = v["value"]
                units[key] = v["unit"]
            else:
                walk(v, key + ".")

    walk(data, "")
    return values, units


def _shown(value: Any, limit: int = 60) -> str:
    """``value``'s repr, cut to ``limit`` characters: an error names the value, not megabytes
    of it."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}... ({len(text)} characters)"


def _check_value(key: str, value: Any, spec: _Spec) -> Any:
    if spec.check == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"parameter '{key}' = {_shown(value)} must be true or false")
        return value
    flat = value if isinstance(value, list | tuple) else [value]
    if any(isinstance(x, bool | str) for x in flat):  # true would read as 1.0, "1" as 1.0
        raise ParameterError(
            f"parameter '{key}' = {_shown(value)} is not a number or list of numbers"
        )
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(
            f"parameter '{key}' = {_shown(value)} is not a number or list of numbers (in "
            "float range)"
        ) from None
    if arr.shape != spec.shape:
        want = "a scalar" if spec.shape == () else f"a list of {spec.shape[0]} numbers"
        raise ParameterError(f"parameter '{key}' = {_shown(value)} must be {want}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"parameter '{key}' = {_shown(value)} must be finite")
    if spec.check == "pos" and np.any(arr <= 0):
        raise ParameterError(f"parameter '{key}' = {_shown(value)} must be > 0")
    if spec.check == "nonneg" and np.any(arr < 0):
        raise ParameterError(f"parameter '{key}' = {_shown(value)} must be >= 0")
    return float(arr) if spec.shape == () else arr


def _stiffness_matrix(diag: FloatArray, coupling: FloatArray) -> FloatArray:
    """K of eq. (14) from its diagonal and the couplings (K12, K13, K23); must be SPD."""
    K = np.diag(diag)
    K[0, 1] = K[1, 0] = coupling[0]
    K[0, 2] = K[2, 0] = coupling[1]
    K[1, 2] = K[2, 1] = coupling[2]
    if np.linalg.eigvalsh(K).min() <= 0:
        raise ParameterError(
            f"parameters 'reduced.stiffness' = {diag.tolist()} and 'reduced.stiffness_coupling' "
            f"= {coupling.tolist()} give a stiffness matrix that is not positive definite"
        )
    return _frozen(K)


def _build(values: Mapping[str, Any], name: str, stiffness_source: str) -> RobotParams:
    v = {k: _check_value(k, values[k], SCHEMA[k]) for k in SCHEMA}
    tube = Tube(
        outer_width=v["tube.outer_width"],
        wall_thickness=v["tube.wall_thickness"],
        youngs_modulus=v["tube.youngs_modulus"],
        shear_modulus=v["tube.shear_modulus"],
        density=v["tube.density"],
        sigma_bS=v["tube.sigma_bS"],
        safety_factor=v["tube.safety_factor"],
        damping_time=v["tube.damping_time"],
    )
    if tube.wall_thickness >= 0.5 * tube.outer_width:
        raise ParameterError(
            f"parameter 'tube.wall_thickness' = {tube.wall_thickness} must be less than half of "
            f"'tube.outer_width' = {tube.outer_width}"
        )
    if v["payload.mass"] > v["payload.max_mass"]:
        raise ParameterError(
            f"parameter 'payload.mass' = {v['payload.mass']} exceeds 'payload.max_mass' = "
            f"{v['payload.max_mass']}"
        )

    def body(b: str) -> RigidBody:
        return RigidBody(
            mass=v[f"bodies.{b}.mass"],
            com=_frozen(v[f"bodies.{b}.com"]),
            inertia=_frozen(v[f"bodies.{b}.inertia"]),
        )

    gear_ratio = _frozen(v["drives.gear_ratio"])
    return RobotParams(
        name=name,
        gravity=v["environment.gravity"],
        shoulder=_frozen(v["geometry.shoulder"]),
        link_lengths=_frozen(v["geometry.link_lengths"]),
        tube=tube,
        bodies=Bodies(body("shoulder_housing"), body("elbow_housing"), body("tip")),
        payload_mass=v["payload.mass"],
        payload_max_mass=v["payload.max_mass"],
        payload_com_offset=v["payload.com_offset"],
        drives=Drives(
            gear_ratio=gear_ratio,
            rotor_inertia_motor=_frozen(v["drives.rotor_inertia_motor"]),
            gear_stiffness=_frozen(v["drives.gear_stiffness"]),
            gear_damping=_frozen(v["drives.gear_damping"]),
            friction_viscous=_frozen(v["drives.friction_viscous"]),
            friction_coulomb=_frozen(v["drives.friction_coulomb"]),
        ),
        sensors=Sensors(
            imu_elbow_offset=_frozen(v["sensors.imu_elbow_offset"]),
            imu_tcp_offset=_frozen(v["sensors.imu_tcp_offset"]),
            control_cycle=v["sensors.control_cycle"],
            sensor_delay=v["sensors.sensor_delay"],
        ),
        limits=Limits(
            Q_M_motor=_frozen(v["limits.Q_M_motor"]),
            Q_A=_frozen(v["limits.Q_A"]),
            dQ_A=_frozen(v["limits.dQ_A"]),
            dq_M=_frozen(v["limits.dq_M"]),
            d3q_A=_frozen(v["limits.d3q_A"]),
            gear_ratio=gear_ratio,
        ),
        path=PathSpec(
            start=_frozen(v["path.start"]),
            end=_frozen(v["path.end"]),
            elbow_up=bool(v["path.elbow_up"]),
        ),
        stiffness=_stiffness_matrix(v["reduced.stiffness"], v["reduced.stiffness_coupling"]),
        stiffness_source=stiffness_source,
        beam_compliance=bool(v["reduced.beam_compliance"]),
        values={k: jsonable(values[k]) for k in SCHEMA},
    )


def _read_toml(path: Path) -> dict[str, Any]:
    return read_toml(path, "parameter file", ParameterError)


def load_params(
    path: str | Path | None = None,
    *,
    overrides: Mapping[str, Any] | None = None,
    reduced_path: str | Path | None = "auto",
) -> RobotParams:
    """Load, validate and return the robot parameters.

    Args:
        path: parameter file (default ``models/elrob.toml``).
        overrides: dotted key -> value, applied after the file (see :data:`SCHEMA` for the keys).
        reduced_path: identified reduced-model stiffness (``flexsim identify`` output). ``"auto"``
            uses ``reduced.toml`` beside the parameter file when it exists; ``None`` ignores it.

    Raises:
        ParameterError: naming the key and the bad value (missing key, wrong unit, wrong shape,
            a negative mass, unknown override key, malformed TOML).
    """
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    data = _read_toml(path)
    values, units = _flatten_file(data, str(path))
    for key, spec in SCHEMA.items():
        if key not in values:
            raise ParameterError(f"{path}: missing key '{key}' (unit {spec.unit})")
        if units[key] != spec.unit:
            raise ParameterError(
                f"{path}: key '{key}' has unit '{units[key]}', expected '{spec.unit}'"
            )
    unknown = sorted(set(values) - set(SCHEMA))
    if unknown:
        raise ParameterError(f"{path}: unknown key(s) {unknown}")
    name = str(data.get("meta", {}).get("name", path.stem))
    stiffness_source = "parameter file"
    auto = reduced_path == "auto"
    if auto:
        reduced_path = _identified_file(path, _build(values, name, stiffness_source))
    if reduced_path is not None:
        rdata = _read_toml(Path(reduced_path))
        rvals, runits = _flatten_file(rdata, str(reduced_path))
        for key in REDUCED_KEYS:
            if key not in rvals:
                raise ParameterError(f"{reduced_path}: missing key '{key}'")
            if runits[key] != SCHEMA[key].unit:
                raise ParameterError(
                    f"{reduced_path}: key '{key}' has unit '{runits[key]}', "
                    f"expected '{SCHEMA[key].unit}'"
                )
            values[key] = rvals[key]
        stiffness_source = f"identified ({Path(reduced_path).name})"
        if Path(reduced_path).parent != path.parent:
            stiffness_source = f"identified ({reduced_path}, the same robot)"
    params = _build(values, name, stiffness_source)
    return with_overrides(params, overrides) if overrides else params


class StiffnessEstimateWarning(UserWarning):
    """The reduced model uses the parameter file's rough stiffness, not an identified K."""


def _recorded_digest(reduced: Path) -> str | None:
    """The robot digest ``flexsim identify`` recorded in a ``reduced.toml`` (``[meta]``)."""
    try:
        meta = _read_toml(reduced).get("meta", {})
    except ParameterError:
        return None
    d = meta.get("robot_digest") if isinstance(meta, Mapping) else None
    return str(d) if d else None


def _identified_file(path: Path, params: RobotParams) -> Path | None:
    """The ``reduced.toml`` for the parameter file ``path``: the one beside it, else the
    package's when it was identified for the same robot (a copied file); warns
    (:class:`StiffnessEstimateWarning`) with the fix when there is none or it is stale."""
    import warnings

    digest = params.robot_digest()
    beside = path.parent / "reduced.toml"
    fix = f"run `flexsim --params {path} identify` (writes {beside})"
    if beside.exists():
        recorded = _recorded_digest(beside)
        if recorded is not None and recorded != digest:
            warnings.warn(
                f"{beside} was identified for another robot (digest {recorded[:12]}, "
                f"this one {digest[:12]}): its K may not fit; {fix}",
                StiffnessEstimateWarning,
                stacklevel=3,
            )
        return beside
    packaged = models_dir() / "reduced.toml"
    if packaged.exists() and _recorded_digest(packaged) == digest:
        return packaged
    warnings.warn(
        f"no identified stiffness for {path} (no reduced.toml beside it, and the "
        f"package's is for another robot): the reduced model uses the file's rough "
        f"reduced.stiffness estimate, so planner and controller differ from the MJCF "
        f"robot; {fix}",
        StiffnessEstimateWarning,
        stacklevel=3,
    )
    return None


def with_overrides(params: RobotParams, overrides: Mapping[str, Any]) -> RobotParams:
    """A copy of ``params`` with dotted-key overrides applied and validated again.

    Raises:
        ParameterError: for an unknown key (listing the valid ones) or an invalid value.
    """
    values = dict(params.values)
    for key, value in overrides.items():
        if key not in SCHEMA:
            raise ParameterError(
                f"unknown parameter override '{key}'; valid keys: {', '.join(sorted(SCHEMA))}"
            )
        values[key] = jsonable(value)
    source = params.stiffness_source
    if any(k in overrides for k in REDUCED_KEYS):
        source = "override"
    return _build(values, params.name, source)


def format_value(v: Any) -> str:
    """A parameter value for a table: numbers to 6 significant digits, vectors in brackets."""
    if isinstance(v, np.ndarray | list | tuple):
        return "[" + ", ".join(format_value(float(x)) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def parameter_table(params: RobotParams) -> list[tuple[str, Any, str]]:
    """(name, value, unit) rows: every file parameter followed by the derived values; a value
    is a number, a bool, a string or a list of numbers (:func:`format_value` prints one)."""
    rows: list[tuple[str, Any, str]] = [
        (k, jsonable(_check_value(k, params.values[k], s)), s.unit) for k, s in SCHEMA.items()
    ]
    t = params.tube
    rows += [
        ("derived.tube.area", t.area, "m^2"),
        ("derived.tube.second_moment", t.second_moment, "m^4"),
        ("derived.tube.section_modulus", t.section_modulus, "m^3"),
        ("derived.tube.torsion_constant", t.torsion_constant, "m^4"),
        ("derived.tube.mass_per_length", t.mass_per_length, "kg/m"),
        ("derived.tube.sigma_max", t.sigma_max, "Pa"),
        ("derived.tube.moment_at_sigma_max", t.sigma_max * t.section_modulus, "N*m"),
        ("derived.link_masses", params.link_masses, "kg"),
        ("derived.rotor_inertia (link side)", params.drives.rotor_inertia, "kg*m^2"),
        ("derived.limits.Q_M (link side)", params.limits.Q_M, "N*m"),
        ("derived.path.length", params.path.length, "m"),
        ("reduced.stiffness source", params.stiffness_source, ""),
    ]
    return [(n, jsonable(v), u) for n, v, u in rows]

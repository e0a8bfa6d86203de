"""The Trajectory type: a desired flat output q_A,d(t) and all that eqs. (15)-(18) derive from it.

Format (``.npz``, docs/design.md): ``t`` (n,); ``q_A``, ``dq_A``, ``ddq_A``, ``d3q_A``, ``d4q_A``,
``q_M``, ``dq_M``, ``ddq_M``, ``Q_M`` (link side), ``Q_A``, ``dQ_A`` (n, 3); optional ``sigma``
(n, 4: sigma and its derivatives 1..3), ``tcp`` (n, 3); ``meta`` a JSON string with
``units``. A planned trajectory also keeps the planner's chain
(:class:`flexsim.motion.chain.PlanChain`): ``t_grid`` (N + 1,) knot times, ``chain_nodes`` (N + 1,
4, d) the chain's state at the knots, ``chain_u`` (N, d) its piecewise-constant fourth derivative,
``chain_variable`` (``q_A`` or ``sigma``) and for sigma ``chain_line`` (2, 3), so it is evaluated
exactly at any time.

Producers implement :class:`FlatOutputSource` (exact evaluation of z = q_A and its derivatives
at any time), so :func:`sample_trajectory` samples them exactly at any rate.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.atomic import atomic_save_npz
from flexsim.infra.errors import InputError
from flexsim.infra.files import read_npz
from flexsim.model.reduced import ReducedModel
from flexsim.motion.chain import ChainSpline, PlanChain

if TYPE_CHECKING:
    from flexsim.model.kinematics import Kinematics

__all__ = [
    "MAX_SAMPLES",
    "REQUIRED_FIELDS",
    "TRAJECTORY_UNITS",
    "FlatOutputSource",
    "Trajectory",
    "TrajectoryCheck",
    "TrajectoryFileError",
    "check_samples",
    "check_trajectory",
    "sample_trajectory",
    "trajectory_from_samples",
]

FloatArray = NDArray[np.float64]

#: per-sample (n, 3) fields every trajectory has
REQUIRED_FIELDS = (
    "q_A",
    "dq_A",
    "ddq_A",
    "d3q_A",
    "d4q_A",
    "q_M",
    "dq_M",
    "ddq_M",
    "Q_M",
    "Q_A",
    "dQ_A",
)
OPTIONAL_FIELDS = {"sigma": 4, "tcp": 3}
#: the unit of every array of a trajectory file (``meta["units"]``)
TRAJECTORY_UNITS = {
    "t": "s",
    "q_A": "rad",
    "dq_A": "rad/s",
    "ddq_A": "rad/s^2",
    "d3q_A": "rad/s^3",
    "d4q_A": "rad/s^4",
    "q_M": "rad (link side)",
    "dq_M": "rad/s (link side)",
    "ddq_M": "rad/s^2 (link side)",
    "Q_M": "N*m (link side; motor side = Q_M / gear ratio)",
    "Q_A": "N*m",
    "dQ_A": "N*m/s",
    "sigma": "1, 1/s, 1/s^2, 1/s^3",
    "tcp": "m",
    "t_grid": "s",
    "chain_nodes": "q_A: rad, rad/s, rad/s^2, rad/s^3; sigma: 1, 1/s, 1/s^2, 1/s^3",
    "chain_u": "q_A: rad/s^4; sigma: 1/s^4",
    "chain_line": "m",
}
_CHAIN_KEYS = ("t_grid", "chain_nodes", "chain_u", "chain_variable")


class TrajectoryFileError(InputError):
    """A trajectory file that is missing keys or has arrays of the wrong shape."""


class FlatOutputSource(Protocol):
    """Anything that evaluates the desired flat output exactly."""

    @property
    def duration(self) -> float: ...

    def flat_output(self, t: FloatArray) -> FloatArray:
        """z = q_A and its time derivatives 1..4 at times t (n,): shape (5, n, 3)."""
        ...

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable description for ``meta``."""
        ...


@dataclass(frozen=True)
class Trajectory:
    """Sampled desired trajectory (link side; ``Q_M`` link side, ``Q_M / i`` on the motor)."""

    t: FloatArray
    q_A: FloatArray
    dq_A: FloatArray
    ddq_A: FloatArray
    d3q_A: FloatArray
    d4q_A: FloatArray
    q_M: FloatArray
    dq_M: FloatArray
    ddq_M: FloatArray
    Q_M: FloatArray
    Q_A: FloatArray
    dQ_A: FloatArray
    sigma: FloatArray | None = None
    tcp: FloatArray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    #: the planner's chain, exact between the samples (planned trajectories only)
    chain: PlanChain | None = None

    def __post_init__(self) -> None:
        arrays = {k: getattr(self, k) for k in ("t", *REQUIRED_FIELDS, *OPTIONAL_FIELDS)}
        _validate(arrays, "Trajectory")
        c = self.chain
        if c is not None and not (
            abs(c.t0 - self.t[0]) < 1e-9 and abs(c.t0 + c.spline.T - self.t[-1]) < 1e-9
        ):
            raise TrajectoryFileError(
                f"Trajectory: the chain covers [{c.t0:g}, {c.t0 + c.spline.T:g}] s, the samples "
                f"[{self.t[0]:g}, {self.t[-1]:g}] s"
            )

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def z(self) -> FloatArray:
        """Flat output and its derivatives, (5, n, 3)."""
        return np.stack([self.q_A, self.dq_A, self.ddq_A, self.d3q_A, self.d4q_A])

    def flat_output_at(
        self,
        t: ArrayLike,
        *,
        kinematics: Kinematics | None = None,
        side: str = "right",
        rest_tol: float = 1e-6,
    ) -> FloatArray:
        """z = q_A,d and its derivatives 1..4 at times t (n,), shape (5, n, 3).

        Samples are used as they are where t hits the sample times (the usual case: both on the
        400 us cycle). Between samples a planned trajectory evaluates its chain exactly
        (:class:`flexsim.motion.chain.PlanChain`; a PCTOM chain needs ``kinematics``), including the
        jump of the fourth derivative at each knot (``side``: which side of a knot); any other
        is interpolated from each derivative and the higher ones at both ends of its interval
        (:func:`hermite_ladder`: the value by the degree-9 Hermite polynomial, the snap
        linearly), which smooths a jump over one sample interval. Before the start and after
        the end the trajectory holds its end points at rest.

        Raises:
            ValueError: if the trajectory does not start and end at rest (|dq_A|, |ddq_A| >
                ``rest_tol``), since holding its ends would then jump.
        """
        for name, arr in (("dq_A", self.dq_A), ("ddq_A", self.ddq_A)):
            for where, row in (("start", arr[0]), ("end", arr[-1])):
                if np.max(np.abs(row)) > rest_tol:
                    raise InputError(
                        f"trajectory must be at rest at its {where}: {name} = "
                        f"{row.tolist()} (tolerance {rest_tol:g})"
                    )
        tq = np.asarray(t, dtype=float)
        zs = self.z
        out = np.empty((5, len(tq), 3))
        before, after = tq <= self.t[0], tq >= self.t[-1]
        inside = ~(before | after)
        out[:, before] = 0.0
        out[0, before] = zs[0, 0]
        out[:, after] = 0.0
        out[0, after] = zs[0, -1]
        ti = tq[inside]
        idx = np.clip(np.searchsorted(self.t, ti), 0, len(self.t) - 1)
        near = np.where(np.abs(self.t[idx] - ti) < 1e-9, idx, -1)
        prev = np.clip(idx - 1, 0, len(self.t) - 1)
        near = np.where((near < 0) & (np.abs(self.t[prev] - ti) < 1e-9), prev, near)
        hit = near >= 0
        sub = np.empty((5, len(ti), 3))
        sub[:, hit] = zs[:, near[hit]]
        if not np.all(hit):
            exact = self.chain is not None and (
                self.chain.variable == "q_A" or kinematics is not None
            )
            if exact:
                assert self.chain is not None
                sub[:, ~hit] = self.chain.flat_output(ti[~hit], kinematics, side=side)
            else:
                sub[:, ~hit] = hermite_ladder(self.t, zs, ti[~hit])
        out[:, inside] = sub
        return out

    def check_chain(self, kinematics: Kinematics | None = None, *, tol: float = 1e-8) -> None:
        """Raise :class:`TrajectoryFileError` when the chain does not give the stored samples
        (a file edited by hand, or a PCTOM chain read with another robot's ``kinematics``)."""
        c = self.chain
        if c is None or (c.variable == "sigma" and kinematics is None):
            return
        idx = np.unique(np.linspace(0, len(self.t) - 1, 7).astype(int))
        z = c.flat_output(self.t[idx], kinematics)
        err = float(np.max(np.abs(z[:3] - self.z[:3, idx])))
        if err > tol:
            hint = (
                "; is it planned for another robot's kinematics?" if c.variable == "sigma" else ""
            )
            raise TrajectoryFileError(
                f"the trajectory's chain does not match its samples (q_A and two derivatives "
                f"differ by up to {err:.3g}, tolerance {tol:g}){hint}"
            )

    def arrays(self) -> dict[str, FloatArray]:
        """The sampled fields (the keyword arguments of a copy, without ``meta`` and ``chain``)."""
        out = {k: getattr(self, k) for k in ("t", *REQUIRED_FIELDS)}
        for k in OPTIONAL_FIELDS:
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        return out

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write ``.npz`` atomically (temp file, then rename)."""
        arrays: dict[str, Any] = {**self.arrays()}
        c = self.chain
        if c is not None:
            arrays.update(
                t_grid=c.t_grid,
                chain_nodes=c.spline.nodes,
                chain_u=c.spline.u,
                chain_variable=np.array(c.variable),
            )
            if c.line is not None:
                arrays["chain_line"] = c.line
        meta = {
            **self.meta,
            "units": {k: TRAJECTORY_UNITS[k] for k in arrays if k in TRAJECTORY_UNITS},
        }
        return atomic_save_npz(path, {**arrays, "meta": np.array(json.dumps(meta))})

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Trajectory:
        """Read a trajectory file; :class:`TrajectoryFileError` names a missing key or bad shape."""
        p = Path(path)
        files = read_npz(p, "trajectory", TrajectoryFileError, max_rows=MAX_SAMPLES)
        missing = [k for k in ("t", *REQUIRED_FIELDS) if k not in files]
        if missing:
            raise TrajectoryFileError(f"{p}: missing key(s) {missing}")
        meta: dict[str, Any] = {}
        if "meta" in files:
            try:
                meta = json.loads(str(files["meta"]))
            except json.JSONDecodeError as e:
                raise TrajectoryFileError(f"{p}: 'meta' is not valid JSON: {e}") from None
            if not isinstance(meta, dict):
                raise TrajectoryFileError(f"{p}: 'meta' must be a JSON object")
        meta.pop("units", None)  # the file format's (TRAJECTORY_UNITS), written by save()
        kwargs: dict[str, Any] = {k: files[k] for k in ("t", *REQUIRED_FIELDS)}
        kwargs.update({k: files.get(k) for k in OPTIONAL_FIELDS})
        try:
            traj = cls(**kwargs, meta=meta, chain=_chain_of(files))
            traj.check_chain()
            return traj
        except (TrajectoryFileError, ValueError) as e:
            raise TrajectoryFileError(f"{p}: {e}") from None


def _chain_of(files: dict[str, Any]) -> PlanChain | None:
    """The chain of a trajectory file (None for a file without one)."""
    present = [k for k in _CHAIN_KEYS if k in files]
    if not present:
        return None
    if len(present) < len(_CHAIN_KEYS):
        missing = sorted(set(_CHAIN_KEYS) - set(present))
        raise TrajectoryFileError(f"chain keys {missing} missing (a chain needs {_CHAIN_KEYS})")
    grid, nodes, u = files["t_grid"], files["chain_nodes"], files["chain_u"]
    N = len(u)
    if np.ndim(grid) != 1 or len(grid) != N + 1 or np.ndim(nodes) != 3 or np.ndim(u) != 2:
        raise TrajectoryFileError(
            f"chain: t_grid (N + 1,), chain_nodes (N + 1, 4, d), chain_u (N, d) expected, got "
            f"{np.shape(grid)}, {np.shape(nodes)}, {np.shape(u)}"
        )
    h = np.diff(grid)
    if not np.all(h > 0) or np.ptp(h) > 1e-9 * max(float(h.mean()), 1e-12):
        raise TrajectoryFileError("chain: t_grid must be N + 1 equally spaced, increasing times")
    spline = ChainSpline(float(grid[-1] - grid[0]), np.asarray(nodes, float), np.asarray(u, float))
    line = files.get("chain_line")
    return PlanChain(spline, str(files["chain_variable"]), line, float(grid[0]))


#: the most samples a trajectory may have: 1e6 (about 400 MB of fields; 400 s at 400 us)
MAX_SAMPLES = 1_000_000


def check_samples(n: int, what: str) -> None:
    """Refuse a trajectory of more than :data:`MAX_SAMPLES` samples before allocating it."""
    if n > MAX_SAMPLES:
        raise InputError(
            f"{what} is {n:.3g} samples, more than the {MAX_SAMPLES:.0e} a "
            "trajectory may have; shorten it or sample it more coarsely"
        )


def _validate(arrays: dict[str, Any], where: str) -> None:
    t = arrays["t"]
    if t is None or np.ndim(t) != 1 or len(t) < 2:
        raise TrajectoryFileError(
            f"{where}: 't' must have shape (n,) with n >= 2, got {np.shape(t)}"
        )
    n = len(t)
    if not np.all(np.diff(t) > 0):
        raise TrajectoryFileError(f"{where}: 't' must be strictly increasing")
    for k in REQUIRED_FIELDS:
        if np.shape(arrays[k]) != (n, 3):
            raise TrajectoryFileError(
                f"{where}: '{k}' must have shape ({n}, 3), got {np.shape(arrays[k])}"
            )
    for k, width in OPTIONAL_FIELDS.items():
        if arrays[k] is not None and np.shape(arrays[k]) != (n, width):
            raise TrajectoryFileError(
                f"{where}: '{k}' must have shape ({n}, {width}), got {np.shape(arrays[k])}"
            )
    for k, v in arrays.items():
        if v is not None and not np.all(np.isfinite(v)):
            raise TrajectoryFileError(f"{where}: '{k}' contains NaN or inf")


@functools.cache
def _hermite_matrix(m: int) -> FloatArray:
    """(2m, 2m) map from scaled end data (h^i y^(i), i < m, at tau = 0, then at tau = 1) to the
    monomial coefficients in tau of the degree-(2m - 1) Hermite polynomial."""
    A = np.zeros((2 * m, 2 * m))
    for i in range(m):
        A[i, i] = math.factorial(i)  # d^i tau^p / dtau^i at tau = 0: only p = i survives
        for p in range(i, 2 * m):
            A[m + i, p] = math.factorial(p) / math.factorial(p - i)  # at tau = 1
    return np.asarray(np.linalg.inv(A))


def hermite_ladder(t: FloatArray, z: FloatArray, tq: FloatArray) -> FloatArray:
    """Interpolate samples ``z`` (5, n, d) (value and derivatives 1..4 at the times ``t``) at
    ``tq`` (m,) inside [t_0, t_n-1]; returns (5, m, d).

    Derivative j is the Hermite polynomial of degree 9 - 2j through derivatives j..4 at both
    ends of its interval: the value is the degree-9 Hermite interpolant, the fourth derivative
    is linear. Differentiating the degree-9 interpolant instead (``BPoly.from_derivatives``
    with ``nu = 4``) divides the values' rounding error by h^4: at h = 0.4 ms that cost 4.5 %
    of the snap on the fig.-6 line (130 of 2,890 rad/s^4), against 1e-4 % here. Exact where
    z is a polynomial of degree <= 5 (every derivative), and the value where it is <= 9.
    """
    k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 2)
    h = (t[k + 1] - t[k])[:, None]
    tau = (tq - t[k])[:, None] / h
    out = np.empty((5, len(tq), z.shape[2]))
    for j in range(5):
        m = 5 - j
        hp = h ** np.arange(m)[:, None, None]  # (m, q, 1)
        ends = np.concatenate([z[j : j + m, k] * hp, z[j : j + m, k + 1] * hp])  # (2m, q, d)
        coef = np.einsum("pr,rqd->pqd", _hermite_matrix(m), ends)
        out[j] = np.einsum("qp,pqd->qd", tau ** np.arange(2 * m), coef)
    return out


def trajectory_from_samples(
    model: ReducedModel, t: ArrayLike, z: ArrayLike, meta: dict[str, Any] | None = None
) -> Trajectory:
    """A trajectory from samples of the flat output z (5, n, 3) at times t (n,), every other
    field from the flatness maps (15)-(16) (for producers that are not exact sources, e.g. a
    second- or third-order baseline whose higher derivatives are differences of samples)."""
    tt = np.asarray(t, dtype=float)
    za = np.asarray(z, dtype=float)
    if za.shape != (5, len(tt), 3):
        raise InputError(f"z must have shape (5, {len(tt)}, 3) for {len(tt)} times, got {za.shape}")
    return _from_flat_output(model, tt, za, {}, meta)


def _from_flat_output(
    model: ReducedModel,
    t: FloatArray,
    z: FloatArray,
    head: dict[str, Any],
    meta: dict[str, Any] | None,
    sigma: FloatArray | None = None,
) -> Trajectory:
    """The trajectory of the flat output z (5, n, 3) at times t: every other field from the
    flatness maps (15)-(16); its meta ``head``, the model's digest, K and the sample period,
    then ``meta``."""
    f = model.flat_outputs(z)
    _, tcp = model.kinematics.fk(z[0])
    info = {
        **head,
        "params_digest": model.params.digest(),
        "K": model.K.tolist(),
        "dt": float(t[1] - t[0]) if len(t) > 1 else 0.0,
        **(meta or {}),
    }
    return Trajectory(
        t=t,
        q_A=z[0],
        dq_A=z[1],
        ddq_A=z[2],
        d3q_A=z[3],
        d4q_A=z[4],
        q_M=f["q_M"],
        dq_M=f["dq_M"],
        ddq_M=f["ddq_M"],
        Q_M=f["Q_M"],
        Q_A=f["Q_A"],
        dQ_A=f["dQ_A"],
        sigma=sigma,
        tcp=tcp,
        meta=info,
    )


def sample_trajectory(
    model: ReducedModel,
    source: FlatOutputSource,
    *,
    dt: float | None = None,
    t: ArrayLike | None = None,
    sigma: FloatArray | None = None,
    meta: dict[str, Any] | None = None,
) -> Trajectory:
    """Sample ``source`` exactly and fill every field from the flatness maps (15)-(16).

    Args:
        dt: sample period (default: the control cycle, 400 us); the last sample is at the end.
        t: explicit sample times instead of ``dt``.
        sigma: (n, 4) path coordinate samples to store (path-constrained producers).
    """
    if t is None:
        step = model.params.sensors.control_cycle if dt is None else float(dt)
        if not (math.isfinite(step) and step > 0):
            raise InputError(f"dt must be a finite time > 0 s, got {dt}")
        if not math.isfinite(source.duration):
            raise InputError(f"the duration must be finite, got {source.duration}")
        n = int(np.ceil(source.duration / step - 1e-9)) + 1
        check_samples(n, f"{source.duration:g} s every {step:g} s")
        times = np.minimum(np.arange(n) * step, source.duration)
    else:
        times = np.asarray(t, dtype=float)
    z = source.flat_output(times)
    return _from_flat_output(model, times, z, source.describe(), meta, sigma)


@dataclass(frozen=True)
class TrajectoryCheck:
    """What :func:`check_trajectory` found: ``errors`` make a run meaningless, ``warnings`` say
    what the run will show (another robot's plan, saturated motors)."""

    errors: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


#: the largest relative misfit between a derivative and the difference quotient of the one
#: below it (a consistent file is at 1e-4 or better; a hand-edited one is off by tens of %)
CONSISTENCY_TOL = 0.05


def check_trajectory(traj: Trajectory, model: ReducedModel) -> TrajectoryCheck:
    """Check a trajectory against the robot it is to run on (``model``): its derivatives fit
    one another (an error), it was planned for this robot's parameters and kinematics, and it
    keeps the motors' speed and torque bounds (warnings)."""
    errors, warnings = [], []
    names = ("q_A", "dq_A", "ddq_A", "d3q_A", "d4q_A")
    z = traj.z
    for k in range(3):  # the snap is piecewise constant in a plan: its jumps are no misfit
        upper = z[k + 1]
        peak = float(np.max(np.abs(upper)))
        if peak < 1e-9 or len(traj.t) < 3:
            continue
        quotient = np.gradient(z[k], traj.t, axis=0)
        misfit = float(np.max(np.abs(quotient - upper)[1:-1])) / peak
        if misfit > CONSISTENCY_TOL:
            errors.append(
                f"'{names[k + 1]}' is not the time derivative of '{names[k]}' (they "
                f"differ by {100 * misfit:.0f} % of its peak; tolerance "
                f"{100 * CONSISTENCY_TOL:.0f} %)"
            )
    digest = traj.meta.get("params_digest")
    if digest is not None and digest != model.params.digest():
        warnings.append(
            "it was planned for other robot parameters (params_digest "
            f"{str(digest)[:12]}, this robot {model.params.digest()[:12]}): the "
            "controller's model and the plan differ"
        )
    if traj.tcp is not None:
        _, tcp = model.kinematics.fk(traj.q_A)
        off = float(np.max(np.linalg.norm(tcp - traj.tcp, axis=1)))
        if off > 1e-3:
            warnings.append(
                f"its TCP path is {1e3 * off:.1f} mm off this robot's forward kinematics of its "
                "q_A: it was planned for other link lengths"
            )
    lim = model.params.limits
    gear = model.params.drives.gear_ratio
    checks = (
        ("|dq_M|", np.abs(traj.dq_M), lim.dq_M),
        ("|Q_M| (motor side)", np.abs(traj.Q_M) / gear, lim.Q_M_motor),
    )
    for name, value, bound in checks:
        ratio = float(np.max(value / bound))
        if ratio > 1.01:
            worse = "; the motors saturate and the run will not follow it" if ratio > 3 else ""
            warnings.append(f"{name} reaches {ratio:.2f} x its bound{worse}")
    return TrajectoryCheck(tuple(errors), tuple(warnings))

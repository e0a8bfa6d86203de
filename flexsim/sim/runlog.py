"""The RunLog: what one closed-loop run recorded, at every control cycle.

Format (``.npz``, docs/design.md): ``t`` (n,) with t = 0 at the start of the trajectory (negative in
the settle phase, > duration in the hold phase); ``q_M``, ``dq_M``, ``q_A``, ``tcp``, ``a1``,
``a2`` (accelerometers, sensor frames, as sampled), ``gyro1``, ``gyro2``, ``Q_A_true``,
``Q_A_est``, ``dQ_A_est``, ``u_motor`` (drive command, motor side, after the torque limit)
(n, 3); ``bending_moment`` (n, nodes) in-plane and ``bending_moment_out`` (n, nodes)
out-of-plane hinge spring moments of the beams, root to tip, beam 1 then beam 2 (empty for the
reduced model); ``sigma_b`` (n, 3) bending stress of eq. (34) [Pa]: axis 1 = beam 1 out of plane,
axis 2 = beam 1 in plane, axis 3 = beam 2 in plane, at the beams' first hinges (the reduced model:
Q_A / W); desired signals ``q_A_des``, ``tcp_des``, ``a1_des``, ``a2_des``, ``Q_A_des``,
``dQ_A_des`` (n, 3); optional ``qpos`` (n, nq) of the MJCF model (for replay); ``meta`` JSON.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.atomic import atomic_save_npz
from flexsim.infra.errors import InputError
from flexsim.infra.files import read_npz

__all__ = ["RUN_FIELDS", "RUN_UNITS", "RunLog", "RunLogFileError"]

FloatArray = NDArray[np.float64]

#: (n, 3) fields of every run log
RUN_FIELDS = (
    "q_M",
    "dq_M",
    "q_A",
    "tcp",
    "a1",
    "a2",
    "gyro1",
    "gyro2",
    "Q_A_true",
    "Q_A_est",
    "dQ_A_est",
    "u_motor",
    "sigma_b",
    "q_A_des",
    "tcp_des",
    "a1_des",
    "a2_des",
    "Q_A_des",
    "dQ_A_des",
)
_OTHER = ("bending_moment", "bending_moment_out")
#: the unit of every array of a run log (``meta["units"]``)
RUN_UNITS = {
    "t": "s",
    "q_M": "rad (link side)",
    "dq_M": "rad/s (link side)",
    "q_A": "rad",
    "tcp": "m",
    "a1": "m/s^2",
    "a2": "m/s^2",
    "gyro1": "rad/s",
    "gyro2": "rad/s",
    "Q_A_true": "N*m",
    "Q_A_est": "N*m",
    "dQ_A_est": "N*m/s",
    "u_motor": "N*m (motor side)",
    "sigma_b": "Pa",
    "q_A_des": "rad",
    "tcp_des": "m",
    "a1_des": "m/s^2",
    "a2_des": "m/s^2",
    "Q_A_des": "N*m",
    "dQ_A_des": "N*m/s",
    "bending_moment": "N*m",
    "bending_moment_out": "N*m",
    "qpos": "MuJoCo qpos (rad for hinges)",
}


class RunLogFileError(InputError):
    """A run-log file with missing keys or arrays of the wrong shape."""


@dataclass(frozen=True)
class RunLog:
    """One closed-loop run, every control cycle (the module doc lists the fields and their
    units, :data:`RUN_UNITS`): ``run["a2"]`` is a field, ``run.t`` the times (0 at the start
    of the motion), ``run.duration`` the motion's t_e, ``run.phase("settle" | "motion" |
    "hold")`` a mask of the cycles in that phase, ``run.meta`` how it was made (controller,
    plant, options, timings, an adaptive run's ``adaptation``).
    :func:`flexsim.sim.simulation.simulate` makes one; :meth:`save` and :meth:`load` keep it as
    ``.npz``."""

    t: FloatArray
    fields: dict[str, FloatArray]  # RUN_FIELDS -> (n, 3), bending moments (n, nodes)
    qpos: FloatArray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t)
        for k in RUN_FIELDS:
            if k not in self.fields:
                raise RunLogFileError(f"run log: missing field {k!r}")
            if np.shape(self.fields[k]) != (n, 3):
                raise RunLogFileError(
                    f"run log: {k!r} must have shape ({n}, 3), got {np.shape(self.fields[k])}"
                )
        for k in _OTHER:
            if k not in self.fields or np.ndim(self.fields[k]) != 2 or len(self.fields[k]) != n:
                raise RunLogFileError(f"run log: {k!r} must have shape ({n}, nodes)")

    def __getitem__(self, key: str) -> FloatArray:
        return self.fields[key]

    @property
    def duration(self) -> float:
        """Duration of the trajectory (the motion phase) [s]."""
        return float(self.meta["trajectory_duration_s"])

    def phase(self, name: str) -> NDArray[np.bool_]:
        """Mask of 'settle' (t < 0), 'motion' (0 <= t <= T) or 'hold' (t > T) samples."""
        T = self.duration
        masks = {
            "settle": self.t < 0,
            "motion": (self.t >= 0) & (self.t <= T + 1e-12),
            "hold": self.t > T + 1e-12,
        }
        if name not in masks:
            raise InputError(f"phase must be one of {sorted(masks)}, got {name!r}")
        return masks[name]

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write ``.npz`` atomically (temp file, then rename)."""
        arrays: dict[str, Any] = {"t": self.t, **self.fields}
        if self.qpos is not None:
            arrays["qpos"] = self.qpos
        units = {k: RUN_UNITS[k] for k in arrays if k in RUN_UNITS}
        arrays["meta"] = np.array(json.dumps({**self.meta, "units": units}))
        return atomic_save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> RunLog:
        p = Path(path)
        files = read_npz(p, "run-log", RunLogFileError)
        missing = [k for k in ("t", *RUN_FIELDS, *_OTHER) if k not in files]
        if missing:
            raise RunLogFileError(f"{p}: missing key(s) {missing}")
        try:
            meta = json.loads(str(files["meta"])) if "meta" in files else {}
        except json.JSONDecodeError as e:
            raise RunLogFileError(f"{p}: 'meta' is not valid JSON: {e}") from None
        if not isinstance(meta, dict):
            raise RunLogFileError(f"{p}: 'meta' must be a JSON object")
        meta.pop("units", None)  # the file format's (RUN_UNITS), written by save()
        fields = {k: files[k] for k in (*RUN_FIELDS, *_OTHER)}
        try:
            return cls(files["t"], fields, files.get("qpos"), meta)
        except RunLogFileError as e:
            raise RunLogFileError(f"{p}: {e}") from None

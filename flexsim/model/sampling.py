"""Parameter uncertainty: a spec of perturbed parameters and seeded Latin-hypercube samples.

A spec (TOML, default ``models/mismatch.toml``) lists each uncertain parameter as a table::

    [parameters.gear_stiffness]
    key = "drives.gear_stiffness"   # a key of flexsim.model.params.SCHEMA, or "sim.sensor_delay"
    mode = "scale"                  # "scale": nominal x factor; "value": replaces the nominal
    distribution = "uniform"        # "uniform" or "loguniform" on [low, high]
    low = 0.8
    high = 1.2

Samples are a Latin hypercube (:class:`scipy.stats.qmc.LatinHypercube`, seeded): the same spec,
number and seed give bit-identical samples on any machine. ``sim.sensor_delay`` is the real
robot's sensor delay, applied by the simulator (rounded to whole control cycles), not a
parameter of the models.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import qmc

from flexsim.infra.errors import InputError
from flexsim.infra.files import read_toml
from flexsim.model.params import SCHEMA, ParameterError, RobotParams, models_dir, with_overrides

__all__ = [
    "DEFAULT_SPEC_PATH",
    "SIM_KEYS",
    "Perturbation",
    "apply_sample",
    "latin_hypercube",
    "load_spec",
]

DEFAULT_SPEC_PATH = models_dir() / "mismatch.toml"
#: keys that act on the simulation rather than on the parameters
SIM_KEYS = ("sim.sensor_delay",)
_MODES = ("scale", "value")
_DISTRIBUTIONS = ("uniform", "loguniform")


@dataclass(frozen=True)
class Perturbation:
    """One uncertain parameter: ``name`` (column of the study table), the parameter ``key``,
    ``mode`` and the distribution on [low, high]."""

    name: str
    key: str
    mode: str
    distribution: str
    low: float
    high: float
    unit: str = ""

    def __post_init__(self) -> None:
        where = f"mismatch spec: parameter '{self.name}'"
        if self.key not in SCHEMA and self.key not in SIM_KEYS:
            raise ParameterError(
                f"{where}: unknown key '{self.key}' (valid: a flexsim.model.params key such as "
                f"'drives.gear_stiffness', or one of {', '.join(SIM_KEYS)})"
            )
        if self.mode not in _MODES:
            raise ParameterError(f"{where}: mode '{self.mode}' must be one of {_MODES}")
        if self.distribution not in _DISTRIBUTIONS:
            raise ParameterError(
                f"{where}: distribution '{self.distribution}' must be one of {_DISTRIBUTIONS}"
            )
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high):
            raise ParameterError(
                f"{where}: needs finite low <= high, got low = {self.low}, high = {self.high}"
            )
        if self.distribution == "loguniform" and self.low <= 0:
            raise ParameterError(f"{where}: loguniform needs low > 0, got {self.low}")

    def value(self, u: float) -> float:
        """The quantile of ``u`` in [0, 1)."""
        if self.distribution == "loguniform":
            return math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        return self.low + u * (self.high - self.low)


def load_spec(path: str | Path | None = None) -> tuple[Perturbation, ...]:
    """Read a spec file (default :data:`DEFAULT_SPEC_PATH`).

    Raises:
        ParameterError: a malformed file, a missing field, an unknown key or distribution."""
    p = Path(path) if path is not None else DEFAULT_SPEC_PATH
    data = read_toml(p, "mismatch spec", ParameterError)
    table = data.get("parameters")
    if not isinstance(table, Mapping) or not table:
        raise ParameterError(f"mismatch spec {p}: needs a [parameters.<name>] table per parameter")
    out = []
    for name, entry in table.items():
        where = f"mismatch spec {p}: parameter '{name}'"
        if not isinstance(entry, Mapping):
            raise ParameterError(
                f"{where} must be a table [parameters.{name}] with key, mode, "
                f"distribution, low, high; got {entry!r}"
            )
        missing = [k for k in ("key", "mode", "distribution", "low", "high") if k not in entry]
        if missing:
            raise ParameterError(f"{where} lacks {missing}")
        bounds = {}
        for k in ("low", "high"):
            v = entry[k]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ParameterError(f"{where}: '{k}' = {v!r} must be a number")
            bounds[k] = float(v)
        for k in ("key", "mode", "distribution", "unit"):
            if k in entry and not isinstance(entry[k], str):
                raise ParameterError(f"{where}: '{k}' = {entry[k]!r} must be a string")
        try:
            out.append(
                Perturbation(
                    name=name,
                    key=entry["key"],
                    mode=entry["mode"],
                    distribution=entry["distribution"],
                    low=bounds["low"],
                    high=bounds["high"],
                    unit=entry.get("unit", ""),
                )
            )
        except ParameterError as e:
            raise ParameterError(f"{p}: {e}") from None
    return tuple(out)


def latin_hypercube(spec: Sequence[Perturbation], n: int, seed: int) -> list[dict[str, float]]:
    """``n`` seeded Latin-hypercube samples: one dict name -> sampled value (factor for
    ``scale``) per sample."""
    if n < 1:
        raise InputError(f"the number of samples must be >= 1, got {n}")
    u = qmc.LatinHypercube(d=len(spec), seed=np.random.default_rng(seed)).random(n)
    return [{p.name: p.value(float(u[i, j])) for j, p in enumerate(spec)} for i in range(n)]


def apply_sample(
    params: RobotParams, spec: Sequence[Perturbation], sample: Mapping[str, float]
) -> tuple[RobotParams, dict[str, float]]:
    """The perturbed parameters and the simulation settings (``SIM_KEYS`` -> value)."""
    overrides: dict[str, Any] = {}
    sim: dict[str, float] = {}
    for p in spec:
        v = sample[p.name]
        if p.key in SIM_KEYS:
            nominal = params.sensors.sensor_delay
            sim[p.key] = nominal * v if p.mode == "scale" else v
            continue
        nominal_v = np.asarray(params.values[p.key], dtype=float)
        overrides[p.key] = nominal_v * v if p.mode == "scale" else np.full_like(nominal_v, v)
    return with_overrides(params, overrides), sim

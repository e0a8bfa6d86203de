"""Random motions in the arm's workspace: the sample a study judges a planning method on.

A motion is a straight TCP line from ``start`` to ``end`` (PCTOM follows the line, eq. 29;
PTPTOM goes between the link angles of its ends, eq. 31). :func:`sample_motions` draws them
from a seeded generator, so a seed names the same motions on any machine.

The region (:class:`Region`, :data:`REGION`) is the paper's, widened: the paper's line runs at
1.49-1.72 m from the vertical axis, at azimuths -19.7 ... 35.5 deg, heights -0.75 ... 0.75 m.
The distribution: start and end independently uniform in the volume of the cylindrical sector
(radius density proportional to the radius, azimuth and height uniform), a pair kept only if

* the line is at least ``min_length`` long,
* every point of it is at least ``reach_margin`` inside the arm's outer reach (l1 + l2) and its
  inner one (|l1 - l2|), and at least ``min_axis_distance`` from the vertical axis (where the
  IK of axis 1 is singular),

pairs drawn until ``n`` are kept (:data:`MAX_DRAWS` per motion at most).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.model.kinematics import Kinematics

__all__ = ["MAX_DRAWS", "REGION", "Motion", "Region", "sample_motions"]

FloatArray = NDArray[np.float64]

#: pairs drawn per motion before :func:`sample_motions` gives up (the region is too small)
MAX_DRAWS = 1000


@dataclass(frozen=True)
class Region:
    """A cylindrical sector about the vertical axis 1 (through the shoulder), with the rules a
    motion in it must keep (module doc). Lengths in m, angles in degrees."""

    radius: tuple[float, float] = (1.0, 1.75)  # horizontal distance from axis 1
    azimuth_deg: tuple[float, float] = (-30.0, 45.0)  # about axis 1, from the world x axis
    height: tuple[float, float] = (-0.75, 0.75)  # z relative to the shoulder
    min_length: float = 1.0
    reach_margin: float = 0.08
    min_axis_distance: float = 0.6

    def __post_init__(self) -> None:
        for name in ("radius", "azimuth_deg", "height"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise InputError(
                    f"region {name} must be (low, high) with low < high, got {(lo, hi)}"
                )
        if self.radius[0] <= 0:
            raise InputError(f"region radius must be > 0, got {self.radius}")
        for name in ("min_length", "reach_margin", "min_axis_distance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"region {name} must be finite and >= 0, got {v}")

    def describe(self) -> dict[str, object]:
        return asdict(self)


#: the default region of :func:`sample_motions` (module doc)
REGION = Region()


@dataclass(frozen=True)
class Motion:
    """A straight TCP line [m] and its index in its sample."""

    id: int
    start: FloatArray
    end: FloatArray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    def describe(self) -> dict[str, object]:
        return {
            "id": self.id,
            "start": self.start.tolist(),
            "end": self.end.tolist(),
            "length": self.length,
        }


def _draw_point(rng: np.random.Generator, region: Region, shoulder: FloatArray) -> FloatArray:
    r0, r1 = region.radius
    rho = math.sqrt(rng.uniform(r0**2, r1**2))  # uniform in area
    phi = math.radians(rng.uniform(*region.azimuth_deg))
    z = rng.uniform(*region.height)
    offset = np.array([rho * math.cos(phi), rho * math.sin(phi), z])
    return np.asarray(shoulder + offset, dtype=float)


def _keeps_rules(a: FloatArray, b: FloatArray, kin: Kinematics, region: Region) -> bool:
    if np.linalg.norm(b - a) < region.min_length:
        return False
    s = np.linspace(0.0, 1.0, 201)[:, None]
    d = a + (b - a) * s - kin.shoulder
    r = np.linalg.norm(d, axis=1)
    lo, hi = kin.reach
    axis = np.hypot(d[:, 0], d[:, 1])
    return bool(
        np.all(r <= hi - region.reach_margin)
        and np.all(r >= lo + region.reach_margin)
        and np.all(axis >= region.min_axis_distance)
    )


def sample_motions(
    kinematics: Kinematics, n: int, seed: int, region: Region = REGION
) -> list[Motion]:
    """``n`` motions drawn as the module doc says from ``numpy.random.default_rng(seed)``.

    Raises:
        ValueError: bad ``n`` or ``seed``, or a region in which no motion keeps the rules."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"the number of motions must be an integer >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise InputError(f"seed must be an integer in [0, 2^63), got {seed!r}")
    rng = np.random.default_rng(seed)
    shoulder = np.asarray(kinematics.shoulder, dtype=float)
    out: list[Motion] = []
    draws = 0
    while len(out) < n:
        a, b = _draw_point(rng, region, shoulder), _draw_point(rng, region, shoulder)
        draws += 1
        if _keeps_rules(a, b, kinematics, region):
            out.append(Motion(len(out), np.round(a, 6), np.round(b, 6)))
            draws = 0
        elif draws >= MAX_DRAWS:
            raise InputError(
                f"no motion in {MAX_DRAWS} draws keeps the rules of the region "
                f"{region.describe()}; widen it or lower min_length"
            )
    return out

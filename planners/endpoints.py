"""Where a planned motion starts and ends, said explicitly: link angles or TCP points.

A TCP point and a link-angle vector are both three numbers, so the planners never guess which
one they were given: :func:`plan_ptptom <flexsim.planners.ptptom.plan_ptptom>` takes
``start_q=`` / ``end_q=`` (link angles [rad]) or ``start_tcp=`` / ``end_tcp=`` (TCP points [m],
mapped by the analytic IK on the robot's elbow branch), and
:func:`plan_pctom <flexsim.planners.pctom.plan_pctom>` a :class:`flexsim.motion.path.Path` or the
straight line's ``start_tcp=`` / ``end_tcp=``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError
from flexsim.model.reduced import ReducedModel
from flexsim.motion.path import Path

__all__ = ["joint_ends", "pctom_path"]

FloatArray = NDArray[np.float64]


def _three(value: ArrayLike, what: str) -> FloatArray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be three numbers, got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{what} must be three finite numbers, got {np.asarray(value).tolist()}")
    return v


def _one_of(end: str, q: Any, tcp: Any) -> None:
    if (q is None) == (tcp is None):
        got = "both" if q is not None else "neither"
        raise TypeError(
            f"give the motion's {end} as {end}_q= (link angles, rad) or {end}_tcp= "
            f"(a TCP point, m), exactly one of them; got {got}"
        )


def joint_ends(
    model: ReducedModel,
    *,
    start_q: ArrayLike | None = None,
    end_q: ArrayLike | None = None,
    start_tcp: ArrayLike | None = None,
    end_tcp: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray]:
    """The link angles at both ends of a rest-to-rest motion, each end given exactly one way.

    Raises:
        TypeError: an end given both ways, or not at all.
        ValueError: not three finite numbers; a TCP point out of reach
            (:class:`flexsim.model.kinematics.UnreachableError`)."""
    out = []
    for end, q, tcp in (("start", start_q, start_tcp), ("end", end_q, end_tcp)):
        _one_of(end, q, tcp)
        if q is not None:
            out.append(_three(q, f"{end}_q (link angles, rad)"))
        else:
            assert tcp is not None
            out.append(np.asarray(model.kinematics.ik(_three(tcp, f"{end}_tcp (m)")), np.float64))
    return out[0], out[1]


def pctom_path(
    model: ReducedModel,
    path: Path | None,
    start_tcp: ArrayLike | None,
    end_tcp: ArrayLike | None,
) -> Path:
    """The path of a PCTOM plan: ``path``, or the straight line from ``start_tcp`` to
    ``end_tcp`` (eq. 32), never both.

    Raises:
        TypeError: ``path`` is not a :class:`flexsim.motion.path.Path`, or both or neither ways
        given.
        ValueError: bad points, a line out of reach."""
    line = start_tcp is not None or end_tcp is not None
    if path is not None and not isinstance(path, Path):
        raise TypeError(
            f"path must be a flexsim.motion.path.Path, got {type(path).__name__}; for a "
            "straight line give start_tcp= and end_tcp= (TCP points, m)"
        )
    if (path is None) == (not line):
        got = "both a path and TCP points" if path is not None else "neither"
        raise TypeError(
            f"give the PCTOM motion as a path or as start_tcp= and end_tcp= (the "
            f"straight line's TCP points, m); got {got}"
        )
    if path is not None:
        return path
    if start_tcp is None or end_tcp is None:
        raise TypeError("a straight line needs both start_tcp= and end_tcp= (TCP points, m)")
    a, b = _three(start_tcp, "start_tcp (m)"), _three(end_tcp, "end_tcp (m)")
    return Path.line(a, b, model.kinematics)

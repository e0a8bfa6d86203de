"""The meta of a planned trajectory, typed: what :func:`flexsim.planners.results.make_result`
writes into a PCTOM or PTPTOM plan's ``Trajectory.meta`` (its JSON form, kept in the plan's
``.npz``) and what re-timing (:mod:`flexsim.planners.rescale`), the plan families
(:mod:`flexsim.planners.family`, :mod:`flexsim.mode_aware_family`) and the adaptation read."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.motion.trajectory import Trajectory

__all__ = ["PLAN_KINDS", "PlanMeta"]

FloatArray = NDArray[np.float64]
#: the planners whose plans carry a :class:`PlanMeta`
PLAN_KINDS = ("pctom", "ptptom")
#: what every plan's meta holds (the rest may be missing in a plan written elsewhere)
_REQUIRED = ("kind", "elastic_limits", "limits")


@dataclass(frozen=True)
class PlanMeta:
    """What a plan was planned with.

    Attributes:
        kind: the planner, ``"pctom"`` (eq. 29) or ``"ptptom"`` (eq. 31).
        elastic_limits: planned with the Q_A / dQ_A bounds.
        limits: every bound, name -> per-axis values (link side unless ``_motor``).
        N: the grid it was solved on (None: not recorded).
        regularization: the objective's weight on the control's variation (None: not recorded).
        violations_pct: the worst excess over each bound on the dense grid, % of the bound.
        shaper: a shaped plan's shaper record (None: unshaped).
        origin: how its options were made (``mode_aware``: the rule's settings), or None.
        solver: the NLP solver of its last round.
        solver_fallback: why FATROP's solve was not used, or None.
    """

    kind: str
    elastic_limits: bool
    limits: dict[str, list[float]]
    N: int | None = None
    regularization: float | None = None
    violations_pct: dict[str, float] | None = None
    shaper: dict[str, Any] | None = None
    origin: dict[str, Any] | None = None
    solver: str = "ipopt"
    solver_fallback: str | None = None

    @classmethod
    def of(cls, trajectory: Trajectory, *, purpose: str = "this") -> PlanMeta:
        """The plan meta of ``trajectory``.

        Raises:
            InputError: a trajectory that is not a plan (its meta lacks a key every plan has;
            the message says ``purpose`` needs one)."""
        meta = trajectory.meta
        missing = [k for k in _REQUIRED if k not in meta]
        if missing:
            raise InputError(
                f"{purpose} needs a planned trajectory (flexsim plan ...): its meta holds no "
                + " / ".join(repr(k) for k in missing)
            )
        return cls(
            kind=str(meta["kind"]),
            elastic_limits=bool(meta["elastic_limits"]),
            limits=dict(meta["limits"]),
            N=None if meta.get("N") is None else int(meta["N"]),
            regularization=(
                None if meta.get("regularization") is None else float(meta["regularization"])
            ),
            violations_pct=(
                None
                if meta.get("violations_pct") is None
                else {k: float(v) for k, v in meta["violations_pct"].items()}
            ),
            shaper=meta.get("shaper") or None,
            origin=meta.get("origin") or None,
            solver=str(meta.get("solver", "ipopt")),
            solver_fallback=meta.get("solver_fallback"),
        )

    def bounds(self) -> dict[str, FloatArray]:
        """:attr:`limits` as arrays."""
        return {k: np.asarray(v, dtype=float) for k, v in self.limits.items()}

    @property
    def mode_aware(self) -> dict[str, Any] | None:
        """The mode-aware rule's settings of a mode-aware plan (``origin["mode_aware"]``)."""
        return None if self.origin is None else self.origin.get("mode_aware")

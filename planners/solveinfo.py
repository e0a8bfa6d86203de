"""What a solve reports: a frozen, typed record instead of a dictionary."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from flexsim.motion.chain import ChainSpline
from flexsim.planners.problem import SolveStatus

__all__ = ["SolveInfo"]


@dataclass(frozen=True)
class SolveInfo:
    """How a plan was solved.

    Attributes:
        status: IPOPT's outcome (only :attr:`SolveStatus.SOLVED` reaches a plan).
        ipopt_status: IPOPT's own ``return_status`` string.
        iterations: IPOPT iterations, over every round and stage.
        build_s: building the NLPs (and a shaped plan's duration estimate) [s].
        solve_s: IPOPT's time [s].
        eval_s: where the last round's solve time went: the compiled derivative callbacks and
            IPOPT with MUMPS [s].
        screen: per round of a screened warm start: rows, iterations, IPOPT status.
        unshaped: the planned chain before any shaping (the plan's chain without a shaper).
        solution: the last solve's primal and dual solution over every row (for a warm start).
        N: the grid the plan was solved on (a shaped plan may move it, see
            :func:`flexsim.planners.stages.solve_shaped`).
        stages: mesh refinement: per stage N, t_e, iterations.
        shaper: a shaped plan's shaper record (realised and requested shaper, rounds).
        solver: the NLP solver of the last round ("ipopt" or "fatrop").
        solver_fallback: why FATROP's solve was not used (its status), None if it was or was
            not asked for.
    """

    status: SolveStatus
    ipopt_status: str
    iterations: int
    build_s: float
    solve_s: float
    eval_s: dict[str, float]
    screen: list[dict[str, Any]]
    unshaped: ChainSpline
    solution: dict[str, Any] = field(repr=False)
    N: int
    stages: list[dict[str, Any]] = field(default_factory=list)
    shaper: dict[str, Any] | None = None
    solver: str = "ipopt"
    solver_fallback: str | None = None

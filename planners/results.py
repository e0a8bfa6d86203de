"""A solved plan: the trajectory it gives, sampled exactly and re-checked, and how it was made."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexsim.model.reduced import ReducedModel
from flexsim.motion.chain import ChainSpline, PlanChain
from flexsim.motion.trajectory import Trajectory, sample_trajectory
from flexsim.planners.bounds import dense_check, plan_limits
from flexsim.planners.problem import PlannerOptions, TimeOptimalProblem
from flexsim.planners.solveinfo import SolveInfo

__all__ = ["PlanResult", "SplineSource", "chattering", "make_result"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PlanResult:
    """A solved time-optimal problem: the trajectory and how it was obtained."""

    kind: str
    trajectory: Trajectory
    spline: ChainSpline  # of sigma (PCTOM, d = 1) or q_A (PTPTOM, d = 3)
    t_e: float
    info: SolveInfo  # how it was solved: status, iterations, times, the solution (warm start)
    violations_pct: dict[str, float]  # worst dense-grid excess over each bound, % of the bound
    boundary_error: float  # worst deviation from the boundary conditions
    path_deviation_m: float  # PCTOM: worst TCP distance from the path (0 for PTPTOM)
    options: PlannerOptions
    problem: TimeOptimalProblem = field(repr=False, compare=False)

    @property
    def unshaped(self) -> ChainSpline | None:
        """With a shaper: the planned chain before shaping (``spline`` is what the robot
        receives); None without one."""
        return self.info.unshaped if self.options.shaper is not None else None

    @property
    def unshaped_t_e(self) -> float:
        """The planned chain's own duration (t_e less the shaper's delay; t_e without one)."""
        return float(self.info.solution.get("T", self.t_e))

    def summary(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "t_e": self.t_e,
            "status": self.info.status.value,
            "ipopt_status": self.info.ipopt_status,
            "iterations": self.info.iterations,
            "build_s": self.info.build_s,
            "solve_s": self.info.solve_s,
            "N": self.options.N,
            "elastic_limits": self.options.elastic_limits,
            "violations_pct": self.violations_pct,
            "boundary_error": self.boundary_error,
            "path_deviation_m": self.path_deviation_m,
            "limits": self.trajectory.meta.get("limits"),
            "shaper": self.trajectory.meta.get("shaper"),
            "solver": self.trajectory.meta.get("solver", "ipopt"),
            "solver_fallback": self.trajectory.meta.get("solver_fallback"),
        }


class SplineSource:
    """A solved chain as a :class:`~flexsim.motion.trajectory.FlatOutputSource`."""

    def __init__(
        self, spline: ChainSpline, problem: TimeOptimalProblem, meta: dict[str, Any]
    ) -> None:
        self.spline, self.problem, self.meta = spline, problem, meta

    @property
    def duration(self) -> float:
        return float(self.spline.T)

    def flat_output(self, t: FloatArray) -> FloatArray:
        return self.problem.z_numeric(self.spline.derivatives(t))

    def describe(self) -> dict[str, Any]:
        return self.meta


def make_result(
    problem: TimeOptimalProblem,
    model: ReducedModel,
    spline: ChainSpline,
    info: SolveInfo,
    options: PlannerOptions,
    names: Sequence[str],
    dt: float | None,
    *,
    path: Any = None,
) -> PlanResult:
    """Sample the solution exactly, re-check every bound on the dense grid, build the result."""
    limits = plan_limits(model, options)
    meta: dict[str, Any] = {
        "kind": problem.kind,
        "elastic_limits": options.elastic_limits,
        "N": info.N,
        "t_e": spline.T,
        "ipopt_status": info.ipopt_status,
        "iterations": info.iterations,
        "build_s": info.build_s,
        "solve_s": info.solve_s,
        "eval_s": info.eval_s,
        "screen": info.screen,
        "solver": info.solver,
        "solver_fallback": info.solver_fallback,
        "regularization": options.regularization,
        "limits": {n: np.asarray(limits[n]).tolist() for n in names},
        "shaper": info.shaper,
        **({"origin": dict(options.origin)} if options.origin else {}),
    }
    traj = sample_trajectory(model, SplineSource(spline, problem, meta), dt=dt)
    violations = dense_check(model, traj.z, names, limits)
    ends = spline.derivatives(np.array([0.0, spline.T]))
    bc = float(
        max(
            np.max(np.abs(ends[0, 0] - problem.x_start[0])),
            np.max(np.abs(ends[0, 1] - problem.x_end[0])),
            np.max(np.abs(ends[1:4])),
        )
    )
    dev = 0.0
    sigma = None
    if path is not None:
        sig = spline.derivatives(traj.t)[:, :, 0]
        sigma = sig[:4].T
        dev = float(np.max(np.linalg.norm(traj.tcp - path.points(sig[0]), axis=1)))
    checked = {"violations_pct": violations, "boundary_error": bc, "path_deviation_m": dev}
    chain = None
    if path is None:
        chain = PlanChain(spline, "q_A", t0=float(traj.t[0]))
    elif path.name == "line":  # the chain is kept for the straight line, whose ends say it all
        chain = PlanChain(
            spline,
            "sigma",
            np.stack([path.points([0.0])[0], path.points([1.0])[0]]),
            t0=float(traj.t[0]),
        )
    # the dense check is the plan's too (PlanMeta.violations_pct): its meta holds it
    traj = dataclasses.replace(traj, sigma=sigma, chain=chain, meta={**traj.meta, **checked})
    return PlanResult(
        kind=problem.kind,
        trajectory=traj,
        spline=spline,
        t_e=float(spline.T),
        info=info,
        violations_pct=violations,
        boundary_error=bc,
        path_deviation_m=dev,
        options=options,
        problem=problem,
    )


def chattering(model: ReducedModel, result: PlanResult, *, active: float = 0.99) -> dict[str, int]:
    """Sign changes of the control's variation on the arcs where an elastic bound is active.

    An interval is on an active arc when |Q_A| or |dQ_A| reaches ``active`` times its bound at
    its start node. A chattering control alternates: its variation du_k = u_k+1 - u_k changes
    sign at almost every step there; a smooth one changes sign a few times per arc.
    """
    spl = result.spline
    z = SplineSource(spl, result.problem, {}).flat_output(spl.knots[:-1])
    f = model.flat_outputs(z)
    lim = model.params.limits
    ratio = np.maximum(
        np.max(np.abs(f["Q_A"]) / lim.Q_A, axis=1), np.max(np.abs(f["dQ_A"]) / lim.dQ_A, axis=1)
    )
    on = ratio >= active
    du = np.diff(spl.u, axis=0)
    tiny = 1e-9 * max(float(np.max(np.abs(spl.u))), 1.0)
    s = np.sign(np.where(np.abs(du) > tiny, du, 0.0))
    flips = (s[1:] * s[:-1] < 0) & on[1:-1, None]
    return {
        "active_intervals": int(on.sum()),
        "sign_changes": int(flips.sum()),
        "components": int(spl.u.shape[1]),
    }

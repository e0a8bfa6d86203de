"""The paper's four time-optimal cases and a disk cache of their planned trajectories.

A case is a planner (PCTOM, eq. 29, along the configured line; PTPTOM, eq. 31, between the IK of
its end points) with or without the elastic bounds on Q_A and dQ_A. Planned trajectories are
cached as ``.npz`` in ``$FLEXSIM_CACHE/plans`` under a key that hashes everything the result
depends on: the parameter values (including the reduced model's K), the case, the planner
options and the source of the planner and model code. A changed parameter or a code change
replans; a corrupt cache file is replanned and overwritten (written atomically).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass

from flexsim.codegen.library import source_digest
from flexsim.infra.cache import cache_dir
from flexsim.infra.errors import InputError
from flexsim.model.reduced import ReducedModel
from flexsim.motion.path import Path as FlexPath
from flexsim.motion.trajectory import Trajectory, TrajectoryFileError
from flexsim.planners.pctom import plan_pctom
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.ptptom import plan_ptptom
from flexsim.planners.results import PlanResult

__all__ = ["CASES", "PAPER", "Case", "cached_case_trajectory", "cached_plan", "plan_case"]

log = logging.getLogger(__name__)

#: the four cases in the order of the paper's discussion
CASES = ("pctom_elastic", "pctom_none", "ptptom_elastic", "ptptom_none")
#: the paper's minimum times with the elastic bounds [s] and PTPTOM's improvement [%]
PAPER = {"pctom_elastic": 0.797, "ptptom_elastic": 0.648, "improvement_pct": 18.7}


@dataclass(frozen=True)
class Case:
    kind: str  # "pctom" or "ptptom"
    elastic_limits: bool

    @classmethod
    def parse(cls, name: str) -> Case:
        """``pctom_elastic`` -> Case("pctom", True); ValueError names the valid cases."""
        if name not in CASES:
            raise InputError(f"unknown case {name!r}; valid: {', '.join(CASES)}")
        kind, bounds = name.split("_")
        return cls(kind, bounds == "elastic")

    @property
    def name(self) -> str:
        return f"{self.kind}_{'elastic' if self.elastic_limits else 'none'}"


def plan_case(
    model: ReducedModel,
    case: str | Case,
    options: PlannerOptions | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    warm_start: PlanResult | None = None,
) -> PlanResult:
    """Plan one case on the model's configured path (``elastic_limits`` comes from the case),
    from ``warm_start`` where it solved the same NLP."""
    c = case if isinstance(case, Case) else Case.parse(case)
    base = options or PlannerOptions()
    opts = dataclasses.replace(base, elastic_limits=c.elastic_limits)
    params = model.params
    if c.kind == "pctom":
        return plan_pctom(
            model, FlexPath.from_params(params), opts, progress=progress, warm_start=warm_start
        )
    # the IK of the parameter file's TCP points (the elbow branch of flexsim.model.kinematics)
    return plan_ptptom(
        model,
        opts,
        start_tcp=params.path.start,
        end_tcp=params.path.end,
        progress=progress,
        warm_start=warm_start,
    )


def _code_digest() -> str:
    """SHA-256 of the source a planned trajectory depends on: this module and everything it
    imports in ``flexsim`` (the planners, the model, the trajectory format), and CasADi's
    version (:func:`flexsim.codegen.library.source_closure`)."""
    return source_digest(__name__)


def cache_key(model: ReducedModel, case: str, options: PlannerOptions) -> str:
    """Hash of the parameters, the case, the options (elastic_limits set by the case) and the
    planner code."""
    opts = {
        f.name: getattr(options, f.name)
        for f in dataclasses.fields(options)
        if f.name not in ("elastic_limits", "shaper")
    }
    opts["shaper"] = options.shaper.describe() if options.shaper is not None else None
    blob = json.dumps(
        {"params": model.params.digest(), "case": case, "options": opts, "code": _code_digest()},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest()


def cached_case_trajectory(
    model: ReducedModel,
    case: str,
    options: PlannerOptions | None = None,
    *,
    use_cache: bool = True,
    progress: Callable[[str], None] | None = None,
    label: str | None = None,
) -> tuple[Trajectory, bool]:
    """The planned trajectory of ``case`` (samples every 0.4 ms) and whether it came from the
    cache. Its ``meta`` holds the solver statistics and the dense-grid check, and ``case``:
    ``label`` (a name for a variant of a case, e.g. with a shaper in ``options``) or ``case``."""
    traj, result = cached_plan(
        model, case, options, use_cache=use_cache, progress=progress, label=label
    )
    return traj, result is None


def cached_plan(
    model: ReducedModel,
    case: str,
    options: PlannerOptions | None = None,
    *,
    use_cache: bool = True,
    progress: Callable[[str], None] | None = None,
    label: str | None = None,
    warm_start: PlanResult | None = None,
) -> tuple[Trajectory, PlanResult | None]:
    """:func:`cached_case_trajectory` that also returns the solved plan (None when the
    trajectory came from the cache) and plans from ``warm_start`` on a miss."""
    Case.parse(case)
    options = options or PlannerOptions()
    name = label or case
    say = progress or (lambda msg: log.info("%s", msg))
    key = cache_key(model, case, options)
    file = cache_dir("plans") / f"{name}-N{options.N}-{key[:20]}.npz"
    if use_cache and file.exists():
        try:
            traj = Trajectory.load(file)
        except TrajectoryFileError as e:
            say(f"{name}: cache file unreadable ({e}); planning again")
        else:
            # the file holds the whole key it was saved under: another plan copied or written
            # over it (a valid trajectory of another case or robot) is not taken for this one
            if traj.meta.get("cache_key") == key and traj.meta.get("case") == name:
                say(f"{name}: planned trajectory from the cache ({file})")
                return traj, None
            say(
                f"{name}: cache file {file} holds another plan (its key or case differs); "
                "planning again"
            )
    say(f"{name}: planning (N = {options.N})")
    res = plan_case(model, case, options, progress=say, warm_start=warm_start)
    meta = {**res.trajectory.meta, **res.summary(), "case": name, "cache_key": key}
    traj = dataclasses.replace(res.trajectory, meta=meta)
    if use_cache:
        traj.save(file)
    say(
        f"{name}: t_e = {res.t_e:.4f} s, {res.info.iterations} IPOPT iterations, "
        f"{res.info.build_s + res.info.solve_s:.1f} s"
    )
    return traj, res

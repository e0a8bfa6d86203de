"""The workspace study (``flexsim workspace``): every planning method on many motions, not one.

For N seeded random motions (:func:`flexsim.motion.workspace.sample_motions`: straight TCP lines in
a documented region of the workspace), each problem (``path``: PCTOM along the line, eq. 29;
``ptp``: PTPTOM between its ends, eq. 31) is planned in each case (``elastic``: the paper's Q_A /
dQ_A bounds; ``none``: without them; ``mode_aware``: the elastic bounds, a d2Q_A bound and an input
shaper planned in at the motion's end-pose modes, :mod:`flexsim.mode_aware`) on the nominal reduced
model, and each plan is run once in closed loop (AC) on the nominal MJCF robot: six rows per motion
in ``table.csv``, the run logs in ``runs/``.

The table is resumable and the same bytes from a process pool or a Dask cluster
(:mod:`flexsim.experiments.study_exec`, :mod:`flexsim.experiments.study_table`): one task per
motion, rows sorted at the end; a folder of another study (config, parameters or code) is
refused. Wall times stay out of the table.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexsim.analysis.metrics import RESIDUAL_WINDOW, case_metrics
from flexsim.codegen.library import source_digest
from flexsim.experiments.common import EXPERIMENT_TIMESTEP
from flexsim.experiments.study_exec import CONNECT_TIMEOUT_S, check_scheduler, execute
from flexsim.experiments.study_table import append_rows, finalize_by, read_rows
from flexsim.infra.atomic import atomic_write_text, clean_stale
from flexsim.infra.errors import InputError
from flexsim.infra.files import read_json
from flexsim.infra.progress import steps
from flexsim.mode_aware import (
    DEFAULT_BAND,
    RAMP_PERIODS,
    ModeAwareRule,
    end_pose_modes,
    mode_aware_options,
)
from flexsim.model.mjcf import MjcfOptions, Robot, SimulationUnstableError, build_robot
from flexsim.model.params import ParameterError, RobotParams, load_params
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.workspace import REGION, Motion, Region, sample_motions
from flexsim.planners.cases import cached_plan
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.plants import MjcfPlant
from flexsim.sim.runlog import RunLog
from flexsim.sim.simulation import SimOptions, simulate

__all__ = [
    "CASES",
    "COLUMNS",
    "MAX_MOTIONS",
    "PROBLEMS",
    "MotionTask",
    "WorkspaceConfig",
    "WorkspaceMismatchError",
    "run_motion",
    "run_workspace",
]

#: the two problems: the study's name -> the planner
PROBLEMS = {"path": "pctom", "ptp": "ptptom"}
#: the three cases of each problem
CASES = ("elastic", "none", "mode_aware")
#: the table's columns (one row per motion, problem and case)
COLUMNS = (
    "motion",
    "problem",
    "case",
    "t_e",
    "residual_vibration",
    "residual_low",
    "residual_high",
    "residual_share_x",
    "residual_share_y",
    "residual_share_z",
    "stop_error",
    "rms_tcp_acc_error",
    "max_sigma_b_ratio",
    "max_sigma_b_combined_ratio",
    "max_abs_Q_A",
    "max_abs_dQ_A",
    "end_mode_hz",
    "end_mode_zeta",
    "iterations",
    "run",
    "error",
)
#: the most motions a study may ask for (six plans and runs each: about 20 s a motion)
MAX_MOTIONS = 10_000


class WorkspaceMismatchError(InputError):
    """The output folder holds a different workspace study."""


@dataclass(frozen=True)
class WorkspaceConfig:
    """What a workspace study is: the same config gives the same table."""

    motions: int = 20
    seed: int = 0
    grid: int = 200
    settle: float = 0.1
    hold: float = RESIDUAL_WINDOW + 0.1
    region: Region = field(default_factory=lambda: REGION)
    params_path: str | None = None
    #: the mode-aware plans' rule (:class:`flexsim.mode_aware.ModeAwareRule`)
    band: float = DEFAULT_BAND
    ramp_periods: float = RAMP_PERIODS

    def __post_init__(self) -> None:
        if isinstance(self.motions, bool) or not 1 <= self.motions <= MAX_MOTIONS:
            raise InputError(f"motions must be 1 ... {MAX_MOTIONS}, got {self.motions!r}")
        if isinstance(self.seed, bool) or not 0 <= self.seed < 2**63:
            raise InputError(f"seed must be an integer in [0, 2^63), got {self.seed!r}")
        PlannerOptions(N=self.grid)  # the grid's own check
        ModeAwareRule(self.band, self.ramp_periods)  # the rule's own check
        SimOptions(settle=self.settle, hold=self.hold)
        if self.hold < RESIDUAL_WINDOW:
            raise InputError(
                f"hold must be >= the residual window {RESIDUAL_WINDOW} s, got {self.hold}"
            )

    def describe(self) -> dict[str, Any]:
        return asdict(self)

    def digest(self, params: RobotParams) -> str:
        """The config, the nominal parameters and the code that plans, runs and measures."""
        blob = json.dumps(
            {**self.describe(), "params": params.digest(), "code": source_digest(__name__)},
            sort_keys=True,
        )
        return hashlib.sha256(blob.encode()).hexdigest()


@dataclass(frozen=True)
class MotionTask:
    """One motion of the study (picklable, for any executor)."""

    index: int
    motion: Motion
    config: WorkspaceConfig


@dataclass(frozen=True)
class _Worker:
    params: RobotParams
    model: ReducedModel
    robot: Robot


@functools.cache
def _worker(params_path: str | None) -> _Worker:
    """What every motion shares in one process: the parameters, the nominal reduced model (its
    compiled code serves every motion) and the MJCF robot."""
    params = load_params(params_path)
    model = build_reduced_model(params)
    return _Worker(params, model, build_robot(params, MjcfOptions(timestep=EXPERIMENT_TIMESTEP)))


def _plan_options(
    model: ReducedModel, problem: str, case: str, config: WorkspaceConfig
) -> PlannerOptions:
    kind = PROBLEMS[problem]
    base = PlannerOptions(N=config.grid, elastic_limits=case != "none")
    if case != "mode_aware":
        return base
    return mode_aware_options(model, kind, base, ModeAwareRule(config.band, config.ramp_periods))


def _row(task: MotionTask, problem: str, case: str) -> dict[str, Any]:
    return {"motion": task.index, "problem": problem, "case": case}


def run_motion(task: MotionTask, shared: Any = None) -> list[dict[str, Any]]:
    """Plan and run the six cases of one motion; a row each, the run log under ``"_run"``
    (the parent saves it). A plan that fails or a run that goes unstable is a row with its
    ``error``; the study goes on."""
    w = _worker(task.config.params_path)
    model = w.model.with_path(task.motion.start, task.motion.end)
    from flexsim.controllers.laws import make_controller

    law = make_controller("ac", w.model)
    try:
        modes = end_pose_modes(model)
    except (ValueError, RuntimeError):
        modes = []
    light = min(modes, key=lambda m: m.damping_ratio) if modes else None
    rows = []
    opts = SimOptions(settle=task.config.settle, hold=task.config.hold, record_qpos=False)
    for problem, kind in PROBLEMS.items():
        for case in CASES:
            row = _row(task, problem, case)
            row.update(
                end_mode_hz=light.frequency_hz if light else math.nan,
                end_mode_zeta=light.damping_ratio if light else math.nan,
            )
            try:
                po = _plan_options(model, problem, case, task.config)
                name = f"{kind}_{'none' if case == 'none' else 'elastic'}"
                label = f"{kind}_mode_aware" if case == "mode_aware" else name
                traj, _ = cached_plan(model, name, po, label=label)
                run = simulate(MjcfPlant(w.robot, record_qpos=False), law, traj, opts)
                row.update(
                    _metrics(run, w.params),
                    iterations=traj.meta.get("iterations", 0),
                    _run=run,
                    error="",
                )
            except (SimulationUnstableError, ParameterError, ValueError, RuntimeError) as e:
                row.update(
                    {c: math.nan for c in COLUMNS[3:-3]},
                    iterations=0,
                    run="",
                    error=f"{type(e).__name__}: {e}".replace("\n", " "),
                )
            rows.append(row)
    return rows


def _metrics(run: RunLog, params: RobotParams) -> dict[str, float]:
    m = case_metrics(run, params)
    share = m.residual_axis_share
    return {
        "t_e": run.duration,
        **{
            k: float(np.max(getattr(m, k)))
            for k in (
                "residual_vibration",
                "residual_low",
                "residual_high",
                "stop_error",
                "rms_tcp_acc_error",
                "max_sigma_b_ratio",
                "max_sigma_b_combined_ratio",
                "max_abs_Q_A",
                "max_abs_dQ_A",
            )
        },
        "residual_share_x": share[0],
        "residual_share_y": share[1],
        "residual_share_z": share[2],
    }


def _failed(task: MotionTask, why: str) -> list[dict[str, Any]]:
    """The rows of a motion whose worker died."""
    return [
        {
            **_row(task, p, c),
            **{k: math.nan for k in COLUMNS[3:-3]},
            "iterations": 0,
            "run": "",
            "error": why,
        }
        for p in PROBLEMS
        for c in CASES
    ]


def _check_folder(config: WorkspaceConfig, folder: Path, params: RobotParams) -> None:
    meta_path, table = folder / "study.json", folder / "table.csv"
    digest = config.digest(params)
    if meta_path.exists():
        old = read_json(meta_path, "study config", WorkspaceMismatchError)
        if not isinstance(old, dict) or old.get("digest") != digest:
            was = old.get("config", {}) if isinstance(old, dict) else {}
            raise WorkspaceMismatchError(
                f"{folder} holds a different workspace study (seed {was.get('seed')}, "
                f"{was.get('motions')} motions, or another grid, region, parameters or code); "
                "use another --out or remove it"
            )
    elif table.exists() and table.stat().st_size > 0:
        raise WorkspaceMismatchError(
            f"{table} has rows but {meta_path} is missing, so the "
            "study they belong to is unknown; remove the folder or "
            "use another --out"
        )
    else:
        blob = {"digest": digest, "config": config.describe()}
        atomic_write_text(meta_path, json.dumps(blob, indent=1, default=list))


def run_workspace(
    config: WorkspaceConfig,
    folder: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    security: Any = None,
    connect_timeout: float = CONNECT_TIMEOUT_S,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Run (or complete) the study in ``folder``; returns the table's path.

    Raises:
        WorkspaceMismatchError: ``folder`` holds a different study.
        ValueError: bad ``workers``."""
    say = progress or (lambda m: None)
    if workers is not None and (isinstance(workers, bool) or not 1 <= workers <= 256):
        raise InputError(f"workers must be 1 ... 256, got {workers}")
    if scheduler is not None:
        check_scheduler(scheduler, security, say)
    folder.mkdir(parents=True, exist_ok=True)
    clean_stale(folder)
    w = _worker(config.params_path)
    _check_folder(config, folder, w.params)
    motions = sample_motions(w.model.kinematics, config.motions, config.seed, config.region)
    table = folder / "table.csv"
    columns = list(COLUMNS)
    per = len(PROBLEMS) * len(CASES)
    counts: dict[int, int] = {}
    for r in read_rows(table, columns):
        counts[int(r["motion"])] = counts.get(int(r["motion"]), 0) + 1
    done = {i for i, c in counts.items() if c >= per}
    tasks = [MotionTask(m.id, m, config) for m in motions if m.id not in done]
    if done:
        say(f"{len(done)} of {config.motions} motions already in {table}; running the rest")
    _warm_up(w, config.grid, say)
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    where = f"Dask scheduler {scheduler}" if scheduler else f"{n_workers} local worker(s)"
    say(f"workspace: {len(tasks)} motions x {per} plans and runs on {where}")
    runs = folder / "runs"
    runs.mkdir(exist_ok=True)
    with steps(progress, "workspace motions", len(tasks)) as advance:
        for rows in execute(
            tasks,
            run_motion,
            None,
            _failed,
            workers=n_workers,
            scheduler=scheduler,
            security=security,
            connect_timeout=connect_timeout,
        ):
            for row in rows:
                run: RunLog | None = row.pop("_run", None)
                if run is not None:
                    rel = f"runs/m{row['motion']:04d}_{row['problem']}_{row['case']}.npz"
                    run.save(folder / rel)
                    row["run"] = rel
            append_rows(table, rows, columns)
            failed = sum(1 for r in rows if r["error"])
            advance(f"motion {rows[0]['motion']}" + (f", {failed} failed" if failed else ""))
    return _finalize(table, columns)


def _finalize(table: Path, columns: list[str]) -> Path:
    """The table sorted by (motion, problem, case) in the study's order."""
    problems, cases = list(PROBLEMS), list(CASES)
    return finalize_by(
        table,
        columns,
        lambda r: (int(r["motion"]), problems.index(r["problem"]), cases.index(r["case"])),
    )


def _warm_up(w: _Worker, grid: int, say: Callable[[str], None]) -> None:
    """Build the compiled code every worker loads (the point libraries, the flatness map, the
    controller's step) once here, so the workers do not compile it side by side."""
    from flexsim.motion.path import Path as FlexPath
    from flexsim.planners.points import point_type_for
    from flexsim.planners.problems import pctom_problem, ptptom_problem

    say("workspace: the compiled code (built once, then cached)")
    kin = w.model.kinematics
    line = FlexPath.from_params(w.params)
    point_type_for(pctom_problem(line), w.model)
    point_type_for(
        ptptom_problem(kin.ik(line.points(0.0)[0]), kin.ik(line.points(1.0)[0])), w.model
    )
    from flexsim.controllers.laws import make_controller

    make_controller("ac", w.model).compiled_step_function  # noqa: B018 (compiles it)

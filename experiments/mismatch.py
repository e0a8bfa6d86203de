"""Model-mismatch study: Monte Carlo over the real robot's parameters (``flexsim mismatch``).

The planner and the controller keep the nominal reduced model; for each sample of the spec
(:mod:`flexsim.model.sampling`, seeded Latin hypercube) the MJCF robot is built from the perturbed
parameters and each case (PCTOM / PTPTOM with / without the elastic bounds, planned once per
study on the nominal model) is run on it with AC. Each (sample, case) gives one row of the
study table (:mod:`flexsim.experiments.study_table`): the sample's values, the metrics of
:mod:`flexsim.analysis.metrics` (worst axis for the per-axis ones), the TCP position error, and
``error`` (empty, or why the run failed: an unstable simulation is recorded, the study goes on).

Execution: a local process pool by default (``workers``), or a Dask distributed cluster
(``scheduler="tcp://host:port"``) running the same task function; the table is the same either
way, byte for byte, for the same spec, samples and seed (rows are sorted when the study ends).
A rerun in the same folder skips the samples already in the table.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from flexsim.adaptive import ADAPTIVE_SETTLE, AdaptOptions, PayloadAdapter
from flexsim.analysis.metrics import RESIDUAL_WINDOW, case_metrics
from flexsim.codegen.library import source_digest
from flexsim.experiments.common import EXPERIMENT_TIMESTEP
from flexsim.experiments.study_exec import CONNECT_TIMEOUT_S, check_scheduler, execute
from flexsim.experiments.study_table import append_rows, finalize, read_rows
from flexsim.infra.atomic import atomic_write_text, clean_stale
from flexsim.infra.errors import InputError
from flexsim.infra.files import read_json
from flexsim.infra.progress import steps
from flexsim.mode_aware import MODE_AWARE_CASES, mode_aware_options
from flexsim.mode_aware_family import mode_aware_family
from flexsim.model.mjcf import MjcfOptions, SimulationUnstableError, build_robot
from flexsim.model.params import ParameterError, RobotParams, load_params
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.model.sampling import SIM_KEYS, Perturbation, apply_sample, latin_hypercube, load_spec
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.cases import CASES, cached_case_trajectory
from flexsim.planners.family import motion_family
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.handover import AdaptationRecord
from flexsim.sim.plants import MjcfPlant
from flexsim.sim.runlog import RunLog
from flexsim.sim.simulation import SimOptions, simulate

__all__ = [
    "METRICS",
    "SampleTask",
    "StudyConfig",
    "StudyMismatchError",
    "run_case",
    "run_sample",
    "run_study",
    "study_trajectories",
    "table_columns",
]

#: metric columns of the table (per-axis metrics reduced to their worst axis)
METRICS = (
    "t_e",
    "rms_tcp_acc_error",
    "residual_vibration",
    "residual_low",
    "residual_high",
    "residual_share_y",
    "stop_error",
    "max_abs_Q_A",
    "max_abs_dQ_A",
    "max_sigma_b_ratio",
    "max_sigma_b_ratio_est",
    "max_sigma_b_combined_ratio",
    "max_tcp_error",
)


#: what an adaptive study adds to each row (from the run's ``adaptation`` record; its wall
#: times stay out, so the table is the same on any machine unless a run fell back for time)
ADAPTIVE_COLUMNS = ("payload_identified_kg", "stretch", "fell_back")


class StudyMismatchError(InputError):
    """The output folder holds a different study (other spec, seed, samples or cases)."""


@dataclass(frozen=True)
class StudyConfig:
    """What a study is: the same config gives the same table."""

    samples: int = 20
    seed: int = 0
    spec: tuple[Perturbation, ...] = field(default_factory=load_spec)
    cases: tuple[str, ...] = CASES
    grid: int = 200
    settle: float = 0.1
    hold: float = RESIDUAL_WINDOW + 0.1
    params_path: str | None = None
    #: every run weighs its payload in the settle phase and plans its motion again for it
    #: (:mod:`flexsim.adaptive`); needs ``settle`` >= ADAPTIVE_SETTLE
    adaptive: bool = False
    #: the adapted plans' elastic margin per kg of payload change (``AdaptOptions``)
    adapt_margin_per_kg: float = AdaptOptions.elastic_margin_per_kg
    #: the mode-aware plans' corner bound holds for a wall this fraction thinner
    #: (``PlannerOptions.wall_tolerance``)
    wall_tolerance: float = 0.0

    def __post_init__(self) -> None:
        if self.adaptive and self.settle < ADAPTIVE_SETTLE:
            raise InputError(
                f"an adaptive study needs settle >= {ADAPTIVE_SETTLE} s (identify, "
                f"re-plan, re-arm, blend in), got {self.settle} s"
            )
        if not (isinstance(self.wall_tolerance, float | int) and 0 <= self.wall_tolerance < 1):
            raise InputError(
                f"wall_tolerance must be a fraction in [0, 1), got "
                f"{self.wall_tolerance!r} (0.1: a wall 10 % thinner)"
            )
        if self.wall_tolerance and not set(self.cases) & set(MODE_AWARE_CASES):
            raise InputError(
                f"wall_tolerance {self.wall_tolerance:g} is the wall the mode-aware "
                f"plans' corner bound holds for; the cases {list(self.cases)} have "
                f"none (add {' or '.join(MODE_AWARE_CASES)})"
            )
        if isinstance(self.samples, bool) or not 1 <= self.samples <= MAX_SAMPLES:
            raise InputError(f"samples must be 1 ... {MAX_SAMPLES}, got {self.samples}")
        if isinstance(self.seed, bool) or not 0 <= self.seed < 2**63:
            raise InputError(f"seed must be an integer in [0, 2^63), got {self.seed}")
        if not self.cases:
            raise InputError(f"no cases given; valid: {', '.join(STUDY_CASES)}")
        bad = [c for c in self.cases if c not in STUDY_CASES]
        if bad:
            raise InputError(f"unknown case(s) {bad}; valid: {', '.join(STUDY_CASES)}")
        twice = sorted({c for c in self.cases if self.cases.count(c) > 1})
        if twice:
            raise InputError(f"case(s) {twice} given more than once")
        reserved = RESERVED_COLUMNS & {p.name for p in self.spec}
        if reserved:
            raise ParameterError(
                f"mismatch spec: parameter name(s) {sorted(reserved)} are columns "
                f"of the study table; rename them (reserved: "
                f"{', '.join(sorted(RESERVED_COLUMNS))})"
            )
        names = [p.name for p in self.spec]
        if len(set(names)) != len(names):
            raise ParameterError(f"mismatch spec: parameter names must differ, got {names}")

    def describe(self) -> dict[str, Any]:
        d = asdict(self)
        d["spec"] = [asdict(p) for p in self.spec]
        return d

    def digest(self, params: RobotParams) -> str:
        """What makes a study's rows: the config (seed, samples, spec, cases, grid, holds), the
        nominal parameters and the code that plans, simulates and measures them."""
        blob = json.dumps(
            {**self.describe(), "params": params.digest(), "code": source_digest(__name__)},
            sort_keys=True,
        )
        return hashlib.sha256(blob.encode()).hexdigest()


#: the cases a study may run: the paper's four and the mode-aware plans
STUDY_CASES = (*CASES, *MODE_AWARE_CASES)

#: the table's own columns, which a spec parameter may not be named
RESERVED_COLUMNS = frozenset({"sample", "case", "error", *METRICS, *ADAPTIVE_COLUMNS})
#: the most samples a study may ask for (each runs every case: hours at 1e4 on two cores)
MAX_SAMPLES = 100_000


def check_spec(params: RobotParams, spec: Sequence[Perturbation]) -> None:
    """Refuse a spec whose ranges give invalid parameters, or whose keys do not reach the
    simulated robot (a bound or the path changes only the nominal plans, which stay fixed).

    Raises:
        ParameterError: naming the spec parameter, its range and what is wrong."""
    base = _model_bytes(params)
    for p in spec:
        where = f"mismatch spec: parameter '{p.name}' ({p.key}, {p.mode} {p.low:g} ... {p.high:g})"
        for end in (p.low, p.high):
            try:
                _, sim = apply_sample(params, [p], {p.name: end})
                if sim:
                    SimOptions(sensor_delay=sim["sim.sensor_delay"])
            except (ParameterError, ValueError) as e:
                raise ParameterError(f"{where}: at {end:g}: {e}") from None
        if p.key in SIM_KEYS:
            continue
        if all(
            _model_bytes(apply_sample(params, [p], {p.name: end})[0]) == base
            for end in (p.low, p.high)
        ):
            raise ParameterError(
                f"{where}: does not change the simulated MJCF robot (the plans "
                "and the controller stay nominal); perturb a key of the robot "
                "itself, e.g. drives.gear_stiffness"
            )


def _model_bytes(params: RobotParams) -> bytes:
    import mujoco

    robot = build_robot(params, MjcfOptions(timestep=EXPERIMENT_TIMESTEP))
    size = mujoco.mj_sizeModel(robot.model)
    buf = np.zeros(size, dtype=np.uint8)
    mujoco.mj_saveModel(robot.model, None, buf)
    return buf.tobytes()


def table_columns(config: StudyConfig) -> list[str]:
    extra = list(ADAPTIVE_COLUMNS) if config.adaptive else []
    return ["sample", "case", *(p.name for p in config.spec), *METRICS, *extra, "error"]


@dataclass(frozen=True)
class SampleTask:
    """One sample: its index and values, and how to run it (picklable, for any executor)."""

    index: int
    values: dict[str, float]
    config: StudyConfig


@functools.cache
def _nominal(params_path: str | None) -> tuple[RobotParams, ReducedModel]:
    """The nominal parameters and reduced model, built once per worker process."""
    params = load_params(params_path)
    return params, build_reduced_model(params)


def _row_metrics(run: RunLog, params: RobotParams) -> dict[str, float]:
    m = case_metrics(run, params)
    named = m.as_dict()
    after = ~run.phase("settle")
    tcp_err = np.linalg.norm(run["tcp"][after] - run["tcp_des"][after], axis=1)
    return {
        "t_e": run.duration,
        **{k: float(np.max(named[k])) for k in METRICS if k in named},
        "residual_share_y": float(m.residual_axis_share[1]),
        "max_tcp_error": float(np.max(tcp_err)),
    }


@dataclass(frozen=True)
class _RealRobot:
    params: RobotParams
    robot: Any  # flexsim.model.mjcf.Robot
    sensor_delay: float | None


def _real_robot(task: SampleTask) -> _RealRobot:
    """The sample's perturbed parameters, its MJCF robot and sensor delay."""
    params, _ = _nominal(task.config.params_path)
    perturbed, sim = apply_sample(params, task.config.spec, task.values)
    robot = build_robot(perturbed, MjcfOptions(timestep=EXPERIMENT_TIMESTEP))
    return _RealRobot(perturbed, robot, sim.get("sim.sensor_delay"))


def run_case(
    task: SampleTask,
    trajectory: Trajectory,
    *,
    real: _RealRobot | None = None,
    record_qpos: bool = False,
) -> tuple[RunLog, _RealRobot]:
    """AC (nominal reduced model) on the sample's perturbed MJCF robot along ``trajectory``."""
    from flexsim.controllers.laws import make_controller

    _, model = _nominal(task.config.params_path)
    real = real or _real_robot(task)
    opts = SimOptions(
        settle=task.config.settle,
        hold=task.config.hold,
        sensor_delay=real.sensor_delay,
        record_qpos=record_qpos,
    )
    law = make_controller("ac", model)
    adapter = None
    if task.config.adaptive:
        margin = AdaptOptions(elastic_margin_per_kg=task.config.adapt_margin_per_kg)
        adapter = PayloadAdapter(law, trajectory, margin)
    run = simulate(
        MjcfPlant(real.robot, record_qpos=record_qpos), law, trajectory, opts, adapter=adapter
    )
    return run, real


def run_sample(task: SampleTask, trajectories: Mapping[str, Trajectory]) -> list[dict[str, Any]]:
    """Every case of one sample: one row each; a failing run is a row with its ``error``."""
    rows = []
    real: _RealRobot | None = None
    for case in task.config.cases:
        row: dict[str, Any] = {"sample": task.index, "case": case, **task.values}
        try:
            real = real or _real_robot(task)
            run, _ = run_case(task, trajectories[case], real=real)
            row.update(_row_metrics(run, real.params))
            if task.config.adaptive:
                a = AdaptationRecord.of(run)
                assert a is not None  # an adaptive run
                m = a.payload_identified_kg
                row.update(
                    payload_identified_kg=math.nan if m is None else m,
                    stretch=1.0 if a.fell_back or a.stretch is None else a.stretch,
                    fell_back=int(bool(a.fell_back)),
                )
        except (SimulationUnstableError, ParameterError, ValueError, RuntimeError) as e:
            row.update({k: math.nan for k in METRICS})
            if task.config.adaptive:
                row.update({k: math.nan for k in ADAPTIVE_COLUMNS})
            row["t_e"] = trajectories[case].duration
            row["error"] = f"{type(e).__name__}: {e}".replace("\n", " ")
        else:
            a = AdaptationRecord.of(run) if task.config.adaptive else None
            # no plan safe for the identified payload: the motion was never started
            row["error"] = f"held at the start: {a.reason}" if a is not None and a.held else ""
        rows.append(row)
    return rows


#: the most local worker processes (each holds a robot and the plans: about 200 MB)
MAX_WORKERS = 256


def _failed_rows(
    task: SampleTask, trajectories: Mapping[str, Trajectory], why: str
) -> list[dict[str, Any]]:
    """The rows of a sample whose worker died: recorded as failed, with why."""
    return [
        {
            "sample": task.index,
            "case": c,
            **task.values,
            **{k: math.nan for k in METRICS},
            "t_e": trajectories[c].duration,
            "error": why,
        }
        for c in task.config.cases
    ]


def study_trajectories(
    config: StudyConfig, *, progress: Callable[[str], None] | None = None
) -> dict[str, Trajectory]:
    """The nominal plans of the study's cases (planned once, then from the cache); for an
    adaptive study also their plan families (:mod:`flexsim.planners.family`, the mode-aware
    ones' :mod:`flexsim.mode_aware_family`), planned here once so every worker finds them in
    the cache."""
    _, model = _nominal(config.params_path)
    opts = PlannerOptions(N=config.grid)
    out = {}
    for c in config.cases:
        if c in MODE_AWARE_CASES:
            kind = c.split("_")[0]
            thin = replace(opts, wall_tolerance=config.wall_tolerance)
            ma = mode_aware_options(model, kind, thin)
            out[c] = cached_case_trajectory(
                model, f"{kind}_elastic", ma, progress=progress, label=c
            )[0]
            if config.adaptive:
                mode_aware_family(model, out[c], progress=progress)
        else:
            out[c] = cached_case_trajectory(model, c, opts, progress=progress)[0]
            if config.adaptive:
                motion_family(model, out[c], progress=progress)
    return out


def run_study(
    config: StudyConfig,
    folder: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    security: Any = None,
    connect_timeout: float = CONNECT_TIMEOUT_S,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Run (or complete) the study in ``folder``; returns the table's path (``table.csv``).

    ``security`` (a ``distributed.Security``) is for a ``tls://`` scheduler.

    Raises:
        StudyMismatchError: ``folder`` holds a different study, or rows without a config.
        ParameterError: a spec range that gives invalid parameters or does not reach the robot.
        ValueError: bad ``workers``.
    """
    say = progress or (lambda m: None)
    if workers is not None and (isinstance(workers, bool) or not 1 <= workers <= MAX_WORKERS):
        raise InputError(f"workers must be 1 ... {MAX_WORKERS}, got {workers}")
    if scheduler is not None:
        check_scheduler(scheduler, security, say)
    folder.mkdir(parents=True, exist_ok=True)
    clean_stale(folder)
    params, _ = _nominal(config.params_path)
    check_spec(params, config.spec)
    meta_path, table = folder / "study.json", folder / "table.csv"
    digest = config.digest(params)
    columns = table_columns(config)
    if meta_path.exists():
        old = read_json(meta_path, "study config", StudyMismatchError)
        if not isinstance(old, dict) or "digest" not in old or "config" not in old:
            raise StudyMismatchError(
                f"study config {meta_path} is not a flexsim study.json "
                "(needs 'digest' and 'config'); remove the folder or use "
                "another --out"
            )
        if old.get("digest") != digest:
            was = old["config"] if isinstance(old["config"], dict) else {}
            raise StudyMismatchError(
                f"{folder} holds a different study (seed {was.get('seed')}, {was.get('samples')} "
                f"samples, or other cases, spec, parameters or code); use another --out or "
                "remove it"
            )
    elif table.exists() and table.stat().st_size > 0:
        raise StudyMismatchError(
            f"{table} has rows but {meta_path} is missing, so the study "
            "they belong to is unknown; remove the folder or use another "
            "--out"
        )
    else:
        atomic_write_text(
            meta_path, json.dumps({"digest": digest, "config": config.describe()}, indent=1)
        )
    trajectories = study_trajectories(config, progress=say)
    samples = latin_hypercube(config.spec, config.samples, config.seed)
    counts: dict[int, int] = {}
    for r in read_rows(table, columns, config.cases, config.samples):
        counts[int(r["sample"])] = counts.get(int(r["sample"]), 0) + 1
    done = {i for i, c in counts.items() if c >= len(config.cases)}
    tasks = [SampleTask(i, samples[i], config) for i in range(config.samples) if i not in done]
    if done:
        say(f"{len(done)} of {config.samples} samples already in {table}; running the rest")
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    where = f"Dask scheduler {scheduler}" if scheduler else f"{n_workers} local worker(s)"
    say(f"mismatch: {len(tasks)} samples x {len(config.cases)} cases on {where}")

    def failed_rows(task: SampleTask, why: str) -> list[dict[str, Any]]:
        return _failed_rows(task, trajectories, why)

    with steps(progress, "mismatch samples", len(tasks)) as advance:
        for rows in execute(
            tasks,
            run_sample,
            trajectories,
            failed_rows,
            workers=n_workers,
            scheduler=scheduler,
            security=security,
            connect_timeout=connect_timeout,
        ):
            append_rows(table, rows, columns)
            failed = sum(1 for r in rows if r["error"])
            advance(f"sample {rows[0]['sample']}" + (f", {failed} run(s) failed" if failed else ""))
    return finalize(table, columns, list(config.cases))

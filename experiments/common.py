"""What every experiment shares: its output folder, the standard robot and controllers, the
closed-loop runs, error measures, and atomic writing of the figure and the summary.

Each experiment writes ``<out>/<name>/<name>.png`` (and ``.pdf``) and ``summary.json``
(headline numbers with units, what the figure's panels show, the versions that made it) and
a rerun recording: its own ``<name>.rrd``, or for a planned case the case's one recording
``<out>/runs/<case>.rrd`` that all of the case's figures link to; all through temporary files.
"""

from __future__ import annotations

import io
import json
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import IO, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from flexsim.analysis.metrics import RESIDUAL_WINDOW
from flexsim.analysis.rerun_log import write_rrd
from flexsim.controllers.laws import ControlLaw, make_controller
from flexsim.infra.atomic import atomic_write, atomic_write_text, jsonable
from flexsim.infra.provenance import provenance
from flexsim.mode_aware import MODE_AWARE_CASES, mode_aware_options
from flexsim.model.mjcf import MjcfOptions, Robot, build_robot
from flexsim.model.params import RobotParams, load_params
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.path import Path as FlexPath
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.cases import cached_case_trajectory
from flexsim.planners.polynomial import polynomial_trajectory
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.plants import MjcfPlant, ReducedPlant
from flexsim.sim.runlog import RunLog
from flexsim.sim.simulation import SimOptions, simulate

__all__ = [
    "FIG6_DURATION",
    "Context",
    "figure_layout",
    "nrms",
    "save_figure",
    "write_summary",
]

FloatArray = NDArray[np.float64]
#: the paper's fig.-6 reference: degree-9 line, 1.05 s
FIG6_DURATION = 1.05
#: physics step of the experiments' MJCF robot: one step per 400 us cycle (implicitfast is
#: stable there, h < 2 x the beam damping time; accelerations agree with 1e-4 s to 0.3 %
#: normalised RMS, see README)
EXPERIMENT_TIMESTEP = 4e-4
#: control intervals of the time-optimal plans (full run; --quick uses QUICK_GRID)
GRID = 200
QUICK_GRID = 50


@dataclass
class Context:
    """The standard setup of the experiments, built lazily and shared within one process.

    ``quick`` plans on a coarser grid (:data:`QUICK_GRID` intervals) and holds the end for just
    longer than the residual-vibration window; ``use_cache`` reuses planned trajectories from
    the disk cache (:mod:`flexsim.planners.cases`). The four cases' plans and AC runs on the
    MJCF robot are computed once per context and shared by every figure that shows them."""

    out: Path
    params_path: Path | None = None
    quick: bool = False
    progress: Callable[[str], None] | None = None
    use_cache: bool = True
    _plans: dict[str, Trajectory] = field(default_factory=dict, repr=False)
    _runs: dict[str, RunLog] = field(default_factory=dict, repr=False)
    _recordings: set[Path] = field(default_factory=set, repr=False)
    #: marks every summary this context writes, so a folder's files can be told apart by run
    run_id: str = field(default_factory=lambda: uuid.uuid4().hex[:12])

    def say(self, msg: str) -> None:
        if self.progress:
            self.progress(msg)

    @cached_property
    def params(self) -> RobotParams:
        return load_params(self.params_path)

    @cached_property
    def model(self) -> ReducedModel:
        return build_reduced_model(self.params)

    @cached_property
    def robot(self) -> Robot:
        return build_robot(self.params, MjcfOptions(timestep=EXPERIMENT_TIMESTEP))

    @cached_property
    def path(self) -> FlexPath:
        return FlexPath.from_params(self.params)

    @property
    def grid(self) -> int:
        return QUICK_GRID if self.quick else GRID

    @property
    def sim_options(self) -> SimOptions:
        """Settle 0.3 s and hold 1 s; quick: 0.1 s and just over the residual window."""
        if self.quick:
            return SimOptions(settle=0.1, hold=RESIDUAL_WINDOW + 0.05)
        return SimOptions()

    def trajectory(self, case: str) -> Trajectory:
        """The planned trajectory of a case (``pctom_elastic`` ..., or a mode-aware one,
        ``pctom_mode_aware`` / ``ptptom_mode_aware``), from the cache if there."""
        if case not in self._plans:
            opts = PlannerOptions(N=self.grid)
            base, label = case, None
            if case in MODE_AWARE_CASES:
                kind = case.split("_")[0]
                opts = mode_aware_options(self.model, kind, opts)
                base, label = f"{kind}_elastic", case
            self._plans[case], _ = cached_case_trajectory(
                self.model,
                base,
                opts,
                use_cache=self.use_cache,
                progress=self.progress,
                label=label,
            )
        return self._plans[case]

    def case_run(self, case: str) -> RunLog:
        """AC on the MJCF robot along the case's planned trajectory (run once per context)."""
        if case not in self._runs:
            self._runs[case] = self.run("mjcf", "ac", self.trajectory(case))
        return self._runs[case]

    def controller(self, name: str) -> ControlLaw:
        return make_controller(name, self.model)

    @cached_property
    def reference(self) -> Trajectory:
        """The fig.-6 trajectory (degree-9 polynomial, 1.05 s) on the configured line."""
        return polynomial_trajectory(self.model, self.path, FIG6_DURATION)

    def run(
        self, plant: str, controller: str, trajectory: Trajectory, options: SimOptions | None = None
    ) -> RunLog:
        p = MjcfPlant(self.robot) if plant == "mjcf" else ReducedPlant(self.model)
        kind = trajectory.meta.get("case", trajectory.meta.get("kind", "trajectory"))
        self.say(f"  closed loop: {controller} on the {plant} plant, {kind}")
        return simulate(p, self.controller(controller), trajectory, options or self.sim_options)

    def folder(self, name: str) -> Path:
        d = self.out / name
        d.mkdir(parents=True, exist_ok=True)
        return d

    def case_recording(self, case: str, cases: Sequence[str]) -> Path:
        """The rerun recording of ``cases`` (``case`` and the cases its figures are compared
        with: the kind's plans with and without the elastic bounds, and the mode-aware one),
        ``<out>/runs/<kind>[_mode_aware].rrd``, every run labelled by its case with its own
        desired signals: written once per context, every figure of those cases links to it."""
        kind = case.split("_")[0]
        stem = f"{kind}_mode_aware" if "mode_aware" in case else kind
        path = self.folder("runs") / f"{stem}.rrd"
        if path not in self._recordings:
            write_rrd(
                path,
                {c: (self.case_run(c), self.robot) for c in cases},
                kinematics=self.model.kinematics,
                params=self.params,
                stress=True,
                name=stem,
                own_desired=True,
            )
            self._recordings.add(path)
        return path

    def write_summary(self, folder: Path, summary: dict[str, Any]) -> Path:
        """:func:`write_summary` with this run's id."""
        return write_summary(folder, {**summary, "run_id": self.run_id})

    def quick_mark(self, fig: Any, *, planned: bool = True) -> None:
        """Mark a figure from a quick run (coarse plans, short holds) in red, bottom left;
        ``planned=False``: a figure of no time-optimal plan (figs. 5, 6: the polynomial), whose
        mark names only the short hold."""
        if self.quick:
            grid = (
                f"plans on N = {QUICK_GRID} (the paper's figures: N = {GRID}), " if planned else ""
            )
            fig.text(
                0.005,
                0.005,
                f"quick run: {grid}short hold",
                color="tab:red",
                fontsize=8,
                ha="left",
                va="bottom",
            )


def nrms(meas: FloatArray, ref: FloatArray) -> FloatArray:
    """Per-axis RMS(meas - ref) / RMS(ref - ref[0]): the difference relative to how much the
    reference signal moves (subtracting its first sample removes gravity from accelerometers)."""
    d = np.sqrt(np.mean((meas - ref) ** 2, axis=0))
    s = np.sqrt(np.mean((ref - ref[0]) ** 2, axis=0))
    return np.asarray(d / np.maximum(s, 1e-12))


def save_figure(fig: Any, path: Path, *, pdf: bool = False) -> Path:
    """Write ``path`` (PNG) and, with ``pdf``, the same figure beside it as PDF; atomically,
    and both or neither: where one cannot be written (a full disk) the other is removed."""
    outs = [("png", path)] + ([("pdf", path.with_suffix(".pdf"))] if pdf else [])
    rendered = []
    for fmt, p in outs:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=120)
        rendered.append((p, buf.getvalue()))
    plt.close(fig)
    written: list[Path] = []
    try:
        for p, data in rendered:

            def write(f: IO[bytes], data: bytes = data) -> None:
                f.write(data)

            atomic_write(p, write)
            written.append(p)
    except BaseException:
        for p in written:
            p.unlink(missing_ok=True)
        raise
    return path


def figure_layout(fig: Any) -> list[dict[str, Any]]:
    """What each panel of a figure shows, for its summary (and the tests): title, y label,
    y limits and the legend entries (its own or the figure's)."""
    shared = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    out = []
    for ax in fig.axes:
        leg = ax.get_legend()
        out.append(
            {
                "title": ax.get_title() or ax.get_title(loc="left"),
                "ylabel": ax.get_ylabel(),
                "ylim": [float(v) for v in ax.get_ylim()],
                "legend": [t.get_text() for t in leg.get_texts()] if leg else shared,
            }
        )
    return out


def figure_canvas(fig: Any) -> dict[str, Any]:
    """The figure's own title and everything drawn (partly) outside its canvas, for its summary
    and the tests: each panel with its labels and tick labels as drawn (matplotlib's tight box,
    ticks beyond the limits left out), the figure's texts and legends; a title or label cut at
    an edge shows up here with its extent in pixels."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    items: list[tuple[str, Any]] = [
        (
            f"panel {i} ({ax.get_title() or ax.get_title(loc='left') or ax.get_ylabel()})",
            ax.get_tightbbox(renderer),
        )
        for i, ax in enumerate(fig.axes)
    ]
    items += [
        (t.get_text(), t.get_window_extent(renderer))
        for t in fig.texts
        if t.get_visible() and t.get_text().strip()
    ]
    items += [("legend", leg.get_window_extent(renderer)) for leg in fig.legends]
    off = [
        {"what": what, "extent_px": [round(float(v), 1) for v in (bb.x0, bb.y0, bb.x1, bb.y1)]}
        for what, bb in items
        if bb is not None and (bb.x0 < -1 or bb.y0 < -1 or bb.x1 > W + 1 or bb.y1 > H + 1)
    ]
    return {"suptitle": fig.get_suptitle(), "size_px": [float(W), float(H)], "off_canvas": off}


def write_summary(folder: Path, summary: dict[str, Any]) -> Path:
    """``summary.json`` with what made it (:func:`flexsim.infra.provenance.provenance`)."""
    data = {**summary, "provenance": provenance()}
    return atomic_write_text(folder / "summary.json", json.dumps(jsonable(data), indent=1))

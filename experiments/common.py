"""What every experiment shares: its output folder, the standard robot and controllers, the
closed-loop runs, error measures, and atomic writing of the figure and the summary.

Each experiment writes ``<out>/<name>/<name>.png``, ``<name>.rrd`` and ``summary.json``
(headline numbers with units in the key names), all through temporary files.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from controllers.laws import ControlLaw, make_controller
from flexsim.atomic import atomic_write, atomic_write_text
from flexsim.mjcf import MjcfOptions, Robot, build_robot
from flexsim.params import RobotParams, load_params
from flexsim.path import Path as FlexPath
from flexsim.reduced import ReducedModel, build_reduced_model
from flexsim.runlog import RunLog
from flexsim.sim import MjcfPlant, ReducedPlant, SimOptions, simulate
from flexsim.trajectory import Trajectory
from planners.polynomial import polynomial_trajectory

__all__ = [
    "FIG6_DURATION",
    "Context",
    "nrms",
    "rms_norm",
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


@dataclass
class Context:
    """The standard setup of the experiments, built lazily and shared within one process."""

    out: Path
    params_path: Path | None = None
    quick: bool = False
    progress: Callable[[str], None] | None = None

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
        self.say(f"  closed loop: {controller} on the {plant} plant")
        return simulate(p, self.controller(controller), trajectory, options)

    def folder(self, name: str) -> Path:
        d = self.out / name
        d.mkdir(parents=True, exist_ok=True)
        return d


def rms_norm(e: FloatArray) -> float:
    """RMS of the Euclidean norm of e (n, 3): sqrt(mean ||e_k||^2)."""
    return float(np.sqrt(np.mean(np.sum(np.asarray(e) ** 2, axis=1))))


def nrms(meas: FloatArray, ref: FloatArray) -> FloatArray:
    """Per-axis RMS(meas - ref) / RMS(ref - ref[0]): the difference relative to how much the
    reference signal moves (subtracting its first sample removes gravity from accelerometers)."""
    d = np.sqrt(np.mean((meas - ref) ** 2, axis=0))
    s = np.sqrt(np.mean((ref - ref[0]) ** 2, axis=0))
    return np.asarray(d / np.maximum(s, 1e-12))


def save_figure(fig: Any, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return atomic_write(path, lambda f: f.write(buf.getvalue()))


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, os.PathLike):
        return str(x)
    return x


def write_summary(folder: Path, summary: dict[str, Any]) -> Path:
    return atomic_write_text(folder / "summary.json", json.dumps(_jsonable(summary), indent=1))

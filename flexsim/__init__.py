"""flexsim: a MuJoCo-based testbed for time-optimal, vibration-free motion of flexible-link robots.

The main objects are exported here (imported on first use). The core is five sub-packages, each
importing only from those below it: :mod:`flexsim.infra` (errors, atomic writes, caches, files),
:mod:`flexsim.codegen` (compiled CasADi code and its cache), :mod:`flexsim.model` (parameters,
kinematics, the reduced model of eqs. 12-16, the MJCF "real robot"), :mod:`flexsim.motion`
(paths, plan chains, trajectories, shapers) and :mod:`flexsim.sim` (the closed loop, the plants,
the run log); above them :mod:`flexsim.planners` (PCTOM / PTPTOM, eqs. 29 and 31, and the
baselines), :mod:`flexsim.controllers` (PD and the 2-DOF control of eqs. 16-20) and
:mod:`flexsim.analysis` (metrics, rerun recordings), then the mode-aware plans and the adaptation
(:mod:`flexsim.mode_aware`, :mod:`flexsim.mode_aware_family`, :mod:`flexsim.adaptive`),
:mod:`flexsim.experiments` (figures 5-18, ``reproduce``, the studies) and :mod:`flexsim.cli`.
"""

import logging
from importlib import metadata

from flexsim.infra.exports import lazy_exports

logging.getLogger(__name__).addHandler(logging.NullHandler())

try:
    __version__ = metadata.version("flexsim")
except metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

_EXPORTS = {
    "load_params": "model.params",
    "RobotParams": "model.params",
    "build_reduced_model": "model.reduced",
    "ReducedModel": "model.reduced",
    "build_robot": "model.mjcf",
    "Robot": "model.mjcf",
    "MjcfOptions": "model.mjcf",
    "SimulationUnstableError": "infra.errors",
    "Path": "motion.path",
    "Trajectory": "motion.trajectory",
    "RunLog": "sim.runlog",
    "simulate": "sim.simulation",
    "SimOptions": "sim.simulation",
    "SensorNoise": "sim.simulation",
    "MjcfPlant": "sim.plants",
    "ReducedPlant": "sim.plants",
    "case_metrics": "analysis.metrics",
    "make_shaper": "motion.shaping",
    "Shaper": "motion.shaping",
    "modes_along_path": "sim.modes",
    "write_rrd": "analysis.rerun_log",
}
__all__ = ["__version__", *_EXPORTS]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

"""flexsim: a MuJoCo-based testbed for time-optimal, vibration-free motion of flexible-link robots.

The main objects are exported here (imported on first use); the parts are subpackages:
:mod:`flexsim.planners` (PCTOM / PTPTOM, eqs. 29 and 31, and the baselines),
:mod:`flexsim.controllers` (PD and the 2-DOF control of eqs. 16-20), :mod:`flexsim.experiments`
(figures 5-18, ``reproduce``, the mismatch study). The core: :mod:`flexsim.params` (the parameter
file), :mod:`flexsim.kinematics`, :mod:`flexsim.reduced` (eqs. 12-16), :mod:`flexsim.mjcf` (the
"real robot"), :mod:`flexsim.trajectory`, :mod:`flexsim.shaping`; the simulation
:mod:`flexsim.sim` (with :mod:`flexsim.plants`, :mod:`flexsim.closed_loop`, :mod:`flexsim.handover`)
and :mod:`flexsim.modes`.
"""

import logging
from importlib import metadata

from flexsim._exports import lazy_exports

logging.getLogger(__name__).addHandler(logging.NullHandler())

try:
    __version__ = metadata.version("flexsim")
except metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

_EXPORTS = {
    "load_params": "params",
    "RobotParams": "params",
    "build_reduced_model": "reduced",
    "ReducedModel": "reduced",
    "build_robot": "mjcf",
    "Robot": "mjcf",
    "MjcfOptions": "mjcf",
    "SimulationUnstableError": "mjcf",
    "Path": "path",
    "Trajectory": "trajectory",
    "RunLog": "runlog",
    "simulate": "sim",
    "SimOptions": "sim",
    "SensorNoise": "sim",
    "MjcfPlant": "plants",
    "ReducedPlant": "plants",
    "case_metrics": "metrics",
    "make_shaper": "shaping",
    "Shaper": "shaping",
    "modes_along_path": "modes",
    "write_rrd": "rerun_log",
}
__all__ = ["__version__", *_EXPORTS]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

"""Types of the lazy exports of :mod:`flexsim` (tests/test_stubs.py)."""

from flexsim.analysis.metrics import case_metrics as case_metrics
from flexsim.analysis.rerun_log import write_rrd as write_rrd
from flexsim.infra.errors import SimulationUnstableError as SimulationUnstableError
from flexsim.model.mjcf import MjcfOptions as MjcfOptions
from flexsim.model.mjcf import Robot as Robot
from flexsim.model.mjcf import build_robot as build_robot
from flexsim.model.params import RobotParams as RobotParams
from flexsim.model.params import load_params as load_params
from flexsim.model.reduced import ReducedModel as ReducedModel
from flexsim.model.reduced import build_reduced_model as build_reduced_model
from flexsim.motion.path import Path as Path
from flexsim.motion.shaping import Shaper as Shaper
from flexsim.motion.shaping import make_shaper as make_shaper
from flexsim.motion.trajectory import Trajectory as Trajectory
from flexsim.sim.modes import modes_along_path as modes_along_path
from flexsim.sim.plants import MjcfPlant as MjcfPlant
from flexsim.sim.plants import ReducedPlant as ReducedPlant
from flexsim.sim.runlog import RunLog as RunLog
from flexsim.sim.simulation import SensorNoise as SensorNoise
from flexsim.sim.simulation import SimOptions as SimOptions
from flexsim.sim.simulation import simulate as simulate

__version__: str
__all__: list[str]

"""Types of the lazy exports of :mod:`flexsim` (tests/test_stubs.py)."""

from flexsim.metrics import case_metrics as case_metrics
from flexsim.mjcf import MjcfOptions as MjcfOptions
from flexsim.mjcf import Robot as Robot
from flexsim.mjcf import SimulationUnstableError as SimulationUnstableError
from flexsim.mjcf import build_robot as build_robot
from flexsim.modes import modes_along_path as modes_along_path
from flexsim.params import RobotParams as RobotParams
from flexsim.params import load_params as load_params
from flexsim.path import Path as Path
from flexsim.plants import MjcfPlant as MjcfPlant
from flexsim.plants import ReducedPlant as ReducedPlant
from flexsim.reduced import ReducedModel as ReducedModel
from flexsim.reduced import build_reduced_model as build_reduced_model
from flexsim.rerun_log import write_rrd as write_rrd
from flexsim.runlog import RunLog as RunLog
from flexsim.shaping import Shaper as Shaper
from flexsim.shaping import make_shaper as make_shaper
from flexsim.sim import SensorNoise as SensorNoise
from flexsim.sim import SimOptions as SimOptions
from flexsim.sim import simulate as simulate
from flexsim.trajectory import Trajectory as Trajectory

__version__: str
__all__: list[str]

"""Types of the lazy exports of :mod:`flexsim.controllers` (tests/test_stubs.py)."""

from flexsim.controllers.gains import Gains as Gains
from flexsim.controllers.gains import design_gains as design_gains
from flexsim.controllers.laws import CONTROLLERS as CONTROLLERS
from flexsim.controllers.laws import ControlLaw as ControlLaw
from flexsim.controllers.laws import make_controller as make_controller

__all__: list[str]

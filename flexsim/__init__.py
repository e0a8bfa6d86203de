"""flexsim: a MuJoCo-based testbed for time-optimal, vibration-free motion of flexible-link robots.

Modules: :mod:`flexsim.params` (parameter file), :mod:`flexsim.kinematics` (FK / IK),
:mod:`flexsim.reduced` (eqs. 12-16), :mod:`flexsim.path` (eq. 24), :mod:`flexsim.trajectory`.
"""

import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())

__version__ = "0.1.0"

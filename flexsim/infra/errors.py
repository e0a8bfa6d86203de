"""The errors the library raises on purpose: one hierarchy under :class:`FlexsimError`.

The ``flexsim`` command exits with the class's ``exit_code`` (:func:`flexsim.cli.exit_code`)
and one line; any other exception is a bug: exit 1, its traceback under ``-v``. Each error is
also the built-in exception a caller would catch without knowing this module (a bad value is a
``ValueError``, a failed solve a ``RuntimeError``), so ``except ValueError`` keeps working.
The errors of one kind of file or study live with it (``ParameterError`` in
:mod:`flexsim.model.params`, ``TrajectoryFileError`` in :mod:`flexsim.motion.trajectory`, ...), all
:class:`InputError`.
"""

from __future__ import annotations

__all__ = [
    "FlexsimError",
    "InfeasibleProblemError",
    "InputError",
    "MissingExtraError",
    "PlanningError",
    "SimulationUnstableError",
]


class FlexsimError(Exception):
    """An error the library raises on purpose; ``exit_code`` is the command's."""

    exit_code = 1


class InputError(FlexsimError, ValueError):
    """Bad input: the message names the value, file or option and what would be valid."""

    exit_code = 2


class MissingExtraError(FlexsimError, RuntimeError):
    """A feature needs a package of an optional extra that is not installed."""

    exit_code = 2


class PlanningError(FlexsimError, RuntimeError):
    """A plan could not be made: IPOPT did not converge (the message names its status, the
    iterations and the most violated constraint; ``status`` is the
    :class:`flexsim.planners.problem.SolveStatus`)."""

    exit_code = 3

    def __init__(self, message: str, status: object = None) -> None:
        super().__init__(message)
        self.status = status


class InfeasibleProblemError(PlanningError, ValueError):
    """The bounds cannot be met (e.g. a bound below the static gravity torque somewhere)."""


class SimulationUnstableError(FlexsimError, RuntimeError):
    """The physics diverged: the message names the simulation time and the joint."""

    exit_code = 4

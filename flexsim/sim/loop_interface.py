"""What crosses the boundary between a controller and the simulator (and the C loop between them):
the :class:`Controller` protocol and the named layouts of every vector.

Per cycle (:mod:`flexsim.sim.simulation`) the plant's sensors give a :data:`SAMPLE`; the controller
reads its first part, the :data:`MEASUREMENT` (delayed, with noise), with a :data:`REFERENCE` row
and its :data:`GAINS`, and returns the motor command and a :data:`CONTROL_LOG` row. The C loop of
:mod:`flexsim.sim.fastloop` reads the same layouts as ``#define`` constants
(:meth:`Layout.c_defines`), so no index is written twice.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import casadi as ca

    from flexsim.codegen.library import BoundFunction
    from flexsim.model.reduced import ReducedModel

__all__ = [
    "CONTROL_LOG",
    "GAINS",
    "MEASUREMENT",
    "REFERENCE",
    "SAMPLE",
    "Controller",
    "Layout",
    "c_defines",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Layout:
    """A vector made of named 3-vectors (or other sizes), in order."""

    name: str
    fields: tuple[tuple[str, int], ...]

    @cached_property
    def slices(self) -> dict[str, slice]:
        out, k = {}, 0
        for f, n in self.fields:
            out[f] = slice(k, k + n)
            k += n
        return out

    @property
    def size(self) -> int:
        return sum(n for _, n in self.fields)

    def __getitem__(self, field: str) -> slice:
        return self.slices[field]

    def c_defines(self) -> str:
        """``#define FLEXSIM_<NAME>_SIZE`` and ``FLEXSIM_<NAME>_<FIELD>`` (its offset) lines."""
        p = f"FLEXSIM_{self.name.upper()}"
        lines = [f"#define {p}_SIZE {self.size}"]
        lines += [f"#define {p}_{f.upper()} {s.start}" for f, s in self.slices.items()]
        return "\n".join(lines) + "\n"


#: the sensors of a plant at one cycle, link side; accelerometers in their sensor frames with
#: gravity (they read +g at rest): the MJCF robot's sensordata in this order
SAMPLE = Layout(
    "sample", (("q_M", 3), ("dq_M", 3), ("a1", 3), ("a2", 3), ("gyro1", 3), ("gyro2", 3))
)
#: what the controller reads of a sample (the gyros are logged, not used)
MEASUREMENT = Layout("measurement", SAMPLE.fields[:4])
#: a reference row: motor angle and speed, joint torque and its rate, the feed-forward (link side)
REFERENCE = Layout(
    "reference", (("q_ref", 3), ("dq_ref", 3), ("Q_A_ref", 3), ("dQ_A_ref", 3), ("u_ref", 3))
)
#: the diagonal gains of eq. (17)
#: the controller's runtime parameters: the gains of eq. (17) and the lumped masses m_2, m_3 of
#: eq. (20), so a re-armed controller (another payload) runs the same compiled code
GAINS = Layout("gains", (("K_PM", 3), ("K_DM", 3), ("K_PQ", 3), ("K_DQ", 3), ("masses", 2)))
#: what the controller logs per cycle
CONTROL_LOG = Layout("control_log", (("u_motor", 3), ("Q_A_est", 3), ("dQ_A_est", 3)))


def c_defines() -> str:
    """Every layout's ``#define`` lines (for the C loop)."""
    return "".join(lay.c_defines() for lay in (SAMPLE, MEASUREMENT, REFERENCE, GAINS, CONTROL_LOG))


class Controller(Protocol):
    """What :func:`flexsim.sim.simulation.simulate` and :mod:`flexsim.sim.modes` need of a control
    law (:class:`flexsim.controllers.laws.ControlLaw` is one).

    ``step_function`` is the per-cycle step as a CasADi function
    (MEASUREMENT, REFERENCE, GAINS, filter state) -> (u_motor, CONTROL_LOG, next filter state)."""

    @property
    def name(self) -> str: ...

    @property
    def model(self) -> ReducedModel: ...

    @property
    def step_function(self) -> ca.Function: ...

    def bound_step(self) -> BoundFunction:
        """The compiled step with its own buffers."""
        ...

    def gain_vector(self) -> FloatArray:
        """The gains in the :data:`GAINS` layout."""
        ...

    def filter_state(self, Q_A0: FloatArray) -> FloatArray:
        """The filter state at rest with the estimate held at ``Q_A0``."""
        ...

    def references(self, z: FloatArray, flat: dict[str, FloatArray]) -> FloatArray:
        """Reference rows (n, REFERENCE.size) of the desired flat output z (5, n, 3)."""
        ...

    def feedforward(self, z: FloatArray, flat: dict[str, FloatArray]) -> FloatArray:
        """The feed-forward column (n, 3) of :meth:`references`."""
        ...

    def describe(self) -> dict[str, object]: ...

"""The control loop of :func:`flexsim.sim.simulation.simulate`: a controller's compiled step
against a plant, cycle by cycle, fed by reference rows and a gain schedule.

Per control cycle k (t_k = k T, T = 400 us) the controller gets the sample taken at t_(k-d)
(d = sensor delay in cycles, default 1) plus optional seeded noise, the reference row at t_k and
the gain row of cycle k, and computes the drive command u_k, which the plant holds over
[t_k, t_(k+1)) (:mod:`flexsim.sim.plants`). The rows are arrays the loop reads as it goes, so an
adaptation in the settle phase (:mod:`flexsim.sim.handover`) takes over by writing the rows of the
cycles still to run: the C loop (:mod:`flexsim.sim.fastloop`) runs the blend as it runs the rest.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray

from flexsim.model.kinematics import Kinematics
from flexsim.motion.trajectory import Trajectory, TrajectoryFileError
from flexsim.sim.fastloop import LoopInputs
from flexsim.sim.loop_interface import CONTROL_LOG, GAINS, MEASUREMENT, REFERENCE, Controller
from flexsim.sim.plants import CHECK_EVERY, Plant

__all__ = ["ClosedLoop", "motion_cycles", "reference_rows"]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())
FloatArray = NDArray[np.float64]
N_MEASUREMENT = MEASUREMENT.size


def motion_cycles(duration: float, cycle: float) -> int:
    """The control cycles of a motion of ``duration`` seconds, both ends included."""
    return math.ceil(duration / cycle - 1e-9) + 1


def reference_rows(
    law: Controller,
    trajectory: Trajectory,
    t: FloatArray,
    *,
    cycle: float,
    delay: int,
    midpoint_feedforward: bool,
    delay_matched: bool,
) -> tuple[FloatArray, FloatArray, dict[str, FloatArray]]:
    """The :data:`REFERENCE` rows of ``law`` along ``trajectory`` at the cycle times t (from the
    start of the motion), with the flat output z and its flat map (eqs. 15-16).

    ``midpoint_feedforward``: the feed-forward at the middle of each cycle (the drive holds u_k
    over [t_k, t_k + T), T = ``cycle``); ``delay_matched``: the feedback part delayed by
    ``delay`` cycles like the samples (:class:`flexsim.sim.simulation.SimOptions`)."""
    model = law.model
    kin: Kinematics | None = model.kinematics
    try:
        trajectory.check_chain(kin)
    except TrajectoryFileError as e:  # a PCTOM plan for other link lengths: use its samples
        log.warning("%s; between the samples the trajectory is interpolated", e)
        kin = None
    z = trajectory.flat_output_at(t + trajectory.t[0], kinematics=kin)
    flat = model.flat_outputs(z)
    R = law.references(z, flat)
    if midpoint_feedforward:
        # the drive holds u_k over [t_k, t_k + T): its best constant is the mean of u_ref
        # there, which is u_ref(t_k + T/2) to O(T^2); at t_k it would lag by half a cycle
        zm = trajectory.flat_output_at(t + 0.5 * cycle + trajectory.t[0], kinematics=kin)
        R[:, REFERENCE["u_ref"]] = law.feedforward(zm, model.flat_outputs(zm))
    if delay_matched and delay > 0:
        # feedback compares the sample from t_(k-d) with the reference at t_(k-d), so a perfectly
        # tracked motion gives zero error; the feed-forward u_ref stays the current one
        fb = REFERENCE["u_ref"].start  # the feedback part comes before the feed-forward
        R = np.concatenate(
            [np.vstack([np.repeat(R[:1, :fb], delay, 0), R[:-delay, :fb]]), R[:, fb:]], axis=1
        )
    return np.ascontiguousarray(R), z, flat


class ClosedLoop:
    """``law``'s compiled step against ``plant`` over ``len(references)`` cycles.

    ``references`` (n, REFERENCE) and ``gains`` (n, GAINS) are the rows each cycle reads; they
    are the loop's own arrays (the C loop points at them), so rows not yet run may be written
    between two :meth:`run` calls. ``noise`` (n, MEASUREMENT) or None is added to each sample
    the controller receives; ``delay`` is the sensor delay in cycles. With ``compiled`` the
    plant's loop in C runs where it offers one (identical results). After construction the plant
    is at its static equilibrium with the motors at the first reference, the controller's
    filter at rest there."""

    def __init__(
        self,
        plant: Plant,
        law: Controller,
        references: FloatArray,
        gains: FloatArray,
        noise: FloatArray | None,
        delay: int,
        *,
        compiled: bool,
    ) -> None:
        n = len(references)
        if gains.shape != (n, GAINS.size):
            raise ValueError(f"gains must have shape ({n}, {GAINS.size}), got {gains.shape}")
        self.plant, self.delay = plant, delay
        self.references = references
        self.gains = gains
        self.noise = noise
        self.step = step = law.bound_step()
        y_in, r_in, g_in, xf_in = step.inputs
        g_in[:] = gains[0]
        self.y0 = y0 = plant.start(n, references[0, 0:3])
        y_in[:] = y0[:N_MEASUREMENT]
        r_in[:] = references[0]
        step()
        xf_in[:] = law.filter_state(step.outputs[1][CONTROL_LOG["Q_A_est"]])
        step.bind_output(0, plant.ctrl)  # the command goes straight into the plant
        #: the controller's log, (n, CONTROL_LOG)
        self.log = np.zeros((n, CONTROL_LOG.size))
        self.cycles = None
        if compiled and law.model.compiled:
            io = LoopInputs(
                delay, references, gains, noise, y0, step.inputs, step.outputs, self.log
            )
            self.cycles = plant.compiled_loop(law.step_function, io)

    @property
    def compiled(self) -> bool:
        """Whether the cycles run in C."""
        return self.cycles is not None

    def run(self, k_start: int, k_end: int) -> None:
        """Cycles [k_start, k_end); the plant checked for divergence every :data:`CHECK_EVERY`.

        Raises:
            SimulationUnstableError: the plant diverged."""
        plant = self.plant
        if self.cycles is not None:  # the same loop in C (flexsim.sim.fastloop; identical results)
            for k0 in range(k_start, k_end, CHECK_EVERY):
                k1 = min(k0 + CHECK_EVERY, k_end)
                self.cycles(k0, k1)
                plant.check(k1)
            return
        step, d, noise = self.step, self.delay, self.noise
        y_in, r_in, g_in, xf_in = step.inputs
        log_out, xf_out = step.outputs[1], step.outputs[2]
        S, R, G, L, y0 = plant.samples, self.references, self.gains, self.log, self.y0
        for k in range(k_start, k_end):
            if d == 0:
                y_in[:] = plant.presample()[:N_MEASUREMENT]
            elif k >= d:
                y_in[:] = S[k - d, :N_MEASUREMENT]
            else:
                y_in[:] = y0[:N_MEASUREMENT]
            if noise is not None:
                y_in[:] += noise[k]
            r_in[:] = R[k]
            g_in[:] = G[k]
            step()
            xf_in[:] = xf_out
            L[k] = log_out
            plant.step(k)
            if k % CHECK_EVERY == CHECK_EVERY - 1:
                plant.check(k + 1)

"""Controllers: PD, flatness-based feed-forward and the 2-DOF feedback of eq. (17).

* :mod:`flexsim.controllers.laws` the PD baseline and the AC law (16)-(18), compiled per-cycle
  step;
* :mod:`flexsim.controllers.estimator` the accelerometer-based Q_A estimate of eq. (20);
* :mod:`flexsim.controllers.filters` the causal filter for dQ_A/dt;
* :mod:`flexsim.controllers.gains` diagonal gains by a stated rule.
"""

from flexsim.infra.exports import lazy_exports

_EXPORTS = {
    "CONTROLLERS": "laws",
    "ControlLaw": "laws",
    "make_controller": "laws",
    "Gains": "gains",
    "design_gains": "gains",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

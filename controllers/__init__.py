"""Controllers: PD, flatness-based feed-forward and the 2-DOF feedback of eq. (17).

* :mod:`controllers.laws` the PD baseline and the AC law (16)-(18), compiled per-cycle step;
* :mod:`controllers.estimator` the accelerometer-based Q_A estimate of eq. (20);
* :mod:`controllers.filters` the causal filter for dQ_A/dt;
* :mod:`controllers.gains` diagonal gains by a stated rule.
"""

"""Name -> experiment: every experiment module has ``NAME`` and ``run(ctx) -> summary``."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from flexsim.experiments.common import Context
from flexsim.infra.errors import InputError

__all__ = ["EXPERIMENTS", "MODE_AWARE_MODULES", "MODULES", "run_experiment"]

#: the experiment modules, one per paper figure, in the paper's order
MODULES = (
    "fig05_model_verification",
    "fig06_control",
    "fig07_path",
    "fig08_ptptom_acc_elastic",
    "fig09_ptptom_acc_none",
    "fig10_pctom_acc_elastic",
    "fig11_pctom_acc_none",
    "fig12_ptptom_torque_elastic",
    "fig13_ptptom_torque_none",
    "fig14_pctom_torque_elastic",
    "fig15_pctom_torque_none",
    "fig16_bending_stress_none",
    "fig17_bending_stress_elastic",
)
#: the mode-aware plans' figures of the kind of figs. 8-15 (:mod:`flexsim.mode_aware`)
MODE_AWARE_MODULES = (
    "fig08ma_ptptom_acc_mode_aware",
    "fig10ma_pctom_acc_mode_aware",
    "fig12ma_ptptom_torque_mode_aware",
    "fig14ma_pctom_torque_mode_aware",
)
#: the short names (fig05 ... fig17, fig08ma ... fig14ma)
EXPERIMENTS = tuple(m.split("_")[0] for m in MODULES + MODE_AWARE_MODULES)


def _runner(name: str) -> Callable[[Context], dict[str, Any]]:
    every = MODULES + MODE_AWARE_MODULES
    long = {m.split("_")[0]: m for m in every}.get(name, name)
    if long not in every:
        raise InputError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")
    mod = importlib.import_module(f"flexsim.experiments.{long}")
    run: Callable[[Context], dict[str, Any]] = mod.run
    return run


def run_experiment(name: str, ctx: Context) -> dict[str, Any]:
    """Run one experiment by name (``fig05`` or its long name ``fig05_model_verification``;
    ``fig08ma`` ... for the mode-aware plans).

    Raises:
        ValueError: an unknown name (lists the valid ones)."""
    run = _runner(name)
    ctx.say(f"experiment {name}")
    return run(ctx)

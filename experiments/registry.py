"""Name -> experiment: every experiment module has ``NAME`` and ``run(ctx) -> summary``."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from experiments.common import Context

__all__ = ["EXPERIMENTS", "MODULES", "run_experiment"]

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
#: the short names (fig05 ... fig17)
EXPERIMENTS = tuple(m.split("_")[0] for m in MODULES)


def _runner(name: str) -> Callable[[Context], dict[str, Any]]:
    long = {m.split("_")[0]: m for m in MODULES}.get(name, name)
    if long not in MODULES:
        raise ValueError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")
    mod = importlib.import_module(f"experiments.{long}")
    run: Callable[[Context], dict[str, Any]] = mod.run
    return run


def run_experiment(name: str, ctx: Context) -> dict[str, Any]:
    """Run one experiment by name (``fig05`` or its long name ``fig05_model_verification``).

    Raises:
        ValueError: an unknown name (lists the valid ones)."""
    run = _runner(name)
    ctx.say(f"experiment {name}")
    return run(ctx)

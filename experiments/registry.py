"""Name -> experiment: every experiment module has ``NAME`` and ``run(ctx) -> summary``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from experiments.common import Context

__all__ = ["EXPERIMENTS", "run_experiment"]


def _load() -> dict[str, Callable[[Context], dict[str, Any]]]:
    from experiments import fig05_model_verification, fig06_control

    mods = (fig05_model_verification, fig06_control)
    out: dict[str, Callable[[Context], dict[str, Any]]] = {}
    for m in mods:
        out[m.NAME] = m.run
        out[m.NAME.split("_")[0]] = m.run  # short name, e.g. fig05
    return out


EXPERIMENTS = ("fig05", "fig06")


def run_experiment(name: str, ctx: Context) -> dict[str, Any]:
    """Run one experiment by name (``fig05`` or its long name).

    Raises:
        ValueError: an unknown name (lists the valid ones)."""
    table = _load()
    if name not in table:
        raise ValueError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")
    ctx.say(f"experiment {name}")
    return table[name](ctx)

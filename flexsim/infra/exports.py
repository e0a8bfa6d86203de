"""Lazy package exports (``from flexsim import simulate`` imports :mod:`flexsim.sim.simulation`
only then, so importing the package and starting the command line stay cheap) and the optional
extras."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

from flexsim.infra.errors import MissingExtraError

__all__ = ["MissingExtraError", "lazy_exports", "require"]


def require(module: str, extra: str, what: str) -> Any:
    """``import module``, or :class:`MissingExtraError` naming the extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(
            f"{what} needs the package {module!r} of the {extra!r} extra: "
            f"pip install 'flexsim[{extra}]'"
        ) from None


def lazy_exports(
    package: str, names: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` exporting each name from its module (a name
    relative to the package, ``"sim"`` for ``package.sim``)."""

    def getattr_(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{names[name]}"), name)

    def dir_() -> list[str]:
        return sorted(names)

    return getattr_, dir_

"""Printing results: typed JSON (numbers as numbers, arrays as lists, a units map) and text."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

from flexsim.infra.atomic import jsonable

__all__ = ["print_json", "typed", "vec"]


def typed(data: Any) -> Any:
    """``data`` as JSON types: arrays as lists, numpy scalars as numbers, NaN and inf as null."""
    x = jsonable(data)
    if isinstance(x, dict):
        return {k: typed(v) for k, v in x.items()}
    if isinstance(x, list):
        return [typed(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def print_json(data: Any, *, units: dict[str, str] | None = None) -> None:
    """Print ``data`` (a mapping or a list) as indented JSON; ``units`` (key -> SI unit of the
    keys that carry no unit in their name) goes in as ``"units"``."""
    out = typed(data)
    if units is not None and isinstance(out, dict):
        out["units"] = units
    print(json.dumps(out, indent=1, allow_nan=False))


def vec(v: Sequence[float] | Any, fmt: str = ".3f") -> str:
    """A vector as space-separated numbers."""
    return " ".join(format(float(x), fmt) for x in v)

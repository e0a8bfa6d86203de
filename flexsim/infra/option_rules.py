"""The rules between options that no single option's own check can see, in one table the
``flexsim`` command and the library share: an option that means something only beside another,
or two that exclude each other.

Each rule names its options by the library's names, which are the command line's with ``-``
for ``_`` (``adapt_margin`` is ``--adapt-margin``); :func:`check_options` raises the rule's
message in the caller's spelling. A value counts as given when it is not None, False, 0 or
empty; ``(name, value)`` in a rule means that option with that value.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from flexsim.infra.errors import InputError

__all__ = ["RULES", "OptionRule", "check_options"]

Condition = str | tuple[str, Any]


@dataclass(frozen=True)
class OptionRule:
    """``option``, when given, needs one of ``needs`` (empty: none needed) and none of
    ``excludes``; ``why`` says what the option is for (the error's reason)."""

    option: str
    why: str
    needs: tuple[Condition, ...] = ()
    excludes: tuple[Condition, ...] = ()
    #: a command line that breaks the rule (the tests run each one and expect exit 2)
    example: tuple[str, ...] = ()


#: every rule between options; the commands check their arguments against it before any work,
#: the library its options where they meet
RULES: tuple[OptionRule, ...] = (
    OptionRule(
        "adapt_margin",
        "the margin of an adaptive run or study",
        needs=("adaptive",),
        example=(
            "simulate",
            "{traj}",
            "--controller",
            "ac",
            "--out",
            "{dir}/r.npz",
            "--adapt-margin",
            "0.05",
        ),
    ),
    OptionRule(
        "shaper_band",
        "the band of the SI shaper",
        needs=("mode_aware", ("shaper", "si")),
        example=("plan", "pctom", "--grid", "20", "--shaper-band", "0.1", "--out", "{dir}/p.npz"),
    ),
    OptionRule(
        "wall_tolerance",
        "the wall the tube-corner bound holds for",
        needs=("mode_aware", "sigma_corner"),
        example=(
            "plan",
            "ptptom",
            "--grid",
            "20",
            "--wall-tolerance",
            "0.1",
            "--out",
            "{dir}/p.npz",
        ),
    ),
    OptionRule(
        "payload",
        "a change of the simulated MJCF robot only (a payload in a parameter file, "
        "--params with payload.mass, changes the reduced model too)",
        excludes=(("plant", "reduced"),),
        example=(
            "simulate",
            "{traj}",
            "--controller",
            "ac",
            "--plant",
            "reduced",
            "--payload",
            "2",
            "--out",
            "{dir}/r.npz",
        ),
    ),
)


def _given(value: Any) -> bool:
    return value is not None and value is not False and value != 0 and value != ()


def _holds(cond: Condition, values: Mapping[str, Any]) -> bool:
    if isinstance(cond, tuple):
        name, want = cond
        return bool(values.get(name) == want)
    return _given(values.get(cond))


#: names whose spelling is not ``--name`` / ``name``: (command line, library)
SPELLING = {
    "sigma_corner": ("--limit sigma_corner=FRACTION", "limits['sigma_corner']"),
    "mode_aware": ("--mode-aware", "the mode-aware options (flexsim.mode_aware)"),
}


def _spell(cond: Condition, cli: bool) -> str:
    name, want = (cond, None) if isinstance(cond, str) else cond
    flag = f"--{name.replace('_', '-')}" if cli else name
    flag = SPELLING.get(name, (flag, flag))[0 if cli else 1]
    if want is None:
        return flag
    return f"{flag} {want}" if cli else f"{flag}={want!r}"


def check_options(
    values: Mapping[str, Any], *, cli: bool = False, rules: Sequence[OptionRule] = RULES
) -> None:
    """Every rule of ``rules`` whose option is among ``values`` and given, checked.

    Raises:
        ValueError: the first rule broken, naming the option (``--name`` with ``cli``), what it
            is for and what it needs or excludes."""
    for r in rules:
        if r.option not in values or not _given(values[r.option]):
            continue
        me = _spell(r.option, cli)
        if r.needs and not any(_holds(c, values) for c in r.needs):
            need = " or ".join(_spell(c, cli) for c in r.needs)
            raise InputError(f"{me} {values[r.option]} is {r.why}: give {need} too")
        bad = [c for c in r.excludes if _holds(c, values)]
        if bad:
            raise InputError(f"{me} is {r.why}; it does not go with {_spell(bad[0], cli)}")

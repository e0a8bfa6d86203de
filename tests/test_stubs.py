"""The packages' lazy exports resolve and are typed: each package with ``_EXPORTS`` has an
``__init__.pyi`` that imports every exported name from its module (so ``from flexsim import
simulate`` has the function's type, not ``Any``); :func:`write` generates them."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGES = ("flexsim", "flexsim.planners", "flexsim.controllers", "flexsim.experiments")


def _exports(package: str) -> dict[str, str]:
    exports: dict[str, str] = importlib.import_module(package)._EXPORTS
    return exports


def _stub_path(package: str) -> Path:
    init = importlib.import_module(package).__file__
    assert init is not None
    return Path(init).with_suffix(".pyi")


def stub(package: str) -> str:
    """The ``__init__.pyi`` of ``package``: its exports, and for ``flexsim`` its version."""
    exports = _exports(package)
    lines = [f'"""Types of the lazy exports of :mod:`{package}` (tests/test_stubs.py)."""', ""]
    for name, module in sorted(exports.items(), key=lambda kv: (kv[1], kv[0])):
        lines.append(f"from {package}.{module} import {name} as {name}")
    lines.append("")
    if package == "flexsim":
        lines.append("__version__: str")
    lines.append("__all__: list[str]")
    return "\n".join(lines) + "\n"


def write() -> None:
    """Write every package's stub, then lay it out as ruff does (after changing an
    ``_EXPORTS``): ``python -c 'from tests.test_stubs import write; write()'``."""
    for package in PACKAGES:
        _stub_path(package).write_text(stub(package))
    paths = [str(_stub_path(p)) for p in PACKAGES]
    subprocess.run([sys.executable, "-m", "ruff", "check", "--fix", "-q", *paths], check=False)
    subprocess.run([sys.executable, "-m", "ruff", "format", "-q", *paths], check=True)


def _stubbed(package: str) -> dict[str, str]:
    """name -> module (relative to the package) of what the stub imports."""
    out = {}
    for node in ast.parse(_stub_path(package).read_text()).body:
        if isinstance(node, ast.ImportFrom):
            assert node.module is not None and node.module.startswith(f"{package}.")
            for alias in node.names:
                assert alias.asname == alias.name  # a re-export
                out[alias.name] = node.module.removeprefix(f"{package}.")
    return out


@pytest.mark.parametrize("package", PACKAGES)
def test_each_package_stub_lists_its_exports(package: str) -> None:
    assert _stubbed(package) == _exports(package), f"{_stub_path(package)}: run {write.__doc__}"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_lazy_export_resolves(package: str) -> None:
    """Each name is its module's, whatever was imported before: a name that is also a
    submodule's would be the submodule once that is imported (the import system sets it)."""
    mod = importlib.import_module(package)
    for name, module in _exports(package).items():
        assert importlib.util.find_spec(f"{package}.{name}") is None, (package, name)
        obj = getattr(mod, name)
        where = importlib.import_module(f"{package}.{module}")
        assert obj is getattr(where, name), (package, name)

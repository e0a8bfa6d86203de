"""The repository's layout and the package's: the top-level planners/, controllers/,
experiments/ and models/ are flexsim.planners, ... through ``[tool.setuptools.package-dir]``
(no links, so a checkout without symlink support works), and the package list in
``pyproject.toml`` holds every package folder."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
MAPPED: dict[str, str] = SETUPTOOLS["package-dir"]


def _folder(package: str) -> Path:
    return ROOT / MAPPED.get(package, package.replace(".", "/"))


def test_the_package_list_holds_every_package_folder() -> None:
    found = set()
    for package in ("flexsim", *MAPPED):
        top = _folder(package)
        for init in top.rglob("__init__.py"):
            if "__pycache__" not in init.parts:
                rel = init.parent.relative_to(top).parts
                found.add(".".join((package, *rel)))
    assert found == set(SETUPTOOLS["packages"])


def test_no_file_of_the_checkout_is_a_link() -> None:
    """git records a symbolic link as mode 120000."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "--stage"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    links = [line.split("\t")[-1] for line in out.splitlines() if line.startswith("120000")]
    assert links == []


@pytest.mark.parametrize("package", sorted(MAPPED))
def test_each_part_is_imported_from_its_folder(package: str) -> None:
    """In a checkout (the editable install) ``flexsim.planners`` is the top-level planners/; in
    an installed wheel it is below the installed flexsim/."""
    flexsim = importlib.util.find_spec("flexsim")
    spec = importlib.util.find_spec(package)
    assert flexsim is not None and flexsim.origin is not None
    assert spec is not None and spec.submodule_search_locations is not None
    where = Path(next(iter(spec.submodule_search_locations))).resolve()
    if Path(flexsim.origin).resolve().is_relative_to(ROOT):
        assert where == _folder(package).resolve()
    else:
        assert where == Path(flexsim.origin).resolve().parent / package.split(".")[-1]


def test_reading_a_run_log_imports_neither_casadi_nor_mujoco() -> None:
    """The run log is a file format: a tool that reads one needs numpy, not the models."""
    code = (
        "import sys, flexsim.sim.runlog\n"
        "heavy = [m for m in ('casadi', 'mujoco') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)

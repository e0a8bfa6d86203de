"""The cache keys of compiled code and planned trajectories cover every source file they depend
on (flexsim.codegen.library.source_closure): each module of the closure, its code edited in a
temporary copy of the package, changes the key; a module outside it does not, nor a comment or
docstring."""

from __future__ import annotations

import importlib.util
import shutil
import tomllib
from pathlib import Path

import pytest

from flexsim.codegen import library as codegen
from flexsim.codegen.library import source_closure, source_digest

POINT_ROWS = ("flexsim.planners.points", "flexsim.planners.problems")
PLANS = ("flexsim.planners.cases",)
PACKAGES = tomllib.loads((Path(__file__).parent.parent / "pyproject.toml").read_text())["tool"][
    "setuptools"
]["packages"]


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the installed ``flexsim`` packages laid out as in the wheel
    (``flexsim/planners/...``), wherever the import system finds each, to edit."""
    root = tmp_path_factory.mktemp("src")
    for package in PACKAGES:
        spec = importlib.util.find_spec(package)
        assert spec is not None and spec.submodule_search_locations, package
        src = Path(next(iter(spec.submodule_search_locations)))
        dst = root.joinpath(*package.split("."))
        dst.mkdir(parents=True, exist_ok=True)
        for f in src.glob("*.py"):
            shutil.copy2(f, dst / f.name)
    return root


def _rel(root: Path, files: list[Path]) -> set[str]:
    return {f.relative_to(root).as_posix() for f in files}


def test_closures_hold_what_the_cached_objects_are_built_from(tree: Path) -> None:
    rows = _rel(tree, source_closure(*POINT_ROWS, root=tree))
    # the flatness map and the chain rule (flexsim.model.symbolic), the model and the path
    for f in (
        "flexsim/__init__.py",
        "flexsim/planners/__init__.py",
        "flexsim/model/symbolic.py",
        "flexsim/model/reduced.py",
        "flexsim/model/kinematics.py",
        "flexsim/motion/path.py",
        "flexsim/model/params.py",
        "flexsim/codegen/library.py",
        "flexsim/planners/points.py",
        "flexsim/planners/problems.py",
    ):
        assert f in rows, f
    # the NLP around the rows is not part of the compiled code
    assert "flexsim/planners/nlp.py" not in rows
    plans = _rel(tree, source_closure(*PLANS, root=tree))
    assert rows <= plans
    for f in (
        "flexsim/planners/nlp.py",
        "flexsim/planners/solve.py",
        "flexsim/planners/stages.py",
        "flexsim/planners/transcription.py",
        "flexsim/motion/trajectory.py",
    ):
        assert f in plans, f
    assert not any(f.startswith("flexsim/experiments/") for f in plans)


@pytest.mark.parametrize("modules", [POINT_ROWS, PLANS], ids=["point rows", "plans"])
def test_the_key_is_the_same_in_every_layout(tree: Path, modules: tuple[str, ...]) -> None:
    """The packages where the import system finds them (a checkout's planners/, ...) and laid
    out as in the wheel give one key: a file counts by its path in the package."""
    here, staged = source_closure(*modules), source_closure(*modules, root=tree)
    assert len(here) == len(staged) > 10
    assert sorted(f.read_bytes() for f in here) == sorted(f.read_bytes() for f in staged)
    assert source_digest(*modules) == source_digest(*modules, root=tree)


@pytest.mark.parametrize("modules", [POINT_ROWS, PLANS], ids=["point rows", "plans"])
def test_every_file_of_the_closure_changes_the_key(tree: Path, modules: tuple[str, ...]) -> None:
    base = source_digest(*modules, root=tree)
    files = source_closure(*modules, root=tree)
    assert len(files) > 10
    for f in files:
        original = f.read_bytes()
        f.write_bytes(original + b"\n_EDITED = 1\n")
        try:
            assert source_digest(*modules, root=tree) != base, f
        finally:
            f.write_bytes(original)
        # a comment or a changed docstring is not code
        if original.startswith(b'"""'):
            body = original.split(b'"""', 2)[-1]
            edited = b'"""another docstring"""\n# a comment\n' + body
        else:
            edited = original + b"\n# a comment\n"
        f.write_bytes(edited)
        try:
            assert source_digest(*modules, root=tree) == base, f
        finally:
            f.write_bytes(original)
    outside = tree / "flexsim" / "experiments" / "pareto.py"
    original = outside.read_bytes()
    outside.write_bytes(original + b"\n_EDITED = 1\n")
    try:
        assert source_digest(*modules, root=tree) == base
    finally:
        outside.write_bytes(original)


def test_the_parsed_sources_kept_in_the_cache_give_the_same_key(
    tree: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each file's imports and code digest are kept in the cache by the hash of its text: a
    new process computes the same key from them without parsing, and a kept file that does
    not read back is parsed again, never trusted."""
    monkeypatch.setenv("FLEXSIM_CACHE", str(tmp_path / "cache"))
    codegen._source_facts.cache_clear()
    first = source_digest(*POINT_ROWS, root=tree)
    kept = sorted((tmp_path / "cache" / "codegen" / "sources").glob("*.json"))
    assert len(kept) == len(source_closure(*POINT_ROWS, root=tree))
    codegen._source_facts.cache_clear()  # a new process: only the files in the cache

    def no_parse(*args: object) -> None:
        raise AssertionError("parsed a source the cache holds")

    with monkeypatch.context() as m:
        m.setattr(codegen, "_imports_of", no_parse)
        m.setattr(codegen, "code_fingerprint", no_parse)
        assert source_digest(*POINT_ROWS, root=tree) == first
    kept[0].write_text("{torn")
    codegen._source_facts.cache_clear()
    assert source_digest(*POINT_ROWS, root=tree) == first
    assert kept[0].read_text().startswith('{"imports"')

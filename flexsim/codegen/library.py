"""Compile CasADi functions to shared libraries, cached in the user cache directory.

The cache key is the SHA-256 of the generated C source plus the compiler command, so any change
of the model (parameters, K, options) produces a new library and a stale one is never loaded.
Compilation writes to a temporary file and renames it, so an interrupted build leaves nothing
half-written. Without a C compiler the function is returned uncompiled (CasADi's virtual machine:
correct, about 10x slower) and a warning is logged once.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import json
import logging
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from flexsim.infra.atomic import atomic_write_text, clean_stale, temp_prefix
from flexsim.infra.cache import cache_dir, discard, verify, write_checksum
from flexsim.infra.errors import InputError

__all__ = [
    "BoundFunction",
    "MappedEvaluator",
    "cached_library",
    "code_fingerprint",
    "compile_function",
    "compile_functions",
    "compile_in_background",
    "compile_library",
    "generated_source",
    "source_closure",
    "source_digest",
]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

#: compiler flags; the optimisation level is chosen by code size (see :func:`_opt_level`)
CFLAGS = ("-fPIC", "-shared")
#: above this many CasADi instructions gcc -O1 takes minutes (measured: 140k instructions,
#: about 270 s), so large derivative code is compiled at -O0 (about 10x faster to compile,
#: 2-3x slower to run, still far faster than CasADi's virtual machine)
LARGE_CODE = 50_000


#: ``FLEXSIM_CODEGEN_OPT=1`` (or 2) compiles large code at that level too: a one-time compile of
#: one to two minutes per planner kind for about twice as fast planner iterations. Unset, large
#: code is compiled at -O0 and an -O1 copy in the background (:func:`compile_in_background`);
#: ``0`` compiles -O0 only.
OPT_ENV = "FLEXSIM_CODEGEN_OPT"
#: a background compile holds this lock file in the cache (one at a time); older than this it
#: is taken to be left by a killed job
BACKGROUND_LOCK_S = 3600.0
#: what gcc -O1 takes on the largest point library (measured: peak RSS about 650 MB)
BACKGROUND_MEMORY = "650 MB"


def _forced_level() -> str | None:
    v = os.environ.get(OPT_ENV, "").strip()
    if not v:
        return None
    if v not in ("0", "1", "2"):
        raise InputError(f"{OPT_ENV} must be 0, 1 or 2 (gcc -O level), got {v!r}")
    return f"-O{v}"


def _opt_level(n_instructions: int) -> str:
    if n_instructions > LARGE_CODE:
        return _forced_level() or "-O0"
    return "-O1"


def _compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def compile_function(f: ca.Function, *, enabled: bool = True) -> ca.Function:
    """A compiled equivalent of ``f`` (same name, inputs and outputs), cached on disk."""
    return compile_functions([f], enabled=enabled)[f.name()]


def source_closure(*modules: str, root: Path | None = None) -> list[Path]:
    """The source files of ``modules`` (dotted names in the ``flexsim`` namespace) and of every
    ``flexsim`` module they import, directly or through others: every import statement, those
    inside functions too, read from the source (nothing is imported), and each package's
    ``__init__``. ``root`` is a folder holding a ``flexsim`` package laid out as the wheel lays it
    out (``root/flexsim/planners/...``); by default each of flexsim's sub-packages is where the
    import system finds it (in a checkout, ``planners/`` is ``flexsim.planners`` by the
    ``[tool.setuptools.package-dir]`` mapping).

    A cache key made of these files cannot go stale: a change to any code the cached object
    could depend on changes it."""
    return sorted(path for path, _, _ in _closure(modules, root).values())


def _closure(modules: Sequence[str], root: Path | None) -> dict[str, tuple[Path, str, str]]:
    """Module name -> (its file, the code digest of its source, its path in the package as the
    wheel lays it out) over the closure."""
    seen: dict[str, tuple[Path, str, str]] = {}
    todo = list(modules)
    while todo:
        name = todo.pop()
        if name in seen or not (name == "flexsim" or name.startswith("flexsim.")):
            continue
        found = _module_file(root, name)
        if found is None:
            continue
        path, is_package = found
        imports, code = _source_facts(path.read_text(), name, is_package)
        parts = name.split(".")
        seen[name] = (path, code, "/".join(parts) + ("/__init__.py" if is_package else ".py"))
        todo += [".".join(parts[:k]) for k in range(1, len(parts))]  # the packages above
        todo += imports
    return seen


def _module_file(root: Path | None, name: str) -> tuple[Path, bool] | None:
    """(the source file of module ``name``, whether it is a package's ``__init__``)."""
    parts = name.split(".")
    if root is not None:
        stem = root.joinpath(*parts)
    else:
        sub = _package_dir(".".join(parts[:2])) if len(parts) > 1 else None
        # a module of flexsim itself: below the folder holding the flexsim package
        stem = sub.joinpath(*parts[2:]) if sub is not None else _ROOT.joinpath(*parts)
    for cand, is_package in ((stem.with_suffix(".py"), False), (stem / "__init__.py", True)):
        if cand.is_file():
            return cand, is_package
    return None


#: the folder holding the flexsim package (this module is flexsim/codegen/library.py)
_ROOT = Path(__file__).resolve().parents[2]


@functools.lru_cache(maxsize=64)
def _package_dir(name: str) -> Path | None:
    """The folder of package ``name`` (a direct sub-package of ``flexsim``) as the import system
    finds it, without importing it; None for a module or a name that is not there."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


@functools.lru_cache(maxsize=1024)
def _source_facts(source: str, name: str, is_package: bool) -> tuple[tuple[str, ...], str]:
    """(the dotted names a module's source imports, the SHA-256 of :func:`code_fingerprint`).

    Parsing the closure's files took a quarter of a second of every planner command, so the
    facts are kept per source text: in this process, and in the cache (``codegen/sources``,
    one small file named by the hash of the text and the module's name): a text never seen
    is parsed, an edited file is a new text."""
    key = hashlib.sha256(f"{name}\0{int(is_package)}\0{source}".encode()).hexdigest()
    memo = cache_dir("codegen") / "sources" / f"{key[:40]}.json"
    try:
        facts = json.loads(memo.read_text())
        return tuple(facts["imports"]), str(facts["code"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    imports = _imports_of(source, name, is_package)
    code = hashlib.sha256(code_fingerprint(source).encode()).hexdigest()
    try:
        memo.parent.mkdir(mode=0o700, exist_ok=True)
        atomic_write_text(memo, json.dumps({"imports": imports, "code": code}))
    except OSError as e:  # a read-only cache parses again next time, nothing worse
        log.debug("source facts not kept in %s: %s", memo, e)
    return imports, code


def _imports_of(source: str, name: str, is_package: bool) -> tuple[str, ...]:
    """Dotted names a module's source imports (``from a import b`` gives a and a.b)."""
    out: list[str] = []
    package = name if is_package else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join([*up, mod] if mod else up)
            out.append(mod)
            out += [f"{mod}.{a.name}" for a in node.names]
    return tuple(out)


def source_digest(*modules: str, root: Path | None = None) -> str:
    """SHA-256 of :func:`source_closure` of ``modules`` and the CasADi version: part of a cache
    key. Each file counts by its path in the package (``flexsim/planners/points.py``, the same in
    a checkout and in the wheel) and its code, the SHA-256 of its syntax tree without docstrings
    (:func:`code_fingerprint`): editing a comment or a docstring recompiles nothing."""
    h = hashlib.sha256(ca.CasadiMeta.version().encode())
    for _, code, rel in sorted(_closure(modules, root).values(), key=lambda row: row[2]):
        h.update(rel.encode())
        h.update(code.encode())
    return h.hexdigest()


def code_fingerprint(source: str) -> str:
    """The code of a module's source, without comments, docstrings or layout (its syntax tree
    with every docstring removed, dumped without positions; its hash is kept per text by
    :func:`_source_facts`)."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and isinstance(body, list)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, include_attributes=False)


def cached_library(
    name: str,
    key: str,
    names: Sequence[str],
    build: Callable[[], list[ca.Function]],
    *,
    enabled: bool = True,
) -> dict[str, ca.Function]:
    """The compiled functions ``names`` of a library identified by ``key``, a hash the caller
    makes of everything the functions depend on (parameters, source code). A hit loads the
    library without building anything: for the planners' large derivative code, generating C
    just to hash it took a second or two. A miss calls ``build()`` and compiles.

    With :data:`OPT_ENV` set the library is built (or found) at that level; without it the
    most optimised one already in the cache is used, else the default one is built: for large
    code -O0, with an -O1 copy compiled in the background that later runs load (a copy left
    pending because another background job was running is started by a later hit)."""
    cc = _compiler()
    level = _forced_level()
    base = cache_dir("codegen") / f"{name}_k{key[:20]}"
    # the default level's file has no suffix (libraries cached before the levels existed)
    suffix = {None: "", "-O0": ""}.get(level, level)
    lib = Path(f"{base}{suffix}.so")
    candidates = [lib] if level else [Path(f"{base}{s}.so") for s in ("-O2", "-O1", "")]
    hit = None
    for c in candidates:
        if c.exists():
            why = verify(c)
            if why is None:
                hit = c
                break
            discard(c, why)
    if enabled and cc is not None and level is None and hit == lib:
        _report_failed(Path(f"{base}-O1.so"))
    if enabled and cc is not None and hit is not None:
        pending = Path(f"{base}-O1.c")  # an -O1 copy still to compile (compile_in_background)
        if level is None and pending.exists():
            if hit == lib:
                compile_in_background(pending, Path(f"{base}-O1.so"))
            else:  # an optimised library is there already (built in the foreground)
                pending.unlink(missing_ok=True)
        return {n: ca.external(n, str(hit)) for n in names}
    return compile_functions(build(), enabled=enabled, lib_path=lib)


def compile_functions(
    fs: list[ca.Function], *, enabled: bool = True, lib_path: Path | None = None
) -> dict[str, ca.Function]:
    """Compile several functions into one cached library; returns name -> function.

    The library is cached under a hash of its C source, or at ``lib_path`` (see
    :func:`cached_library`). A function ``jac_<name>`` in the same library gives CasADi the
    derivatives of ``<name>`` (CasADi's naming rule for external functions)."""
    cc = _compiler()
    if not enabled or cc is None:
        if enabled:
            log.warning(
                "no C compiler found: %s run in CasADi's virtual machine",
                ", ".join(f.name() for f in fs),
            )
        return {f.name(): f for f in fs}
    name = fs[0].name()
    src = generated_source(fs)
    n_instr = sum(f.n_instructions() for f in fs if f.is_a("SXFunction"))
    what = f"{n_instr} instructions"
    opt = _opt_level(n_instr)
    lib = compile_library(name, src, opt, lib_path=lib_path, what=what)
    if lib is None:
        log.warning("%s run in CasADi's virtual machine", ", ".join(f.name() for f in fs))
        return {f.name(): f for f in fs}
    if opt == "-O0" and _forced_level() is None and lib_path is not None:
        compile_in_background(src, lib_path.with_name(f"{lib_path.stem}-O1.so"))
    return {f.name(): ca.external(f.name(), str(lib)) for f in fs}


#: a background compile that failed is retried by later runs this many times in all
BACKGROUND_ATTEMPTS = 3


def _failures(target: Path) -> int:
    """How many background compiles of ``target`` failed (lines of ``<target>.failed``)."""
    failed = target.with_name(target.name + ".failed")
    try:
        return len(failed.read_text().splitlines())
    except OSError:
        return 0


def _report_failed(target: Path) -> None:
    """Say once per run that a library stays at -O0 because its -O1 compile kept failing."""
    n = _failures(target)
    if n >= BACKGROUND_ATTEMPTS:
        _say_once(
            f"the -O1 compile of {target.name} failed {n} times: the -O0 library is used "
            f"(1.3-2x slower); `flexsim cache clear --codegen` tries again"
        )


@functools.cache
def _say_once(message: str) -> None:
    log.warning("%s", message)


def compile_in_background(src: str | Path, target: Path, opt: str = "-O1") -> bool:
    """Compile the C source ``src`` (text, or the path of a pending source file) to ``target``
    in a detached, low-priority process that outlives this one (tiered compilation: large code
    runs at -O0 now, :func:`cached_library` loads the -O1 library once it is there).

    The source is kept as ``<target stem>.c`` until the job has run, so a run that finds
    another job going (one at a time: a lock file in the cache, holding the job's pid) leaves it
    for a later run. The job (:mod:`flexsim.codegen.compile_job`) compiles to a temporary file,
    writes the checksum and renames it. A failed (or killed) compile adds a line to
    ``<target>.failed``; later runs retry it up to :data:`BACKGROUND_ATTEMPTS` times in all. Returns
    whether a job was started."""
    cc = _compiler()
    pending = target.with_suffix(".c")
    tries = _failures(target)
    if cc is None or shutil.which("sh") is None or target.exists():
        return False
    if tries >= BACKGROUND_ATTEMPTS:
        return False
    if isinstance(src, str) and not pending.exists():
        part = pending.with_name(f"{temp_prefix(pending.name)}.part")
        part.write_text(src)
        os.replace(part, pending)
    lock = target.parent / "background.lock"
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    except FileExistsError:
        if time.time() - lock.stat().st_mtime < BACKGROUND_LOCK_S:
            return False
        lock.unlink(missing_ok=True)
        return compile_in_background(pending, target, opt)
    os.close(fd)
    q = shlex.quote
    job = (
        f"{q(sys.executable)} -m flexsim.codegen.compile_job {q(cc)} {q(opt)} {q(str(pending))} "
        f"{q(str(target))} {q(str(lock))}"
    )
    nice = "nice -n 10 " if shutil.which("nice") else ""
    # the shell starts the job in the background and exits at once (nothing for this process
    # to wait for), printing the job's pid for the lock file (`flexsim cache info` reads it)
    started = subprocess.run(
        ["sh", "-c", f"({nice}{job}) </dev/null >/dev/null 2>&1 & echo $!"],
        check=True,
        capture_output=True,
        text=True,
    )
    lock.write_text(started.stdout.strip() + "\n")
    again = f", attempt {tries + 1} of {BACKGROUND_ATTEMPTS}" if tries else ""
    log.info(
        "compiling %s %s in the background (pid %s, up to %s of memory%s; `flexsim cache "
        "info` shows it, %s=0 turns this off)",
        target.name,
        opt,
        started.stdout.strip(),
        BACKGROUND_MEMORY,
        again,
        OPT_ENV,
        extra={"notice": True},
    )
    return True


def generated_source(fs: Sequence[ca.Function]) -> str:
    """The C source CasADi generates for ``fs`` (one file, no header)."""
    name = fs[0].name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in fs:
            cg.add(f)
        cg.generate(tmp + os.sep)
        return Path(tmp, f"{name}.c").read_text()


def compile_library(
    name: str, src: str, opt: str = "-O1", *, lib_path: Path | None = None, what: str = ""
) -> Path | None:
    """Compile the C source ``src`` to a shared library, cached under a hash of the source and
    the compiler command (or at ``lib_path``); None without a compiler or if it fails (logged).
    """
    cc = _compiler()
    if cc is None:
        log.warning("no C compiler found: %s runs without compiled code", name)
        return None
    flags = [opt, *CFLAGS]
    key = hashlib.sha256((src + cc + " ".join(flags) + ca.CasadiMeta.version()).encode())
    lib = lib_path or cache_dir("codegen") / f"{name}_{key.hexdigest()[:20]}.so"
    if lib.exists():
        why = verify(lib)
        if why is None:
            return lib
        discard(lib, why)
    eta = compile_seconds(len(src), opt)
    job = f"{name} ({opt})"
    # a long compile is shown as a bar over its estimated time (flexsim.cli.report)
    bar = {"eta_s": eta, "job": job} if eta > 2 else {}
    log.info(
        "compiling %s%s with %s %s; cached in %s",
        name,
        f" ({what})" if what else "",
        cc,
        opt,
        lib.parent,
        extra=bar,
    )
    try:
        clean_stale(lib.parent)  # build folders of killed compiles
        with tempfile.TemporaryDirectory(
            dir=lib.parent, prefix=temp_prefix(lib.name), suffix=".build"
        ) as tmp:
            c_file = Path(tmp, f"{name}.c")
            c_file.write_text(src)
            out = Path(tmp, lib.name)
            res = subprocess.run(
                [cc, *flags, str(c_file), "-o", str(out), "-lm"], capture_output=True, text=True
            )
            if res.returncode != 0:
                log.warning("compiling %s failed: %s", name, res.stderr[-2000:])
                return None
            write_checksum(lib, content=out)
            os.replace(out, lib)
    except OSError as e:  # the compiler missing (CC names nothing), a full or read-only disk
        log.warning(
            "compiling %s with %s failed (%s): running without compiled code",
            name,
            cc,
            e.strerror or e,
        )
        return None
    finally:
        log.info("compiled %s", job, extra={"job_done": job})
    return lib


#: gcc's speed on large generated code [bytes of C per second] by optimisation level, what the
#: progress bar of a long compile counts down: the 2.6 MB point libraries took 2.7-3.1 s at -O0
#: and 42-67 s at -O1 (2026-12-15, 2-core VM, benchmarks/bench_compile.py; the slower one
#: here, so the bar does not stall at its end); -O2 is taken as -O1
COMPILE_RATE = {"-O0": 9.0e5, "-O1": 3.8e4, "-O2": 3.8e4}


def compile_seconds(n_bytes: int, opt: str) -> float:
    """Estimated wall time of compiling ``n_bytes`` of generated C at ``opt`` [s]."""
    return n_bytes / COMPILE_RATE.get(opt, COMPILE_RATE["-O1"])


def _check_columns(f: ca.Function) -> None:
    for i in range(f.n_in()):
        if f.size2_in(i) != 1:
            raise InputError(f"{f.name()}: input {i} must be a column vector")
    for j in range(f.n_out()):
        if f.size2_out(j) != 1:
            raise InputError(f"{f.name()}: output {j} must be a column vector")


class MappedEvaluator:
    """Evaluate a function of column vectors at n samples, zero-copy through CasADi buffers.

    Inputs are arrays (n, rows_i) in C order, which is exactly the column-major (rows_i, n)
    layout of ``f.map(n)``; outputs are returned as (n, rows_j). The mapped function is built
    once per n. (The DM conversions of a plain call cost about as much as the evaluation.)
    """

    def __init__(self, f: ca.Function) -> None:
        _check_columns(f)
        self.f = f
        self._mapped: dict[int, ca.Function] = {}

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        f = self.f
        if len(inputs) != f.n_in():
            raise InputError(f"{f.name()} takes {f.n_in()} inputs, got {len(inputs)}")
        n = inputs[0].shape[0]
        args = []
        for i, a in enumerate(inputs):
            arr = np.ascontiguousarray(a, dtype=float)
            if arr.shape != (n, f.size1_in(i)):
                raise InputError(
                    f"{f.name()}: input {i} must have shape ({n}, {f.size1_in(i)}), got {arr.shape}"
                )
            args.append(arr)
        fm = self._mapped.get(n)
        if fm is None:
            fm = self._mapped[n] = f.map(n)
        outs = [np.empty((n, f.size1_out(j))) for j in range(f.n_out())]
        buf, trigger = fm.buffer()
        # SWIG maps one Python buffer to the (pointer, size) pair; the stubs list both
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for j, o in enumerate(outs):
            buf.set_res(j, memoryview(o))  # type: ignore[call-arg, arg-type]
        trigger()
        return outs


class BoundFunction:
    """One evaluation of ``f`` per call, through CasADi buffers bound to fixed numpy arrays.

    ``inputs[i]`` and ``outputs[j]`` are preallocated 1-D arrays (column vectors, length
    ``f.size1_in(i)`` / ``f.size1_out(j)``): write the inputs in place, call, read the outputs.
    A call costs about 0.3 us (measured), so it fits a 400 us control cycle many times over; a
    plain ``f(...)`` call with DM conversions costs 10-20 us.
    """

    def __init__(self, f: ca.Function) -> None:
        _check_columns(f)
        self.f = f
        self.inputs = [np.zeros(f.size1_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.size1_out(j)) for j in range(f.n_out())]
        self._buf, self._trigger = f.buffer()
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for j, o in enumerate(self.outputs):
            self._buf.set_res(j, memoryview(o))  # type: ignore[call-arg, arg-type]

    def bind_output(self, j: int, array: np.ndarray) -> None:
        """Write output j straight into ``array`` (contiguous float64 of the right length), e.g.
        MuJoCo's ``data.ctrl``; ``outputs[j]`` then refers to it."""
        if (
            array.dtype != np.float64
            or array.shape != (self.f.size1_out(j),)
            or not (array.flags["C_CONTIGUOUS"])
        ):
            raise InputError(
                f"{self.f.name()}: output {j} needs a contiguous float64 array "
                f"of shape ({self.f.size1_out(j)},), got {array.dtype} "
                f"{array.shape}"
            )
        self.outputs[j] = array
        self._buf.set_res(j, memoryview(array))  # type: ignore[call-arg, arg-type]

    def __call__(self) -> None:
        self._trigger()

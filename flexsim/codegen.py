"""Compile CasADi functions to shared libraries, cached in the user cache directory.

The cache key is the SHA-256 of the generated C source plus the compiler command, so any change
of the model (parameters, K, options) produces a new library and a stale one is never loaded.
Compilation writes to a temporary file and renames it, so an interrupted build leaves nothing
half-written. Without a C compiler the function is returned uncompiled (CasADi's virtual machine:
correct, about 10x slower) and a warning is logged once.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["MappedEvaluator", "cache_dir", "compile_function"]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

#: -O1 keeps compile time of the large derivative code at a few seconds (-O2 and -O3 gain little)
CFLAGS = ("-O1", "-fPIC", "-shared")


def cache_dir(sub: str = "") -> Path:
    """``$FLEXSIM_CACHE`` or ``$XDG_CACHE_HOME/flexsim`` (default ``~/.cache/flexsim``)."""
    root = os.environ.get("FLEXSIM_CACHE")
    if root:
        base = Path(root)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = (Path(xdg) if xdg else Path.home() / ".cache") / "flexsim"
    path = base / sub if sub else base
    path.mkdir(parents=True, exist_ok=True)
    return path


def _compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def compile_function(f: ca.Function, *, enabled: bool = True) -> ca.Function:
    """A compiled equivalent of ``f`` (same name, inputs and outputs), cached on disk."""
    cc = _compiler()
    if not enabled or cc is None:
        if enabled:
            log.warning("no C compiler found: %s runs in CasADi's virtual machine", f.name())
        return f
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
        cg.add(f)
        cg.generate(tmp + os.sep)
        src = Path(tmp, f"{f.name()}.c").read_text()
    key = hashlib.sha256(
        (src + cc + " ".join(CFLAGS) + ca.CasadiMeta.version()).encode()
    ).hexdigest()[:20]
    lib = cache_dir("codegen") / f"{f.name()}_{key}.so"
    if not lib.exists():
        log.info(
            "compiling %s (%d instructions) with %s; cached in %s",
            f.name(),
            f.n_instructions(),
            cc,
            lib.parent,
        )
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            c_file = Path(tmp, f"{f.name()}.c")
            c_file.write_text(src)
            out = Path(tmp, lib.name)
            res = subprocess.run(
                [cc, *CFLAGS, str(c_file), "-o", str(out), "-lm"], capture_output=True, text=True
            )
            if res.returncode != 0:
                log.warning(
                    "compiling %s failed, using the virtual machine: %s",
                    f.name(),
                    res.stderr[-2000:],
                )
                return f
            os.replace(out, lib)
    return ca.external(f.name(), str(lib))


class MappedEvaluator:
    """Evaluate a function of column vectors at n samples, zero-copy through CasADi buffers.

    Inputs are arrays (n, rows_i) in C order, which is exactly the column-major (rows_i, n)
    layout of ``f.map(n)``; outputs are returned as (n, rows_j). The mapped function is built
    once per n. (The DM conversions of a plain call cost about as much as the evaluation.)
    """

    def __init__(self, f: ca.Function) -> None:
        for i in range(f.n_in()):
            if f.size2_in(i) != 1:
                raise ValueError(f"{f.name()}: input {i} must be a column vector")
        for j in range(f.n_out()):
            if f.size2_out(j) != 1:
                raise ValueError(f"{f.name()}: output {j} must be a column vector")
        self.f = f
        self._mapped: dict[int, ca.Function] = {}

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        f = self.f
        if len(inputs) != f.n_in():
            raise ValueError(f"{f.name()} takes {f.n_in()} inputs, got {len(inputs)}")
        n = inputs[0].shape[0]
        args = []
        for i, a in enumerate(inputs):
            arr = np.ascontiguousarray(a, dtype=float)
            if arr.shape != (n, f.size1_in(i)):
                raise ValueError(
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

"""Benchmark: gcc's speed on the generated code, the rates behind the first-compile progress bar
(:data:`flexsim.codegen.library.COMPILE_RATE`).

Generates the C of the flatness map, one controller step and both planners' point libraries
(the largest code flexsim compiles), compiles each at -O0 and -O1 into a temporary folder (the
cache is not touched) and prints JSON rows {name, bytes, opt, seconds, bytes_per_s}, then the
median rate per level. -O1 on a point library takes minutes; ``--quick`` skips it.
Run: ``python benchmarks/bench_compile.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca

from flexsim.codegen.library import CFLAGS, _compiler, generated_source
from flexsim.controllers.laws import make_controller
from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.motion.path import Path as FlexPath
from flexsim.planners.points import point_functions, point_rows
from flexsim.planners.problems import pctom_problem, ptptom_problem


def _sources() -> dict[str, str]:
    params = load_params()
    model = build_reduced_model(params)
    line = FlexPath.from_params(params)
    kin = model.kinematics
    out = {"flatness": generated_source([model.parametric["flat"]])}
    out["controller_ac"] = generated_source([make_controller("ac", model).step_function])
    for name, problem in (
        ("pctom_point", pctom_problem(line)),
        ("ptptom_point", ptptom_problem(kin.ik(params.path.start), kin.ik(params.path.end))),
    ):
        out[name] = generated_source(point_functions(name, *point_rows(problem, model)))
    return out


def main(quick: bool) -> dict[str, object]:
    cc = _compiler()
    if cc is None:
        raise SystemExit("no C compiler")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, src in _sources().items():
            c = Path(tmp, f"{name}.c")
            c.write_text(src)
            for opt in ("-O0", "-O1"):
                if quick and opt == "-O1" and len(src) > 1_000_000:
                    continue
                t0 = time.perf_counter()
                subprocess.run(
                    [cc, opt, *CFLAGS, str(c), "-o", str(c.with_suffix(".so")), "-lm"], check=True
                )
                dt = time.perf_counter() - t0
                rows.append(
                    {
                        "name": name,
                        "bytes": len(src),
                        "opt": opt,
                        "seconds": dt,
                        "bytes_per_s": len(src) / dt,
                    }
                )
                os.remove(c.with_suffix(".so"))
    rate = {
        o: statistics.median(r["bytes_per_s"] for r in rows if r["opt"] == o)
        for o in ("-O0", "-O1")
        if any(r["opt"] == o for r in rows)
    }
    return {"rows": rows, "median_bytes_per_s": rate, "casadi": ca.__version__}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="no -O1 of the point libraries")
    print(json.dumps(main(ap.parse_args().quick), indent=1))

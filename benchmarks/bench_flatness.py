"""Benchmark: all flatness outputs (eqs. 15-16) at 2,500 samples (1 s at the 400 us cycle).

Prints JSON: median and quartiles over repeats for the compiled map and, as the baseline in the
same run, CasADi's virtual machine; plus the one-off build and compile times.
Run: ``python benchmarks/bench_flatness.py``. Target: compiled median < 20 ms.
"""

from __future__ import annotations

import json
import time

import numpy as np

from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.motion.path import Path
from flexsim.planners.polynomial import PathPolynomial


def _times(fn, repeats: int) -> list[float]:  # type: ignore[no-untyped-def]
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main(repeats: int = 30) -> dict[str, object]:
    params = load_params()
    t0 = time.perf_counter()
    model = build_reduced_model(params)
    _ = model.functions
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _ = model.flat_compiled
    compile_s = time.perf_counter() - t0  # ~0 when the library is already cached
    path = Path.from_params(params)
    n = 2500
    z = PathPolynomial(path, 1.0).flat_output(np.arange(n) * 400e-6)
    compiled = _times(lambda: model.flat_outputs(z), repeats)
    vm = build_reduced_model(params, compiled=False)
    _ = vm.functions
    virtual = _times(lambda: vm.flat_outputs(z), max(3, repeats // 5))

    def q(v: list[float]) -> dict[str, float]:
        a = np.array(v) * 1e3
        return {
            "median_ms": float(np.median(a)),
            "p25_ms": float(np.percentile(a, 25)),
            "p75_ms": float(np.percentile(a, 75)),
        }

    res = {
        "samples": n,
        "compiled": q(compiled),
        "virtual_machine": q(virtual),
        "speedup_median": float(np.median(virtual) / np.median(compiled)),
        "symbolic_build_s": build_s,
        "compile_or_cache_load_s": compile_s,
        "n_instructions": model.parametric["flat"].n_instructions(),
        "target_ms": 20.0,
    }
    print(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()

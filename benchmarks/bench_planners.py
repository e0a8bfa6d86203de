"""Benchmark: time-optimal planners, ours (compiled per-point blocks) against two baselines,
same run, same machine: the same transcription evaluated in CasADi's virtual machine, and a
naive CasADi Opti formulation of PCTOM (``naive_opti``, :func:`naive_pctom`).

Prints JSON rows {problem, elastic, N, variant, t_e, iterations, build_s, solve_s}. The first
run also pays the one-off compilation of each problem's point library (cached afterwards;
``compile_s``). Run: ``python benchmarks/bench_planners.py [N ...]`` (default N = 50 200; the
virtual-machine baseline only at N = 50, where it already takes seconds per solve).
"""

from __future__ import annotations

import json
import math
import sys
import time
from typing import Any

import casadi as ca
import numpy as np

from flexsim.model.params import load_params
from flexsim.model.reduced import build_reduced_model
from flexsim.motion.path import Path
from flexsim.planners.pctom import plan_pctom
from flexsim.planners.problem import PlannerOptions, PlanningError
from flexsim.planners.ptptom import plan_ptptom


def naive_pctom(model: Any, path: Path, N: int, elastic: bool) -> dict[str, object]:
    """PCTOM as a straightforward Opti problem (without this project's layout): MX, exact
    Hessian, MUMPS, nothing scaled, the bounds written out at every node and mid-point."""
    lim = model.params.limits
    flat = model.parametric["flat"]
    theta = ca.DM(model.payload)
    chain = path.joint_chain
    opti = ca.Opti()
    T = opti.variable()
    X = opti.variable(4, N + 1)  # sigma, dsigma, ddsigma, d3sigma
    U = opti.variable(1, N)  # sigma''''
    h = T / N

    def step(x: Any, u: Any, dt: Any) -> Any:  # exact for a constant fourth derivative
        c = [dt**i / math.factorial(i) for i in range(5)]
        return ca.vertcat(
            *[sum(c[i] * x[j + i] for i in range(4 - j)) + c[4 - j] * u for j in range(4)]
        )

    def bounds(x: Any, u: Any) -> None:
        z = chain(x[0], x[1], x[2], x[3], u)
        f = flat(*z, theta)
        rows = [(f[4], lim.Q_M_motor), (f[1], lim.dq_M), (z[3], lim.d3q_A)]
        if elastic:
            rows += [(f[5], lim.Q_A), (f[6], lim.dQ_A)]
        for val, b in rows:
            opti.subject_to(opti.bounded(-ca.DM(b), val, ca.DM(b)))
        opti.subject_to(x[1] >= 0)

    for k in range(N):
        opti.subject_to(X[:, k + 1] == step(X[:, k], U[k], h))
        bounds(X[:, k], U[k])
        bounds(step(X[:, k], U[k], h / 2), U[k])
    bounds(X[:, N], U[N - 1])
    opti.subject_to(X[:, 0] == ca.DM([0, 0, 0, 0]))
    opti.subject_to(X[:, N] == ca.DM([1, 0, 0, 0]))
    opti.subject_to(T >= 0.05)
    tau = np.linspace(0, 1, N + 1)
    T0 = 1.2  # the degree-9 rest-to-rest polynomial at 1.2 s is feasible
    p9 = np.poly1d([70, -315, 540, -420, 126, 0, 0, 0, 0, 0])
    s9 = [np.polyder(p9, j)(tau) / T0**j if j else p9(tau) for j in range(5)]
    opti.set_initial(T, T0)
    opti.set_initial(X, np.stack(s9[:4]))
    opti.set_initial(U, s9[4][:-1])
    opti.minimize(T)
    ipopt = {"print_level": 0, "sb": "yes", "max_iter": 3000, "linear_solver": "mumps"}
    opti.solver("ipopt", {"print_time": False}, ipopt)
    t0 = time.perf_counter()
    try:
        t_e, status = float(opti.solve().value(T)), "Solve_Succeeded"
    except RuntimeError:
        t_e, status = float("nan"), str(opti.stats()["return_status"])
    return {
        "t_e": t_e,
        "status": status,
        "iterations": int(opti.stats()["iter_count"]),
        "solve_s": time.perf_counter() - t0,
    }


def main(grids: list[int]) -> list[dict[str, object]]:
    params = load_params()
    path = Path.from_params(params)
    rows: list[dict[str, object]] = []
    for variant, compiled in (("compiled", True), ("virtual_machine", False)):
        model = build_reduced_model(params, compiled=compiled)
        q0, q1 = model.kinematics.ik(params.path.start), model.kinematics.ik(params.path.end)
        for N in grids:
            if not compiled and N > 50:
                continue
            for kind in ("pctom", "ptptom"):
                for elastic in (True, False):
                    opts = PlannerOptions(N=N, elastic_limits=elastic)
                    t0 = time.perf_counter()
                    try:
                        res = (
                            plan_pctom(model, path, opts)
                            if kind == "pctom"
                            else plan_ptptom(model, opts, start_q=q0, end_q=q1)
                        )
                        row = {
                            "t_e": res.t_e,
                            "iterations": res.info.iterations,
                            "build_s": res.info.build_s,
                            "solve_s": res.info.solve_s,
                        }
                    except PlanningError as e:
                        row = {"error": str(e)}
                    rows.append(
                        {
                            "problem": kind,
                            "elastic": elastic,
                            "N": N,
                            "variant": variant,
                            **row,
                            "wall_s": time.perf_counter() - t0,
                        }
                    )
                    print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    model = build_reduced_model(params)
    for N in grids:
        if N > 50:
            continue  # 59-196 s at N = 200 (2026-12-13)
        for elastic in (True, False):
            t0 = time.perf_counter()
            row = naive_pctom(model, path, N, elastic)
            rows.append(
                {
                    "problem": "pctom",
                    "elastic": elastic,
                    "N": N,
                    "variant": "naive_opti",
                    **row,
                    "wall_s": time.perf_counter() - t0,
                }
            )
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [50, 200])

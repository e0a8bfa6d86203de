"""The NLP of a transcription for IPOPT: objective, constraints and their exact derivatives.

One SX function of a grid point (all bounds), its exact sparse Jacobian and the Hessian of
lambda^T g are code-generated and compiled once per problem kind and model
(:mod:`flexsim.planners.points`, cached on disk by :mod:`flexsim.codegen.library`); the NLP's sparse
Jacobian and Lagrangian Hessian are constant linear maps of these per-point blocks
(``sum_k P_k^T H_k P_k`` with the constant map P from the decision vector to the point inputs,
:mod:`flexsim.planners.assembly`) and handed to IPOPT through nlpsol's ``jac_g``, ``hess_lag``
and ``grad_f`` options.

Regularisation: where a Q_A or dQ_A bound is active the problem has singular arcs and the
piecewise-constant control can chatter. The objective adds ``rho / N * sum_k |dv_k|^2``
(variation of the scaled control between intervals); at the default rho = 1e-6 it changes t_e by
less than 0.02 % (measured at N = 100); :func:`flexsim.planners.results.chattering` counts the
remaining sign changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse
from numpy.typing import NDArray

from flexsim.planners import assembly
from flexsim.planners.points import PointType
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.stagewise import StageLayout
from flexsim.planners.transcription import Grid, to_scipy

__all__ = ["THREADS", "NlpLayout", "fatrop_solver", "ipopt_layout", "nlp_solver"]

IntArray = NDArray[np.int64]

#: threads for the per-point constraint, Jacobian and Hessian blocks (CasADi map "thread")
THREADS = 2


@dataclass(frozen=True)
class NlpLayout:
    """The constant parts of the NLP in one order of its variables and rows: the point map P
    (``U = P x``), the linear rows ``D x - b`` at their positions among all rows (zero rows at
    the bound rows), ``row_of`` (the position of each point row among all rows, -1: left
    out), the control-variation matrix R of the penalty and the position ``i_T`` of the
    duration in the objective."""

    P: scipy.sparse.csr_matrix
    D: scipy.sparse.csr_matrix
    b: NDArray[np.float64]
    row_of: IntArray
    R: scipy.sparse.csr_matrix
    i_T: int


def ipopt_layout(
    grid: Grid, P: scipy.sparse.csr_matrix, D: ca.DM, b: ca.DM, keep: IntArray
) -> NlpLayout:
    """IPOPT's layout: the grid's variables, the linear rows first, then the kept point rows
    ``keep`` (indices into all rows) in their order."""
    kept_pts = keep[keep >= grid.n_lin] - grid.n_lin
    row_of = np.full(int(kept_pts.max(initial=-1)) + 1, -1, dtype=np.int64)
    row_of[kept_pts] = grid.n_lin + np.arange(kept_pts.size)
    Dl = to_scipy(D).tocsr()
    D_all = scipy.sparse.vstack([Dl, scipy.sparse.csr_matrix((kept_pts.size, grid.nw))]).tocsr()
    b_all = np.concatenate([np.asarray(b).ravel(), np.zeros(kept_pts.size)])
    return NlpLayout(P, D_all, b_all, row_of, to_scipy(grid.variation_matrix()).tocsr(), 0)


def _nlp_functions(
    full: PointType, lay: NlpLayout, N: int, regularization: float
) -> dict[str, Any]:
    """The NLP's expressions on one layout: x, p, f, g, the Jacobian of g, the upper triangle
    of the Lagrangian's Hessian (multipliers lam_f, lam_g), the objective's gradient and the
    Lagrangian's, the derivatives assembled from the compiled point blocks (module doc)."""
    nw = lay.P.shape[1]
    n_rows = int(lay.b.size)
    nu = full.g.size1_in(0)
    n_pts = lay.P.shape[0] // nu
    x = ca.MX.sym("x", nw)
    # the payload and the motion (the point rows' theta): a parameter, so a new payload or a
    # new motion builds nothing
    p = ca.MX.sym("p", full.g.size1_in(1))
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", n_rows)
    row_of = np.full(n_pts * full.m, -1, dtype=np.int64)
    row_of[: lay.row_of.size] = lay.row_of
    # the compiled rows are physical; each is divided by its bound (full.scale) in these maps
    select = assembly.row_selection(row_of, full.m, full.scale, n_rows)
    jac_map = assembly.jacobian_map(lay.P, full.jac.sparsity_out(0), row_of, full.scale, n_rows)
    Rm = assembly.to_casadi(lay.R)
    Hf = 2.0 * regularization / N * ca.mtimes(Rm.T, Rm)
    hess_map = assembly.hessian_map(lay.P, full.hess.sparsity_out(0), to_scipy(Hf))
    U = ca.reshape(ca.mtimes(assembly.to_casadi(lay.P), x), nu, n_pts)
    par = ("thread", THREADS) if THREADS > 1 else ("serial",)
    G = full.g.map(n_pts, *par)(U, p)
    D = assembly.to_casadi(lay.D)
    g_expr = ca.mtimes(D, x) - ca.DM(lay.b) + ca.mtimes(assembly.to_casadi(select), ca.vec(G))
    J_expr = D + jac_map.apply(full.jac.map(n_pts, *par)(U, p).nz[:])
    # lam^T (scale * g) = (scale * lam)^T g: the compiled Hessian takes scaled multipliers
    L = ca.reshape(ca.mtimes(assembly.to_casadi(select.T), lam_g), full.m, n_pts)
    H_pts, grad_pts = full.hess.map(n_pts, *par)(U, p, L)
    H_expr = hess_map.apply(ca.vertcat(H_pts.nz[:], lam_f))
    e0 = np.zeros(nw)
    e0[lay.i_T] = 1.0
    f_expr = x[lay.i_T] + regularization / N * ca.sumsqr(ca.mtimes(Rm, x))
    grad_expr = ca.DM(e0) + ca.mtimes(Hf, x)
    # the Lagrangian's gradient: the linear rows' and the points' (P^T of each point's J^T lam)
    grad_lag = (
        lam_f * grad_expr
        + ca.mtimes(D.T, lam_g)
        + ca.mtimes(assembly.to_casadi(lay.P.T), ca.vec(grad_pts))
    )
    return {
        "x": x,
        "p": p,
        "lam_f": lam_f,
        "lam_g": lam_g,
        "f": f_expr,
        "g": g_expr,
        "J": J_expr,
        "H": H_expr,
        "grad_f": grad_expr,
        "grad_lag": grad_lag,
    }


def nlp_solver(
    full: PointType,
    grid: Grid,
    P: scipy.sparse.csr_matrix,
    D: ca.DM,
    b: ca.DM,
    keep: IntArray,
    options: PlannerOptions,
    warm: bool,
) -> ca.Function:
    """The IPOPT solver of the NLP with the constraint rows ``keep`` (indices into all rows,
    the linear ones first), its derivatives assembled from the compiled point blocks."""
    e = _nlp_functions(full, ipopt_layout(grid, P, D, b, keep), grid.N, options.regularization)
    x, p, lam_f, lam_g = e["x"], e["p"], e["lam_f"], e["lam_g"]
    f_expr, g_expr, J_expr, H_expr, grad_expr = e["f"], e["g"], e["J"], e["H"], e["grad_f"]
    ipopt_opts: dict[str, Any] = {
        "ipopt.tol": options.tol,
        "ipopt.max_iter": options.max_iter,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        # the multipliers of the parameters (payload, motion) would need the point rows'
        # derivative with respect to them, which the compiled code leaves out
        "calc_lam_p": False,
        "ipopt.linear_solver": "mumps",
        # AMF ordering. The ordering changes the pivots, so the inertia corrections, so the
        # iteration count: at N = 200 (four cases, same optimum to 5 digits; 2026-12-13) MUMPS'
        # automatic choice (METIS) took 37-96 iterations, AMD 25-34, AMF 25-34 and the least
        # time per iteration, PORD 248 (PTPTOM).
        "ipopt.mumps_pivot_order": 2,
        # the variables are scaled already: MUMPS' own scaling cost 10-30 % of the solve time
        # (N = 200, three of the four cases; PCTOM with the bounds 3 iterations more without it)
        "ipopt.mumps_permuting_scaling": 0,
        "ipopt.mumps_scaling": 0,
        # The initial guess is feasible and many bounds become active together; with the
        # default adaptive barrier IPOPT stalled at N >= 200 (PTPTOM) and N = 400 (PCTOM).
        # A monotone barrier from a small mu, with the guess kept close to its bounds,
        # converged at N = 200 for all four cases (docs/design-rationale.md).
        "ipopt.mu_strategy": "monotone",
        "ipopt.mu_init": 1e-4,
        "ipopt.bound_push": 1e-8,
        "ipopt.bound_frac": 1e-8,
        # exact derivatives assembled from the compiled per-point blocks (module doc)
        "jac_g": ca.Function("nlp_jac_g", [x, p], [g_expr, J_expr], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function(
            "nlp_hess_l",
            [x, p, lam_f, lam_g],
            [H_expr],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        ),
        "grad_f": ca.Function(
            "nlp_grad_f", [x, p], [f_expr, grad_expr], ["x", "p"], ["f", "grad_f_x"]
        ),
        **{k if k.startswith("ipopt.") else f"ipopt.{k}": v for k, v in options.ipopt.items()},
    }
    if warm:
        # measured on a 2.7 % tighter Q_A bound (2026-12-13): 19-21 iterations from the earlier
        # solution against 25-26 cold; mu_init = 1e-9 re-solves an unchanged problem in 2-7
        # iterations but took 35-170 on the changed one
        warm_opts = {
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-6,
            "ipopt.warm_start_mult_bound_push": 1e-6,
            "ipopt.mu_init": 1e-6,
        }
        user = {k if k.startswith("ipopt.") else f"ipopt.{k}" for k in options.ipopt}
        ipopt_opts.update({k: v for k, v in warm_opts.items() if k not in user})
    return ca.nlpsol("timeopt", "ipopt", {"x": x, "p": p, "f": f_expr, "g": g_expr}, ipopt_opts)


def fatrop_solver(full: PointType, lay: StageLayout, options: PlannerOptions) -> ca.Function:
    """The FATROP solver of the stage-wise NLP ``lay`` (:mod:`flexsim.planners.stagewise`),
    with the same derivatives as IPOPT's; FATROP takes the gradient of the Lagrangian with
    its Hessian, the Hessian in full (not its upper triangle)."""
    ix = lay.index
    e = _nlp_functions(
        full,
        NlpLayout(lay.P, lay.D, lay.b, lay.row_of, lay.R, lay.i_T),
        ix.N,
        options.regularization,
    )
    x, p, lam_f, lam_g = e["x"], e["p"], e["lam_f"], e["lam_g"]
    opts: dict[str, Any] = {
        "structure_detection": "manual",
        "N": ix.N,
        "nx": [ix.nx] * (ix.N + 1),
        "nu": [ix.nu] * ix.N + [0],
        "ng": list(lay.ng),
        "print_time": False,
        "calc_lam_p": False,
        "fatrop": {
            "tol": options.tol,
            "max_iter": options.max_iter,
            "print_level": 0,
            "mu_init": 1e-4,
            **dict(options.fatrop),
        },
        # FATROP's interface has no options for the derivatives: its functions are taken from
        # the cache it looks them up in before deriving its own (CasADi's OracleFunction)
        "cache": {
            "nlp_jac_g": ca.Function(
                "nlp_jac_g", [x, p], [e["g"], e["J"]], ["x", "p"], ["g", "jac_g_x"]
            ),
            "nlp_hess_l": ca.Function(
                "nlp_hess_l",
                [x, p, lam_f, lam_g],
                [e["grad_lag"], ca.triu2symm(e["H"])],
                ["x", "p", "lam_f", "lam_g"],
                ["grad_gamma_x", "hess_gamma_x_x"],
            ),
            "nlp_grad_f": ca.Function(
                "nlp_grad_f", [x, p], [e["grad_f"]], ["x", "p"], ["grad_f_x"]
            ),
        },
    }
    return ca.nlpsol("timeopt_fatrop", "fatrop", {"x": x, "p": p, "f": e["f"], "g": e["g"]}, opts)

"""The time-optimal NLP laid out stage by stage for FATROP, a structure-exploiting interior-point
solver for optimal control (in CasADi: ``nlpsol(..., "fatrop", ...)``).

FATROP factorises the KKT system with a Riccati recursion over the stages of an optimal control
problem: the variables must come as x_0, u_0, x_1, u_1, ..., x_N, every constraint row may
depend on one stage only, and stage k's rows must start with the dynamics rows
``x_(k+1) - F(x_k, u_k) = 0`` (coefficient exactly 1 on x_(k+1)), followed by that stage's other
rows. The IPOPT layout (:class:`flexsim.planners.transcription.Grid`) is not of this form in two
ways: the duration T is one variable every point row depends on, and a node's left-side rows
(:mod:`flexsim.planners.points`) read the control of the interval before. Both become states:

* stage k's state is ``(S_k, T_k, P_k)``, the chain's normalised state, the duration (dynamics
  ``T_(k+1) = T_k``) and the previous interval's control (``P_(k+1) = V_k``, ``P_0 = 0``);
* its control is ``V_k``, the final stage N has none.

The rows of a stage are its dynamics, then (stage 0) the start's rest condition and ``P_0 = 0``
or (stage N) the end's rest condition, then the kept bound rows of node k and of the mid-point
of interval k (stage N: the final node). The objective ``T_0`` plus the control-variation
penalty ``rho / N sum_k |V_k - P_k|^2`` is the IPOPT objective on every feasible point
(:mod:`flexsim.planners.nlp`), so both solvers solve one problem; :meth:`StageLayout.to_w`
gives the solution in the IPOPT layout, where every result is read.

Shaped plans (:func:`flexsim.planners.stages.solve_shaped`) are not laid out here: their
shaping rows tie the shaped control to the planned one up to max m_i intervals back (20-60 on
the paper's modes), and carrying those controls as states makes each stage's Riccati step cubic
in 3 max m_i states; they are solved with IPOPT.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from numpy.typing import NDArray

from flexsim.infra.errors import InputError
from flexsim.motion.chain import chain_matrices
from flexsim.planners.transcription import Grid, Rows

__all__ = ["StageIndex", "StageLayout", "stage_layout"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class StageIndex:
    """Where each variable of a stage-wise decision vector z sits (see the module doc): stage k
    is ``(S_k, T_k, P_k, V_k)``, stage N ``(S_N, T_N, P_N)``."""

    d: int
    N: int

    @property
    def nx(self) -> int:
        return 4 * self.d + 1 + self.d

    @property
    def nu(self) -> int:
        return self.d

    @property
    def nz(self) -> int:
        return self.N * (self.nx + self.nu) + self.nx

    def offset(self, k: IntArray | int) -> IntArray:
        return np.asarray(k, dtype=np.int64) * (self.nx + self.nu)

    def iS(self, k: IntArray | int, j: IntArray | int, i: IntArray | int) -> IntArray:
        """Position of S_k[j d + i] in z."""
        return np.asarray(self.offset(k) + np.asarray(j) * self.d + i, dtype=np.int64)

    def iT(self, k: IntArray | int) -> IntArray:
        """Position of T_k in z."""
        return self.offset(k) + 4 * self.d

    def iP(self, k: IntArray | int, i: IntArray | int) -> IntArray:
        """Position of P_k[i] (the control of interval k - 1) in z."""
        return np.asarray(self.offset(k) + 4 * self.d + 1 + np.asarray(i), dtype=np.int64)

    def iV(self, k: IntArray | int, i: IntArray | int) -> IntArray:
        """Position of V_k[i] in z."""
        return np.asarray(self.offset(k) + self.nx + np.asarray(i), dtype=np.int64)


@dataclass(frozen=True)
class StageLayout:
    """The stage-wise NLP's constant parts (see the module doc).

    Attributes:
        grid: the IPOPT layout it is derived from (unshaped).
        index: the positions of the variables in z.
        ng: the rows of each stage after its dynamics (length N + 1).
        P: the map from z to the points' inputs (as :meth:`Grid.point_map`).
        D, b: the linear rows ``D z - b`` at their positions among all rows (zero rows where
            a bound row sits).
        row_of: the position among all rows of each point row (``-1``: left out).
        lb, ub: the bounds of all rows (point rows normalised, as in the IPOPT NLP).
        R: the control-variation matrix (``R z`` = V_k - P_k, k = 1 .. N - 1).
    """

    grid: Grid
    index: StageIndex
    ng: tuple[int, ...]
    P: scipy.sparse.csr_matrix
    D: scipy.sparse.csr_matrix
    b: FloatArray
    row_of: IntArray
    lb: FloatArray
    ub: FloatArray
    R: scipy.sparse.csr_matrix

    @property
    def i_T(self) -> int:
        """Position of T_0 (the objective) in z."""
        return int(self.index.iT(0))

    def to_z(self, w: FloatArray) -> FloatArray:
        """The stage-wise vector of an IPOPT-layout decision vector."""
        g, ix = self.grid, self.index
        T, S, V, _ = g.split(np.asarray(w, dtype=float))
        z = np.zeros(ix.nz)
        k, r = np.meshgrid(np.arange(g.N + 1), np.arange(4 * g.d), indexing="ij")
        z[ix.offset(k) + r] = S.T
        z[ix.iT(np.arange(g.N + 1))] = T
        kv, iv = np.meshgrid(np.arange(g.N), np.arange(g.d), indexing="ij")
        z[ix.iV(kv, iv)] = V.T
        z[ix.iP(kv + 1, iv)] = V.T
        return z

    def to_w(self, z: FloatArray) -> FloatArray:
        """The IPOPT-layout decision vector of a stage-wise one (T from stage 0)."""
        g, ix = self.grid, self.index
        k, r = np.meshgrid(np.arange(g.N + 1), np.arange(4 * g.d), indexing="ij")
        S = z[ix.offset(k) + r].T
        kv, iv = np.meshgrid(np.arange(g.N), np.arange(g.d), indexing="ij")
        return g.join(float(z[ix.iT(0)]), S, z[ix.iV(kv, iv)].T)

    def to_rows(self, values: FloatArray) -> FloatArray:
        """Per-row values (e.g. multipliers) in the IPOPT layout's row order
        (:class:`Rows`: linear rows zero, each point row at its place)."""
        out = np.zeros(self.grid.n_lin + self.row_of.size)
        kept = self.row_of >= 0
        out[self.grid.n_lin + np.flatnonzero(kept)] = values[self.row_of[kept]]
        return out


def _stage_of_points(N: int) -> IntArray:
    """The stage of each point: node k and the mid-point of interval k are in stage k, the
    final node in stage N."""
    n = np.arange(N)
    return np.concatenate([n, n, [N]]).astype(np.int64)


def stage_layout(
    grid: Grid,
    P: scipy.sparse.csr_matrix,
    x_start: FloatArray,
    x_end: FloatArray,
    rows: Rows,
    keep: IntArray,
) -> StageLayout:
    """The stage-wise NLP of the IPOPT layout ``grid`` (its point map ``P``, bound rows
    ``rows`` of which ``keep`` are used) with the rest states ``x_start``, ``x_end`` (4, d)."""
    if grid.shaped:
        raise InputError("a shaped grid has no stage-wise layout (see flexsim.planners.stagewise)")
    ix = StageIndex(grid.d, grid.N)
    N, m = grid.N, rows.m
    stage_pt = _stage_of_points(N)
    kept_pts = keep[keep >= grid.n_lin] - grid.n_lin
    kept_stage = stage_pt[kept_pts // m]
    order = np.argsort(kept_stage, kind="stable")
    n_pts = np.bincount(kept_stage, minlength=N + 1)
    n_gap = np.full(N + 1, ix.nx)
    n_gap[N] = 0
    n_fix = np.zeros(N + 1, dtype=np.int64)
    n_fix[0], n_fix[N] = 5 * grid.d, 4 * grid.d  # rest conditions (and P_0 = 0)
    start = np.concatenate([[0], np.cumsum(n_gap + n_fix + n_pts)])
    n_rows = int(start[-1])
    row_of = np.full(grid.n_full * m, -1, dtype=np.int64)
    rank = np.arange(kept_pts.size) - np.concatenate([[0], np.cumsum(n_pts)])[kept_stage[order]]
    first_pt = start[:-1] + n_gap + n_fix
    row_of[kept_pts[order]] = first_pt[kept_stage[order]] + rank
    # the linear rows are equalities D z - b = 0; the point rows keep their bounds
    lb, ub = np.zeros(n_rows), np.zeros(n_rows)
    lb[row_of[kept_pts]] = rows.lb[grid.n_lin + kept_pts]
    ub[row_of[kept_pts]] = rows.ub[grid.n_lin + kept_pts]
    D, b = _linear_rows(ix, n_rows, start, n_gap, grid.scale, x_start, x_end)
    return StageLayout(
        grid,
        ix,
        tuple(int(v) for v in n_fix + n_pts),
        _point_map(ix, P, stage_pt),
        D,
        b,
        row_of,
        lb,
        ub,
        _variation(ix),
    )


def _linear_rows(
    ix: StageIndex,
    n_rows: int,
    start: IntArray,
    n_gap: IntArray,
    scale: FloatArray,
    x_start: FloatArray,
    x_end: FloatArray,
) -> tuple[scipy.sparse.csr_matrix, FloatArray]:
    """Dynamics (the exact chain steps of :meth:`Grid.linear_constraints`, each row written
    ``x_(k+1) - F(x_k, u_k)``), ``T_(k+1) = T_k``, ``P_(k+1) = V_k``, the rest conditions and
    ``P_0 = 0``, at their positions among all ``n_rows`` rows (``start``: each stage's first
    row)."""
    d, N, sc = ix.d, ix.N, scale
    A, B = chain_matrices(1.0 / N)
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    vals: list[FloatArray] = []
    rhs = np.zeros(n_rows)

    def add(r: IntArray, c: IntArray, v: FloatArray | float) -> None:
        r, c = np.asarray(r).ravel(), np.asarray(c).ravel()
        rows.append(r)
        cols.append(c)
        vals.append(np.broadcast_to(np.asarray(v, dtype=float), r.shape).ravel())

    k, j, i = (
        a.ravel() for a in np.meshgrid(np.arange(N), np.arange(4), np.arange(d), indexing="ij")
    )
    r = start[k] + j * d + i  # stage k's first rows: x_(k+1)'s S components, in z's order
    add(r, ix.iS(k + 1, j, i), 1.0)
    for jj in range(4):
        on = A[j, jj] != 0.0
        add(r[on], ix.iS(k[on], jj, i[on]), -A[j[on], jj] * sc[jj, i[on]] / sc[j[on], i[on]])
    add(r, ix.iV(k, i), -B[j] * sc[4, i] / sc[j, i])
    kk = np.arange(N)
    add(start[kk] + 4 * d, ix.iT(kk + 1), 1.0)
    add(start[kk] + 4 * d, ix.iT(kk), -1.0)
    kp, ip = (a.ravel() for a in np.meshgrid(np.arange(N), np.arange(d), indexing="ij"))
    add(start[kp] + 4 * d + 1 + ip, ix.iP(kp + 1, ip), 1.0)
    add(start[kp] + 4 * d + 1 + ip, ix.iV(kp, ip), -1.0)
    jb, ib = (a.ravel() for a in np.meshgrid(np.arange(4), np.arange(d), indexing="ij"))
    for node, first, target in ((0, start[0] + n_gap[0], x_start), (N, start[N], x_end)):
        rr = first + jb * d + ib
        add(rr, ix.iS(node, jb, ib), 1.0)
        rhs[rr] = np.asarray(target, dtype=float)[jb, ib] / sc[jb, ib]
    add(start[0] + n_gap[0] + 4 * d + np.arange(d), ix.iP(0, np.arange(d)), 1.0)
    D = scipy.sparse.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(n_rows, ix.nz),
    ).tocsr()
    return D, rhs


def _point_map(
    ix: StageIndex, P: scipy.sparse.csr_matrix, stage_pt: IntArray
) -> scipy.sparse.csr_matrix:
    """The IPOPT point map with its columns moved to the stage of each point: T to T_k, S_k to
    the stage's S, the interval's own control to V_k, the one before to P_k."""
    d, N = ix.d, ix.N
    coo = scipy.sparse.coo_matrix(P)
    st = stage_pt[coo.row // (6 * d + 1)]
    col = np.empty_like(coo.col)
    isT = coo.col == 0
    col[isT] = ix.iT(st[isT])
    nS = 4 * d * (N + 1)
    isS = (coo.col >= 1) & (coo.col < 1 + nS)
    kS, rS = np.divmod(coo.col[isS] - 1, 4 * d)
    if np.any(kS != st[isS]):
        raise AssertionError("a point reads the state of another stage")
    col[isS] = ix.offset(kS) + rS
    isV = np.flatnonzero(coo.col >= 1 + nS)
    kV, iV = np.divmod(coo.col[isV] - 1 - nS, d)
    own, before = kV == st[isV], kV == st[isV] - 1
    if not np.all(own | before):
        raise AssertionError("a point reads a control of neither its interval nor the one before")
    col[isV[own]] = ix.iV(kV[own], iV[own])
    col[isV[before]] = ix.iP(kV[before] + 1, iV[before])
    return scipy.sparse.csr_matrix((coo.data, (coo.row, col)), shape=(P.shape[0], ix.nz))


def _variation(ix: StageIndex) -> scipy.sparse.csr_matrix:
    """R with ``R z`` = V_k - P_k for k = 1 .. N - 1: the IPOPT layout's control differences
    (:meth:`Grid.variation_matrix`) on every point where ``P_k = V_(k-1)`` holds."""
    k, i = (a.ravel() for a in np.meshgrid(np.arange(1, ix.N), np.arange(ix.d), indexing="ij"))
    r = np.arange(k.size)
    return scipy.sparse.csr_matrix(
        (
            np.concatenate([np.ones(r.size), -np.ones(r.size)]),
            (np.concatenate([r, r]), np.concatenate([ix.iV(k, i), ix.iP(k, i)])),
        ),
        shape=(r.size, ix.nz),
    )

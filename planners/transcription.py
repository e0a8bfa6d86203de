"""The transcription of the time-optimal problems for IPOPT: decision vector, linear rows, the
constant map to the grid points' inputs, and the constraint rows with their bounds.

Both problems are written in normalised time tau = t / t_e in [0, 1], with the normalised
derivatives s_j = x^(j) t_e^j and control v = x'''' t_e^4:

* the dynamics become ``S_(k+1) = A S_k + B v_k`` with constant A, B (exact,
  :mod:`flexsim.motion.chain`): linear equality constraints, independent of t_e;
* t_e enters only the path constraints, through x^(j) = s_j / t_e^j;
* every decision variable is scaled by the magnitude of the degree-9 reference (unscaled, IPOPT
  needed 400-2,000 iterations and stopped up to 5 % off; scaled, 23-76).

Path constraints (each normalised by its bound, so in [-1, 1]) are enforced at every node, at
every interval mid-point, and the control-dependent ones (Q_M, d2Q_A: the control jumps at the
nodes) on both sides of each node, the left side as more rows of the node's point
(:mod:`flexsim.planners.points`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import InputError
from flexsim.motion.chain import chain_matrices
from flexsim.planners import assembly
from flexsim.planners.points import (
    BOUND_NAMES,
    CONTROL_DEPENDENT,
    CORNER,
    PointType,
    point_bounds,
)

__all__ = [
    "Grid",
    "Rows",
    "describe_row",
    "row_bounds",
    "row_values",
    "sparse_constant",
    "to_scipy",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Index = int | IntArray


class Grid:
    """Index bookkeeping of the decision vector, all entries scaled:
    w = (T~, S~_0..S~_Np, V~_0..V~_Np-1[, X~_0..X~_N-1]) with T = T_guess T~,
    S_k[j d + i] = scale[j, i] S~ (normalised s_j of component i at node k), V_k[i] =
    scale[4, i] V~ (the control of interval k).

    Without a shaper S and V are the planned chain x on its N intervals (Np = N). With one
    (``shifts`` m_i intervals, ``weights`` A_i), they are the shaped chain
    y = sum_i A_i x(t - m_i h) on Np = N + max m_i intervals of the same h = T / N, X are x's
    own controls, and linear rows tie them: V_k = sum_i A_i X_(k - m_i) (X = 0 outside its N
    intervals). y is then a chain of the same kind, at rest at both ends exactly when x is (the
    weights sum to 1), so its rest conditions are x's; x's states are not needed. The bounds
    are on y's points. (Substituting y = sum A_i x in the point map instead couples every
    point to nodes m_i apart in the Hessian: MUMPS took 0.7 s per iteration there, against
    0.02 s without shaping.)"""

    def __init__(
        self,
        d: int,
        N: int,
        scale: FloatArray,
        T_guess: float,
        shifts: ArrayLike = (0,),
        weights: ArrayLike = (1.0,),
    ) -> None:
        self.d, self.N, self.scale, self.T_guess = d, N, scale, T_guess
        self.shifts = np.asarray(shifts, dtype=np.int64).reshape(-1)
        self.weights = np.asarray(weights, dtype=float).reshape(-1)
        if self.shifts.shape != self.weights.shape or self.shifts.min() < 0:
            raise InputError(
                f"bad shaper shifts {self.shifts.tolist()} / weights {self.weights.tolist()}"
            )
        self.shaped = self.shifts.size > 1 or int(self.shifts[0]) != 0
        self.Np = N + int(self.shifts.max())
        self.nx = d * N if self.shaped else 0  # x's own controls
        self.nw = 1 + 4 * d * (self.Np + 1) + d * self.Np + self.nx
        self.n_full = 2 * self.Np + 1
        self.n_lin = 4 * d * self.Np + 8 * d + (d * self.Np if self.shaped else 0)

    def iS(self, k: Index, j: Index, i: Index) -> Any:
        """Position of S_k[j d + i] in w (integers or integer arrays)."""
        return 1 + k * 4 * self.d + j * self.d + i

    def iV(self, k: Index, i: Index) -> Any:
        """Position of V_k[i] in w (integers or integer arrays)."""
        return 1 + 4 * self.d * (self.Np + 1) + k * self.d + i

    def iX(self, k: Index, i: Index) -> Any:
        """Position of x's control X_k[i] in w (shaped grids only)."""
        return 1 + 4 * self.d * (self.Np + 1) + self.d * self.Np + k * self.d + i

    def split(self, w: FloatArray) -> tuple[float, FloatArray, FloatArray, FloatArray]:
        """(T~, S~ (4 d, Np + 1), V~ (d, Np), X~ (d, N) or (d, 0)) of a decision vector."""
        d, Np = self.d, self.Np
        nS = 4 * d * (Np + 1)
        nV = d * Np
        return (
            float(w[0]),
            w[1 : 1 + nS].reshape(4 * d, Np + 1, order="F"),
            w[1 + nS : 1 + nS + nV].reshape(d, Np, order="F"),
            w[1 + nS + nV : 1 + nS + nV + self.nx].reshape(d, -1, order="F"),
        )

    def join(
        self, T: float, S: FloatArray, V: FloatArray, X: FloatArray | None = None
    ) -> FloatArray:
        """The decision vector of T~, S~, V~ (and X~ on a shaped grid)."""
        parts = [np.array([T]), S.reshape(-1, order="F"), V.reshape(-1, order="F")]
        if self.shaped:
            assert X is not None
            parts.append(X.reshape(-1, order="F"))
        return np.concatenate(parts)

    def shaped_chain(self, nodes: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Nodes (Np + 1, ...) and controls (Np, ...) of y from x's own (N + 1, ...), (N, ...)
        (any trailing shape; x held at its end states outside its N intervals)."""
        ny = np.zeros((self.Np + 1, *nodes.shape[1:]))
        uy = np.zeros((self.Np, *u.shape[1:]))
        k = np.arange(self.Np + 1)
        for m, a in zip(self.shifts, self.weights, strict=True):
            ny += a * nodes[np.clip(k - m, 0, self.N)]
            uy[m : m + self.N] += a * u
        return ny, uy

    def linear_constraints(self, x_start: FloatArray, x_end: FloatArray) -> tuple[ca.DM, ca.DM]:
        """Exact chain steps S_k+1 = A S_k + B V_k, the rest conditions, each row divided by
        the scale of its state component, and on a shaped grid the shaping rows
        V_k - sum_i A_i X_(k - m_i) = 0 (in units of the control's scale)."""
        d, N, Np, sc = self.d, self.N, self.Np, self.scale
        A, B = chain_matrices(1.0 / N)
        # one row per (interval k, derivative j, component i), in this order
        k, j, i = (
            a.ravel() for a in np.meshgrid(np.arange(Np), np.arange(4), np.arange(d), indexing="ij")
        )
        r = np.arange(k.size)
        rows, cols, vals = [], [], []
        for jj in range(4):
            on = A[j, jj] != 0.0
            rows.append(r[on])
            cols.append(self.iS(k[on], jj, i[on]))
            vals.append(A[j[on], jj] * sc[jj, i[on]] / sc[j[on], i[on]])
        rows += [r, r]
        cols += [self.iV(k, i), self.iS(k + 1, j, i)]
        vals += [B[j] * sc[4, i] / sc[j, i], -np.ones(r.size)]
        rhs = [np.zeros(r.size)]
        jb, ib = (a.ravel() for a in np.meshgrid(np.arange(4), np.arange(d), indexing="ij"))
        for e, (node, target) in enumerate(((0, x_start), (Np, x_end))):
            rows.append(r.size + e * 4 * d + np.arange(4 * d))
            cols.append(self.iS(node, jb, ib))
            vals.append(np.ones(4 * d))
            rhs.append(np.asarray(target, dtype=float)[jb, ib] / sc[jb, ib])
        n_rows = r.size + 8 * d
        if self.shaped:
            ks, isx = (a.ravel() for a in np.meshgrid(np.arange(Np), np.arange(d), indexing="ij"))
            rs = n_rows + np.arange(ks.size)
            rows.append(rs)
            cols.append(self.iV(ks, isx))
            vals.append(np.ones(ks.size))
            for m, a in zip(self.shifts, self.weights, strict=True):
                on = (ks - m >= 0) & (ks - m < N)
                rows.append(rs[on])
                cols.append(self.iX(ks[on] - m, isx[on]))
                vals.append(np.full(int(on.sum()), -a))
            rhs.append(np.zeros(ks.size))
            n_rows += ks.size
        mat = scipy.sparse.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n_rows, self.nw),
        )
        return assembly.to_casadi(mat), ca.DM(np.concatenate(rhs))

    def point_map(self) -> scipy.sparse.csr_matrix:
        """Constant matrix from w to the stacked point inputs u = (s_0..s_4, T, s_4 left) of
        the 2 Np + 1 points: nodes 0..Np-1, interval mid-points, the final node. A node's own
        control is that of the interval it starts (the final node: the last interval's), its
        left one that of the interval before (where there is none, its own: the rows are
        unbounded there)."""
        d, N, Np, sc = self.d, self.N, self.Np, self.scale
        nu = 6 * d + 1
        Ah, Bh = chain_matrices(0.5 / N)
        I4, zero = np.eye(4), np.zeros(4)
        n = np.arange(Np)
        last = np.array([Np - 1])
        # (points, their state node, control, left control, state and control weights)
        groups = [
            (n, n, n, np.maximum(n - 1, 0), I4, zero),
            (Np + n, n, n, n, Ah, Bh),
            (np.array([2 * Np]), np.array([Np]), last, last, I4, zero),
        ]
        rows: list[IntArray] = []
        cols: list[IntArray] = []
        vals: list[FloatArray] = []

        def add(r: IntArray, c: IntArray, v: float) -> None:
            rows.append(r)
            cols.append(c)
            vals.append(np.full(r.size, v))

        for pt, k, c, c_left, Am, Bm in groups:
            base = pt * nu
            for i in range(d):
                for j in range(4):
                    for jj in range(4):
                        if Am[j, jj] != 0.0:
                            add(base + j * d + i, self.iS(k, jj, i), Am[j, jj] * sc[jj, i])
                    if Bm[j] != 0.0:
                        add(base + j * d + i, self.iV(c, i), Bm[j] * sc[4, i])
                add(base + 4 * d + i, self.iV(c, i), sc[4, i])
                add(base + 5 * d + 1 + i, self.iV(c_left, i), sc[4, i])
            add(base + 5 * d, np.zeros(pt.size, dtype=np.int64), self.T_guess)
        m = scipy.sparse.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(self.n_full * nu, self.nw),
        )
        return m.tocsr()

    def variation_matrix(self) -> ca.DM:
        """R with (R w) = the differences of the planned chain's scaled control between
        neighbouring intervals (x's own controls on a shaped grid)."""
        index = self.iX if self.shaped else self.iV
        rows, cols, vals = [], [], []
        r = 0
        for k in range(self.N - 1):
            for i in range(self.d):
                rows += [r, r]
                cols += [index(k + 1, i), index(k, i)]
                vals += [1.0, -1.0]
                r += 1
        return sparse_constant(rows, cols, vals, (r, self.nw))


def sparse_constant(
    rows: list[int], cols: list[int], vals: list[float], shape: tuple[int, int]
) -> ca.DM:
    """A CasADi sparse constant from triplets (duplicates summed)."""
    return assembly.to_casadi(scipy.sparse.coo_matrix((vals, (rows, cols)), shape=shape))


def to_scipy(m: ca.DM) -> scipy.sparse.csc_matrix:
    sp = m.sparsity()
    colind, row = sp.get_ccs()
    return scipy.sparse.csc_matrix((np.asarray(m.nonzeros()), row, colind), shape=m.shape)


@dataclass(frozen=True)
class Rows:
    """All constraint rows of a transcription: the linear ones (dynamics, rest), then ``m``
    rows per grid point, with their bounds (+-inf where a solve does not use a bound)."""

    n_lin: int
    m: int
    lb: FloatArray
    ub: FloatArray
    screenable: NDArray[np.bool_]  # rows a warm start may leave out while far from the bound

    @property
    def bounded(self) -> IntArray:
        """Rows with a finite bound: an NLP carries only these (a third of the point rows are
        unbounded for PTPTOM, and IPOPT would keep them all in its KKT system)."""
        return np.flatnonzero(np.isfinite(self.lb) | np.isfinite(self.ub))

    def near(self, values: FloatArray, margin: float) -> IntArray:
        """Bounded rows whose ``values`` are within ``margin`` of a bound (or beyond), and every
        row that is not screenable."""
        gap = np.minimum(self.ub - values, values - self.lb)
        gap[~self.screenable] = -np.inf
        return np.intersect1d(self.bounded, np.flatnonzero(gap < margin))


def row_bounds(full: PointType, names: Sequence[str], grid: Grid, jerk_is_state: bool) -> Rows:
    N = grid.Np  # the points are y's
    lb_node, ub_node = point_bounds(full, names, left=True)
    lb_end, ub_end = point_bounds(full, names, left=False)
    # A jerk that is a chain state is linear within an interval: a mid-point bound on it would
    # be implied by the node bounds, and on a jerk-limited arc (u = 0) node, mid-point and
    # next node would be active together with dependent gradients (no LICQ for IPOPT).
    lb_mid, ub_mid = point_bounds(full, names, left=False, skip=("d3q_A",) if jerk_is_state else ())
    # nodes 0..N-1 (node 0 without a left side), N mid-points, the final node
    lb = np.concatenate(
        [np.zeros(grid.n_lin), lb_end, np.tile(lb_node, N - 1), np.tile(lb_mid, N), lb_end]
    )
    ub = np.concatenate(
        [np.zeros(grid.n_lin), ub_end, np.tile(ub_node, N - 1), np.tile(ub_mid, N), ub_end]
    )
    # dQ_A is never left out: between a 185 and a 180 N m bound on Q_A its active arcs moved
    # (PTPTOM: a node at 4 % of the bound before, at the bound after), the others' did not;
    # nor is d2Q_A, its derivative
    per_point = np.ones(full.m, dtype=bool)
    for name in ("dQ_A", "ddQ_A"):
        per_point[full.rows[name]] = False
    k = CONTROL_DEPENDENT.index("ddQ_A")
    n_left = 3 * len(CONTROL_DEPENDENT)
    per_point[full.m - n_left + 3 * k : full.m - n_left + 3 * k + 3] = False
    screenable = np.concatenate([np.zeros(grid.n_lin, dtype=bool), np.tile(per_point, grid.n_full)])
    return Rows(grid.n_lin, full.m, lb, ub, screenable)


def row_values(
    full: PointType,
    P: scipy.sparse.csr_matrix,
    D: ca.DM,
    b: ca.DM,
    w: FloatArray,
    theta: FloatArray,
) -> FloatArray:
    """Every constraint row at the decision vector ``w`` and point parameters ``theta``
    (payload, then the problem's param), the point rows divided by their bounds (as in the
    NLP)."""
    nu = full.g.size1_in(0)
    n_pts = P.shape[0] // nu
    U = (P @ w).reshape(n_pts, nu).T
    G = np.asarray(full.g.map(n_pts)(ca.DM(U), ca.DM(theta))) * full.scale[:, None]
    lin = np.asarray(ca.mtimes(D, ca.DM(w)) - b).ravel()
    return np.concatenate([lin, G.T.ravel()])


def describe_row(
    i: int, n_lin: int, N: int, per_point: int, names: Sequence[str] = BOUND_NAMES[:-1]
) -> str:
    """Human-readable name of constraint row ``i`` (``N``: intervals of the points' grid,
    ``names``: the point's bounded quantities, :attr:`PointType.names`)."""
    corner = [
        "beam 1 M_in + M_out",
        "beam 1 M_in - M_out",
        "beam 2 M_in + M_out",
        "beam 2 M_in - M_out",
    ]
    labels = [
        lab for n in names for lab in (corner if n == CORNER else [f"{n}[{a}]" for a in range(3)])
    ]
    if i < n_lin:
        return "dynamics or boundary condition"
    pt, row = divmod(i - n_lin, per_point)
    where = (
        f"node {pt}"
        if pt < N
        else f"mid-point of interval {pt - N}"
        if pt < 2 * N
        else "final node"
    )
    n_left = 3 * len(CONTROL_DEPENDENT)
    if row >= per_point - n_left:
        k, a = divmod(row - per_point + n_left, 3)
        return f"{CONTROL_DEPENDENT[k]}[{a}] at the left side of {where}"
    return f"{labels[row] if row < len(labels) else 'dsigma >= 0'} at {where}"

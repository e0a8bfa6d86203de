"""The NLP's sparse constraint Jacobian and Lagrangian Hessian as constant linear maps of the
per-point blocks (see :mod:`flexsim.planners.nlp`).

The point inputs are ``U = P w`` with a constant sparse P (stacked, ``nu`` rows per point), so

* the Jacobian rows of point k are ``diag(s) J_k P_k`` (s the row scaling, 1 / bound), and
* the Hessian is ``sum_k P_k^T H_k P_k`` (plus a constant term times the objective multiplier).

Every nonzero of either matrix is therefore a fixed linear combination of the entries of the
blocks J_k, H_k as the mapped point functions return them. This module builds that
combination once per transcription as one sparse matrix M (numpy / scipy), so an evaluation is
one sparse matrix-vector product ``nz = M vec(blocks)`` over the blocks' structural nonzeros.
(The block-diagonal products in the MX graph it replaces took 0.9 / 2.2 ms per Jacobian and
0.3 / 2.0 ms per Hessian, PCTOM / PTPTOM at N = 200; the maps 0.4 / 1.0 and 0.1 / 1.0 ms.)
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse
from numpy.typing import NDArray

__all__ = ["LinearMap", "hessian_map", "jacobian_map", "row_selection"]

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LinearMap:
    """``nz = matrix @ v``: the nonzeros (CasADi's column-major order) of a matrix with
    ``sparsity``, from a vector v of block entries."""

    matrix: ca.DM
    sparsity: ca.Sparsity

    def apply(self, v: ca.MX) -> ca.MX:
        """The assembled sparse matrix (MX) from the block entries v."""
        return ca.MX(self.sparsity, ca.mtimes(self.matrix, v))


def to_casadi(m: scipy.sparse.spmatrix) -> ca.DM:
    """A CasADi sparse constant from a scipy matrix (duplicates summed)."""
    c = scipy.sparse.csc_matrix(m)
    c.sum_duplicates()
    c.sort_indices()
    sp = ca.Sparsity(c.shape[0], c.shape[1], c.indptr.tolist(), c.indices.tolist())
    return ca.DM(sp, c.data.tolist())


def _pattern(
    rows: IntArray, cols: IntArray, shape: tuple[int, int]
) -> tuple[IntArray, ca.Sparsity]:
    """Index of each (row, col) pair among the distinct pairs in column-major order, and the
    sparsity of those pairs."""
    key = cols.astype(np.int64) * shape[0] + rows
    uniq, nz = np.unique(key, return_inverse=True)
    sp = ca.Sparsity.triplet(
        shape[0], shape[1], (uniq % shape[0]).tolist(), (uniq // shape[0]).tolist()
    )
    return nz.ravel(), sp


def row_selection(
    row_of: IntArray, m: int, scale: FloatArray, n_rows: int
) -> scipy.sparse.csr_matrix:
    """S with ``S @ vec(G) = the kept, scaled point rows``: ``row_of[k m + r]`` is the NLP row
    (among ``n_rows`` point rows) of row r of point k, or -1 where the row is left out;
    vec(G) is the (m, n) output of the mapped point function, column-major."""
    src = np.flatnonzero(row_of >= 0)
    return scipy.sparse.csr_matrix(
        (scale[src % m], (row_of[src], src)), shape=(n_rows, row_of.size)
    )


def _ccs(block: ca.Sparsity) -> tuple[IntArray, IntArray]:
    colind, row = block.get_ccs()
    return np.asarray(colind, dtype=np.int64), np.asarray(row, dtype=np.int64)


def jacobian_map(
    P: scipy.sparse.spmatrix,
    block: ca.Sparsity,
    row_of: IntArray,
    scale: FloatArray,
    n_rows: int,
) -> LinearMap:
    """The point rows of the Jacobian (``n_rows`` x ``P.shape[1]``) from the nonzeros of the
    mapped point Jacobians: point k's block (sparsity ``block``, m x nu: d row_r / d u_i)
    holds nonzeros k nnz .. (k + 1) nnz - 1 in column-major order."""
    m, nu = block.size1(), block.size2()
    colind, brow = _ccs(block)
    coo = scipy.sparse.coo_matrix(P)
    k, i = np.divmod(coo.row, nu)
    # each P entry (point k, input i -> column c) meets the block's nonzeros of column i
    counts = colind[i + 1] - colind[i]
    first = np.repeat(colind[i] - np.cumsum(counts) + counts, counts)
    q = first + np.arange(counts.sum())  # nonzero of the block
    k, c, p = (np.repeat(a, counts) for a in (k, coo.col, coo.data))
    r = brow[q]
    a = row_of[k * m + r]
    ok = a >= 0
    a, r, k, q, c, p = a[ok], r[ok], k[ok], q[ok], c[ok], p[ok]
    nz, sp = _pattern(a, c, (n_rows, P.shape[1]))
    n_in = (P.shape[0] // nu) * block.nnz()
    M = scipy.sparse.csr_matrix((p * scale[r], (nz, k * block.nnz() + q)), shape=(sp.nnz(), n_in))
    return LinearMap(to_casadi(M), sp)


def hessian_map(
    P: scipy.sparse.spmatrix, block: ca.Sparsity, constant: scipy.sparse.spmatrix | None = None
) -> LinearMap:
    """The upper triangle of ``sum_k P_k^T H_k P_k + lam_f C`` from v = (nonzeros of the mapped
    point Hessians, sparsity ``block`` (nu x nu, symmetric) each, lam_f), C = ``constant``
    (symmetric, or None)."""
    nu = block.size1()
    colind, brow = _ccs(block)
    pos = np.full((nu, nu), -1, dtype=np.int64)  # nonzero of the block at (row, col)
    pos[brow, np.repeat(np.arange(nu), np.diff(colind))] = np.arange(block.nnz())
    csr = scipy.sparse.csr_matrix(P)
    csr.sort_indices()
    n_pts = P.shape[0] // nu
    nw = P.shape[1]
    coo = csr.tocoo()
    pt, i = np.divmod(coo.row, nu)
    starts = np.searchsorted(pt, np.arange(n_pts + 1))
    lengths = np.diff(starts)
    rows, cols, srcs, vals = [], [], [], []
    for L in np.unique(lengths):
        if L == 0:
            continue
        group = np.flatnonzero(lengths == L)
        e = starts[group][:, None] + np.arange(L)[None, :]  # (g, L) entries of each point
        e1 = np.broadcast_to(e[:, :, None], (group.size, L, L)).ravel()
        e2 = np.broadcast_to(e[:, None, :], (group.size, L, L)).ravel()
        c1, c2 = coo.col[e1], coo.col[e2]
        q = pos[i[e1], i[e2]]
        keep = (c1 <= c2) & (q >= 0)
        e1, c1, c2, q = e1[keep], c1[keep], c2[keep], q[keep]
        rows.append(c1)
        cols.append(c2)
        srcs.append(pt[e1] * block.nnz() + q)
        vals.append(coo.data[e1] * coo.data[e2[keep]])
    n_in = n_pts * block.nnz()
    if constant is not None:
        cu = scipy.sparse.triu(scipy.sparse.coo_matrix(constant)).tocoo()
        rows.append(cu.row)
        cols.append(cu.col)
        srcs.append(np.full(cu.nnz, n_in))
        vals.append(cu.data)
    nz, sp = _pattern(np.concatenate(rows), np.concatenate(cols), (nw, nw))
    M = scipy.sparse.csr_matrix(
        (np.concatenate(vals), (nz, np.concatenate(srcs))), shape=(sp.nnz(), n_in + 1)
    )
    return LinearMap(to_casadi(M), sp)

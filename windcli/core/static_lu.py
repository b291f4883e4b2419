"""Many sparse matrices of one pattern factorised at once: LU with a static elimination order.

The sweep checks thousands of points of one park: their power-flow Jacobians (and the normal
matrices of the KKT checker's least squares) share one sparsity pattern and differ in values.
SuperLU factorises one block in ~0.2-0.3 ms at 40 turbines however many blocks it is given (a
block-diagonal matrix costs the sum of its blocks), which is more than the solve of a step. Here
the symbolic work is done once per pattern (a minimum-degree order, the filled pattern, the
elimination tree) and the numeric factorisation of all matrices is vectorised over the matrices:
the pivots of one level of the elimination tree (nodes none of which depends on another) are
eliminated together, so the Python work is a few numpy operations per level, not per matrix
[Dav06, ch. 4 (elimination tree), ch. 7 (ordering)].

No pivoting: the order is chosen for sparsity alone. That is exact for symmetric positive
definite matrices (the normal matrices A^T A + delta I: Cholesky's stability, [Hig02, ch. 10]);
for other matrices (the power-flow Jacobian) the caller checks each solution's residual and
solves a matrix whose residual is not at round-off again with a pivoting LU (scipy's SuperLU).

[Dav06] T. A. Davis, Direct Methods for Sparse Linear Systems, SIAM, 2006.
[Hig02] N. J. Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., SIAM, 2002.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from windcli.core.types import FloatArray, IntArray


def minimum_degree_order(adj: list[set[int]]) -> list[int]:
    """A minimum-degree elimination order of the graph ``adj`` (neighbour sets, no self loops),
    ties broken by the lower index: at each step the node with the fewest neighbours among the
    nodes not yet eliminated goes next, and its neighbours become a clique (the fill). A heap
    with lazy deletion keeps it O((nodes + fill) log nodes)."""
    graph = [set(a) for a in adj]
    heap = [(len(g), i) for i, g in enumerate(graph)]
    heapq.heapify(heap)
    done = [False] * len(graph)
    order = []
    while heap:
        deg, k = heapq.heappop(heap)
        if done[k] or deg != len(graph[k]):
            continue  # eliminated, or an entry from before its degree changed
        nbrs = graph[k]
        for i in nbrs:
            graph[i].discard(k)
            graph[i] |= nbrs - {i}
            heapq.heappush(heap, (len(graph[i]), i))
        done[k] = True
        order.append(k)
        graph[k] = set()
    return order


def run_sum(starts: IntArray, size: int) -> sp.csr_matrix:
    """The 0/1 matrix that sums the runs of ``size`` sorted entries beginning at ``starts``:
    (runs x size); a CSR product with the (entries, matrices) values sums each run in order,
    ~10x faster than np.add.reduceat along the first axis (measured: 5454 x 256, 1500 runs)."""
    run = np.zeros(size, dtype=np.int64)
    if size:
        run[starts[1:]] = 1
        run = np.cumsum(run)
    return sp.csr_matrix((np.ones(size), (run, np.arange(size))), shape=(starts.size, size))


@dataclass(frozen=True)
class _Level:
    """The nodes of one level of the elimination tree and the entries their elimination uses."""

    nodes: IntArray  #: the pivots
    diag: IntArray  #: the slot of each pivot's diagonal
    l_slot: IntArray  #: the L entries (i, k) of these pivots (k in nodes, i eliminated later)
    l_diag: IntArray  #: the diagonal slot of each L entry's pivot
    upd_l: IntArray  #: per update A[i, j] -= L[i, k] U[k, j]: the slot of L[i, k]
    upd_u: IntArray  #: ... of U[k, j]
    upd_sum: sp.csr_matrix  #: updates sorted by target: the sum of each target's run
    upd_target: IntArray  #: the slot each run updates
    fwd_sum: sp.csr_matrix  #: L entries sorted by row i: the sum per row (forward substitution)
    fwd_row: IntArray  #: the row of each run
    fwd_l: IntArray  #: L slots in that order
    fwd_col: IntArray  #: their pivot k
    bwd_sum: sp.csr_matrix  #: U entries (k, j) sorted by k: the sum per pivot (back substitution)
    bwd_node: IntArray  #: the pivot of each run
    bwd_u: IntArray  #: U slots in that order
    bwd_col: IntArray  #: their column j


class StaticLU:
    """LU factors, without pivoting, of many n x n matrices with one pattern.

    Parameters
    ----------
    rows, cols : int arrays
        The pattern's entries (duplicates allowed; made structurally symmetric here).
    n : int
        The order of the matrices.

    Use :meth:`factor` with the values of every matrix at ``rows``, ``cols`` (shape (matrices,
    entries)), then :meth:`solve`.
    """

    def __init__(self, rows: IntArray, cols: IntArray, n: int) -> None:
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        self.n = n
        adj: list[set[int]] = [set() for _ in range(n)]
        for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
            if i != j:
                adj[i].add(j)
                adj[j].add(i)
        order = minimum_degree_order(adj)
        rank = np.empty(n, dtype=np.int64)
        rank[order] = np.arange(n)
        # symbolic elimination: the filled pattern and what each pivot updates
        filled = [set(a) for a in adj]
        later: list[list[int]] = [[] for _ in range(n)]
        for k in order:
            nb = sorted(i for i in filled[k] if rank[i] > rank[k])
            later[k] = nb
            for a in nb:
                filled[a].update(b for b in nb if b != a)
        slot: dict[tuple[int, int], int] = {}
        for i in range(n):
            slot[(i, i)] = len(slot)
            for j in sorted(filled[i]):
                slot[(i, j)] = len(slot)
        self.n_slot = len(slot)
        self.src = np.array(
            [slot[(i, j)] for i, j in zip(rows.tolist(), cols.tolist(), strict=True)],
            dtype=np.int64,
        )
        self._src_unique = bool(np.unique(self.src).size == self.src.size)
        # levels: a node's height in the elimination tree (its parent is its first later node)
        height = np.zeros(n, dtype=np.int64)
        for k in order:
            if later[k]:
                p = min(later[k], key=lambda i: rank[i])
                height[p] = max(height[p], height[k] + 1)
        self.levels = [
            self._level(np.flatnonzero(height == h), later, slot)
            for h in range(int(height.max()) + 1 if n else 0)
        ]

    @staticmethod
    def _level(nodes: IntArray, later: list[list[int]], slot: dict[tuple[int, int], int]) -> _Level:
        l_slot, l_diag, l_row, l_col = [], [], [], []
        u_slot, u_node, u_col = [], [], []
        upd = []
        for k in nodes.tolist():
            d = slot[(k, k)]
            for i in later[k]:
                l_slot.append(slot[(i, k)])
                l_diag.append(d)
                l_row.append(i)
                l_col.append(k)
                u_slot.append(slot[(k, i)])
                u_node.append(k)
                u_col.append(i)
            for i in later[k]:
                for j in later[k]:
                    upd.append((slot[(i, j)], slot[(i, k)], slot[(k, j)]))
        upd.sort()
        tgt = np.array([u[0] for u in upd], dtype=np.int64)
        starts = np.flatnonzero(np.r_[True, tgt[1:] != tgt[:-1]]) if tgt.size else tgt
        fo = np.argsort(np.array(l_row, dtype=np.int64), kind="stable")
        fr = np.array(l_row, dtype=np.int64)[fo]
        f_starts = np.flatnonzero(np.r_[True, fr[1:] != fr[:-1]]) if fr.size else fr
        bo = np.argsort(np.array(u_node, dtype=np.int64), kind="stable")
        bn = np.array(u_node, dtype=np.int64)[bo]
        b_starts = np.flatnonzero(np.r_[True, bn[1:] != bn[:-1]]) if bn.size else bn

        def arr(v: list[int]) -> IntArray:
            return np.array(v, dtype=np.int64)

        return _Level(
            nodes=nodes.astype(np.int64),
            diag=arr([slot[(k, k)] for k in nodes.tolist()]),
            l_slot=arr(l_slot),
            l_diag=arr(l_diag),
            upd_l=arr([u[1] for u in upd]),
            upd_u=arr([u[2] for u in upd]),
            upd_sum=run_sum(starts, tgt.size),
            upd_target=tgt[starts] if tgt.size else tgt,
            fwd_sum=run_sum(f_starts, fr.size),
            fwd_row=fr[f_starts] if fr.size else fr,
            fwd_l=arr(l_slot)[fo],
            fwd_col=arr(l_col)[fo],
            bwd_sum=run_sum(b_starts, bn.size),
            bwd_node=bn[b_starts] if bn.size else bn,
            bwd_u=arr(u_slot)[bo],
            bwd_col=arr(u_col)[bo],
        )

    def factor(self, values: FloatArray, *, entry_major: bool = False) -> FloatArray:
        """The LU factors (L unit lower, U upper, in one slot array) of every matrix: ``values``
        (matrices, entries) are the entries at the pattern's ``rows``, ``cols`` (summed where
        they repeat); with ``entry_major`` they are given as (entries, matrices). Non-finite
        where a pivot vanishes. Slot-major, shape (slots, matrices): each gather below then
        reads contiguous rows."""
        vt = values if entry_major else values.T
        n_mat = vt.shape[1]
        f = np.zeros((self.n_slot, n_mat))
        if self._src_unique:
            f[self.src] = vt
        else:
            np.add.at(f, self.src, vt)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for lev in self.levels:
                if lev.l_slot.size:
                    f[lev.l_slot] /= f[lev.l_diag]
                if lev.upd_l.size:
                    prod = f[lev.upd_l] * f[lev.upd_u]
                    f[lev.upd_target] -= lev.upd_sum @ prod
        return f

    def solve(self, f: FloatArray, rhs: FloatArray) -> FloatArray:
        """x with A x = rhs for every matrix (rows of ``rhs``, shape (matrices, n)), from
        :meth:`factor`'s ``f``."""
        x = np.array(np.asarray(rhs, dtype=float).T)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for lev in self.levels:  # forward: L y = rhs, the leaves first
                if lev.fwd_l.size:
                    prod = f[lev.fwd_l] * x[lev.fwd_col]
                    x[lev.fwd_row] -= lev.fwd_sum @ prod
            for lev in reversed(self.levels):  # backward: U x = y, the root first
                if lev.bwd_u.size:
                    prod = f[lev.bwd_u] * x[lev.bwd_col]
                    x[lev.bwd_node] -= lev.bwd_sum @ prod
                x[lev.nodes] /= f[lev.diag]
        return np.ascontiguousarray(x.T)

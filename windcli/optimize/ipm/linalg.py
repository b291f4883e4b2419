"""The batched linear algebra of the batched interior point method
(:mod:`windcli.optimize.ipm.batched`): the augmented systems

    K_b = [[W_b + Sigma_b + dw_b I, J_b^T], [J_b, -dc I]]

of many blocks of one pattern, factorised and solved together, with each block's inertia.

* :class:`NullSpaceKKT`: small blocks, dense and batched, by the null-space method;
* :class:`BatchLDL`: our own L D L^T in one fill-reducing order, vectorised over the blocks level
  by level of the elimination tree (its hot loops compiled in _batch_ldl.c, :func:`ldl_path`);
* :class:`BlockKKT`: SuperLU on the block-diagonal matrix of all blocks (kept for comparison);
* :class:`PerPathKKT`: routes each block to its path as the serial method would choose it.

docs/ipm.md, "Batched solves", has the measured choice. References: those of
:mod:`windcli.optimize.ipm.serial`.
"""

from __future__ import annotations

import importlib
import os
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from windcli.core.pattern import Pattern
from windcli.core.types import BoolArray, FloatArray, IntArray, Triplets
from windcli.optimize.ipm.interface import BatchNonlinearProgram, IPMOptions

#: the sparse path's factorisation: "ldl" (BatchLDL) or "superlu" (BlockKKT, for comparison)
_SPARSE = "ldl"


def _kkt_triplets(n: int, m: int, w_pattern: Triplets, j_pattern: Triplets) -> Triplets:
    """Rows and columns of K = [[W + diag, J^T], [J, -dc I]]'s triplets: W's, the n diagonal
    entries, J's, J^T's and the m diagonal entries, in that order (the order the value arrays
    of the factorisations follow)."""
    wr, wc = w_pattern
    jr, jc = j_pattern
    dn, dm = np.arange(n), n + np.arange(m)
    rows = np.concatenate([wr, dn, n + jr, jc, dm]).astype(np.int64)
    cols = np.concatenate([wc, dn, jc, n + jr, dm]).astype(np.int64)
    return rows, cols


def scatter(values: FloatArray, index: IntArray, size: int) -> FloatArray:
    """out[b, index[e]] += values[b, e] for every block b (one bincount)."""
    k = values.shape[0]
    out = np.bincount(_scatter_key(index, k, size), weights=values.ravel(), minlength=k * size)
    return np.asarray(out, dtype=float).reshape(k, size)


#: scatter's bincount keys by (index array, k, size), the index array held and compared by
#: identity (a pattern's, never written): the same key at every iteration of a batch, not
#: rebuilt, a (k, entries) array, at every call
_SCATTER_KEYS: dict[tuple[int, int, int], tuple[IntArray, IntArray]] = {}


def _scatter_key(index: IntArray, k: int, size: int) -> IntArray:
    """(arange(k)[:, None] * size + index[None, :]).ravel(), kept for the next call."""
    at = (id(index), k, size)
    hit = _SCATTER_KEYS.get(at)
    if hit is not None and hit[0] is index:
        return hit[1]
    key = (np.arange(k)[:, None] * size + index[None, :]).ravel()
    if len(_SCATTER_KEYS) >= 64:
        _SCATTER_KEYS.pop(next(iter(_SCATTER_KEYS)))
    _SCATTER_KEYS[at] = (index, key)
    return key


def _fill_reducing_order(mat: sp.csc_matrix) -> IntArray:
    """SuperLU's MMD order on A^T + A with static diagonal pivots (what the serial sparse path
    uses): old index -> new position; the natural order where SuperLU stops (singular)."""
    try:
        lu = spla.splu(
            mat, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
        )
    except RuntimeError:
        return np.arange(mat.shape[0], dtype=np.int64)
    return np.asarray(lu.perm_c, dtype=np.int64)


class _SparseKKT:
    """What the two sparse factorisations of the blocks (:class:`BlockKKT`, :class:`BatchLDL`)
    share: their settings, an iteration's values (:meth:`begin`) and the counters. The
    structure of the patterns is each one's own (:meth:`_build`), and so is what
    :meth:`begin` forgets (:meth:`_forget`).

    Parameters
    ----------
    n, m : int
        Variables and equality rows of a block (K is (n + m) x (n + m)).
    w_pattern, j_pattern : Triplets
        (rows, columns) of W's triplets (both triangles) and of J's.
    delta_c : float
        The dual regularisation (the (2,2) block -dc I).
    refine_steps : int
        At most this many steps of iterative refinement per solve.
    """

    n: int
    m: int

    def __init__(
        self,
        n: int,
        m: int,
        w_pattern: Triplets,
        j_pattern: Triplets,
        delta_c: float,
        refine_steps: int,
    ) -> None:
        self.delta_c = delta_c
        self.refine_steps = refine_steps
        self.factorisations = 0
        self._build(n, m, w_pattern, j_pattern)

    def _build(self, n: int, m: int, w_pattern: Triplets, j_pattern: Triplets) -> None:
        """The structure of K's pattern (n, m and the blocks' W and J triplets)."""
        raise NotImplementedError

    def _forget(self, k: int) -> None:
        """Forget the factors: a new iteration with k blocks."""
        raise NotImplementedError

    def begin(self, w: FloatArray, diag: FloatArray, jd: FloatArray, free: BoolArray) -> None:
        """A new iteration with k blocks (positions 0..k-1): W data, the (1,1) block's
        diagonal additions without delta_w (Sigma; 1 for a fixed variable), J data and the
        free variables of each block. Forgets the factors."""
        self._w, self._diag, self._jd, self._free = w, diag, jd, free
        self._forget(w.shape[0])


class BlockKKT(_SparseKKT):
    """The augmented systems of many blocks, factorised together.

    Per block K = [[W + Sigma + dw I, J^T], [J, -dc I]] on one fixed pattern. The blocks
    handed to :meth:`factorise` form one block-diagonal CSC matrix in the per-block
    fill-reducing order of the first factorisation; one SuperLU call with diagonal pivots
    (``SymmetricMode``, threshold 0) factors it, and the pivot signs counted per block are each
    block's inertia. A later :meth:`factorise` of some of the blocks (the inertia correction)
    makes a new factor for them; :meth:`solve` takes each block from the last factor that holds
    it.
    """

    def _build(self, n: int, m: int, w_pattern: Triplets, j_pattern: Triplets) -> None:
        self.n, self.m, self.size = n, m, n + m
        self._rows, self._cols = _kkt_triplets(n, m, w_pattern, j_pattern)
        self.perm: IntArray | None = None  # new position -> old index (per block)
        self.inv_perm: IntArray | None = None
        self._set_pattern(self._rows, self._cols)
        self.refinements = 0
        self.solves = 0
        self._groups: list[tuple[IntArray, spla.SuperLU, sp.csc_matrix]] = []
        self._owner = np.zeros(0, dtype=np.int64)  # group of each position of the batch
        self._slot_in_group = np.zeros(0, dtype=np.int64)

    def _set_pattern(self, rows: IntArray, cols: IntArray) -> None:
        pat = Pattern.from_triplets(rows, cols, (self.size, self.size))
        self._pattern = pat
        self._sum = sp.csr_matrix(
            (np.ones(pat.slot.size), (np.arange(pat.slot.size), pat.slot)),
            shape=(pat.slot.size, pat.nnz),
        ).T.tocsr()  # (nnz, n_triplets): data = S @ values

    def values(self, w_data: FloatArray, diag: FloatArray, j_data: FloatArray) -> FloatArray:
        """Triplet values (k, n_triplets) of the blocks' K (diag: the (1,1) block's diagonal
        additions, Sigma + dw, per block)."""
        k = w_data.shape[0]
        return np.hstack([w_data, diag, j_data, j_data, np.full((k, self.m), -self.delta_c)])

    def _forget(self, k: int) -> None:
        self._groups = []
        self._owner = np.full(k, -1, dtype=np.int64)
        self._slot_in_group = np.zeros(k, dtype=np.int64)

    def factorise_with(
        self, delta_w: FloatArray, positions: IntArray
    ) -> tuple[BoolArray, BoolArray]:
        """Factorise the blocks at ``positions`` with primal regularisations ``delta_w``."""
        p = positions
        diag = np.where(self._free[p], self._diag[p] + delta_w[:, None], 1.0)
        return self.factorise(self.values(self._w[p], diag, self._jd[p]), p)

    def _block_matrix(self, data: FloatArray) -> sp.csc_matrix:
        k = data.shape[0]
        pat, nnz, size = self._pattern, self._pattern.nnz, self.size
        indptr = np.concatenate(
            [(pat.indptr[:-1][None, :] + nnz * np.arange(k)[:, None]).ravel(), [k * nnz]]
        )
        indices = (pat.indices[None, :] + size * np.arange(k)[:, None]).ravel()
        mat = sp.csc_matrix((data.ravel(), indices, indptr), shape=(k * size, k * size))
        mat.has_sorted_indices = True
        return mat

    def factorise(self, values: FloatArray, positions: IntArray) -> tuple[BoolArray, BoolArray]:
        """Factorise the blocks at ``positions`` (their triplet values ``values``); return per
        block (ok, right inertia: n positive and m negative pivots)."""
        k, size = positions.size, self.size
        if self.perm is None:
            # the fill-reducing order of one block, as the serial sparse path finds it
            data0 = self._sum @ values[0]
            mat0 = sp.csc_matrix(
                (data0, self._pattern.indices, self._pattern.indptr), shape=(size, size)
            )
            self.inv_perm = _fill_reducing_order(mat0)
            self.perm = np.argsort(self.inv_perm)
            self._set_pattern(self.inv_perm[self._rows], self.inv_perm[self._cols])
        data = np.asarray((self._sum @ values.T).T)
        mat = self._block_matrix(data)
        self.factorisations += 1
        ok = np.all(np.isfinite(data), axis=1)
        right = np.zeros(k, dtype=bool)
        try:
            lu = spla.splu(
                mat, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
            )
        except RuntimeError:
            # exactly singular somewhere: every block of this call counts as failed at this
            # delta_w (the structural cause, a zero pivot of case a's loss variables, is the
            # same in every block; docs/ipm.md)
            return np.zeros(k, dtype=bool), right
        d = lu.U.diagonal()
        perm_c = np.asarray(lu.perm_c, dtype=np.int64)
        perm_r = np.asarray(lu.perm_r, dtype=np.int64)
        block_of_pos = np.argsort(perm_c) // size  # pivot position -> block (slot in this call)
        bad = ~np.isfinite(d) | (d == 0.0)
        bad_blocks = np.zeros(k, dtype=bool)
        bad_blocks[block_of_pos[bad]] = True
        offdiag = np.flatnonzero(perm_r != perm_c)  # old indices pivoted off the diagonal
        bad_blocks[offdiag // size] = True
        npos = np.bincount(block_of_pos, weights=(d > 0), minlength=k)
        nneg = np.bincount(block_of_pos, weights=(d < 0), minlength=k)
        ok &= ~bad_blocks
        right = ok & (npos == self.n) & (nneg == self.m)
        g = len(self._groups)
        self._groups.append((positions, lu, mat))
        self._owner[positions[ok]] = g
        self._slot_in_group[positions[ok]] = np.flatnonzero(ok)
        return ok, right

    def solve(self, rhs: FloatArray, positions: IntArray) -> FloatArray:
        """Solve the unregularised systems of the blocks at ``positions`` (rhs (k, N), natural
        order) by refinement on their regularised factors."""
        out = np.zeros_like(rhs)
        assert self.perm is not None and self.inv_perm is not None
        perm, inv_perm, n, size = self.perm, self.inv_perm, self.n, self.size
        lower = perm >= n  # rows of the (2,2) block in permuted order
        owner = self._owner[positions]
        for g, (gpos, lu, mat) in enumerate(self._groups):
            sel = np.flatnonzero(owner == g)
            if sel.size == 0:
                continue
            slots = self._slot_in_group[positions[sel]]
            kg = gpos.size
            rhs_p = np.zeros((kg, size))
            rhs_p[slots] = rhs[sel][:, perm]
            norm = np.maximum(np.max(np.abs(rhs_p), axis=1), 1e-300)
            sol = np.asarray(lu.solve(rhs_p.ravel())).reshape(kg, size)
            self.solves += 1
            for _ in range(self.refine_steps):
                res = (rhs_p.ravel() - mat @ sol.ravel()).reshape(kg, size)
                res[:, lower] -= self.delta_c * sol[:, lower]
                need = np.max(np.abs(res), axis=1) > 1e-15 * norm
                if not np.any(need[slots]):
                    break
                self.refinements += 1
                res[~need] = 0.0
                sol = sol + np.asarray(lu.solve(res.ravel())).reshape(kg, size)
            out[sel] = sol[slots][:, inv_perm]
        return out


_PAD_MAX = 8  # np.add.reduceat sums groups of up to 8 terms left to right (BatchLDL)
#: BatchLDL factorises and solves an iteration of at most this many blocks by the one-block
#: plan, block after block in one kernel call (plan_factorise_cols, plan_solve_cols: the same
#: floats), more at once by the general entry points: the plan was the faster at every k
#: measured (1-256, docs/ipm.md "Batched fixed cost"), so every batch takes it; 0 sends every
#: batch to the general entry points (the tests' comparisons)
_PLAN_BLOCKS_MAX = 1 << 30


def _load_kernel() -> Any:
    """BatchLDL's hot loops compiled (_batch_ldl.c, the optional extension of setup.py): the
    numpy path's floats bit for bit; None where it was not built or where the environment
    says ``WINDCLI_LDL=numpy`` (to time the numpy path, benchmarks/bench_sweep.py)."""
    if os.environ.get("WINDCLI_LDL", "") == "numpy":
        return None
    try:
        return importlib.import_module("windcli.optimize.ipm._batch_ldl")
    except ImportError:  # pragma: no cover (not built: the numpy path)
        return None


_kernel = _load_kernel()


def ldl_path() -> str:
    """Which path a new :class:`BatchLDL` runs: "c" (the compiled kernel
    windcli/optimize/ipm/_batch_ldl.c, built by ``pip install``) or "numpy" (it was not built).
    Both give the same floats bit for bit (docs/ipm.md, "Batched solves")."""
    return "numpy" if _kernel is None else "c"


def _groups(sorted_keys: IntArray) -> tuple[IntArray, IntArray]:
    """The distinct keys of a sorted array and where each run starts (for np.add.reduceat)."""
    if sorted_keys.size == 0:
        return sorted_keys, np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.concatenate([[True], sorted_keys[1:] != sorted_keys[:-1]]))
    return sorted_keys[starts], starts.astype(np.int64)


_SolveStep = tuple[IntArray, IntArray, IntArray, IntArray]
_SolvePlan = list[_SolveStep]


def _solve_step(
    entries: list[tuple[int, int]], slot: dict[tuple[int, int], int], updated: int
) -> _SolveStep:
    """One level of a triangular solve: the entries (i, j) of L it uses, grouped by the index
    they update (``updated`` 0: the row i, the forward solve; 1: the column j, the backward
    one), each group's terms in their order; returned as (L's slots, the other index, the
    updated indices, where each group starts)."""
    ent = np.array(entries, dtype=np.int64).reshape(-1, 2)
    slots = np.array([slot[e] for e in entries], dtype=np.int64)
    key, other = ent[:, updated], ent[:, 1 - updated]
    o = np.argsort(key, kind="stable")
    uniq, starts = _groups(key[o])
    return slots[o], other[o], uniq, starts


def _elimination_tree(lr: IntArray, lc: IntArray, size: int) -> tuple[list[list[int]], IntArray]:
    """The rows of each column of L (the fill of the lower triangle's triplets lr >= lc) and
    each column's level in the elimination tree (leaves 0; a parent above its children)."""
    a_cols: list[set[int]] = [set() for _ in range(size)]
    for i, j in zip(lr.tolist(), lc.tolist(), strict=True):
        if i > j:
            a_cols[j].add(i)
    children: list[list[int]] = [[] for _ in range(size)]
    l_cols: list[list[int]] = []
    for j in range(size):
        st_ = set(a_cols[j])
        for ch in children[j]:
            st_.update(i for i in l_cols[ch] if i > j)
        col = sorted(st_)
        l_cols.append(col)
        if col:
            children[col[0]].append(j)
    level = np.zeros(size, dtype=np.int64)
    for j in range(size):
        for ch in children[j]:
            level[j] = max(level[j], level[ch] + 1)
    return l_cols, level


def _slots(l_cols: list[list[int]], size: int) -> tuple[dict[tuple[int, int], int], int]:
    """The value slot of each entry L_ij (after the size slots of D) and the number of slots."""
    slot: dict[tuple[int, int], int] = {}
    e = size
    for j in range(size):
        for i in l_cols[j]:
            slot[(i, j)] = e
            e += 1
    return slot, e


#: BatchLDL's structure per pattern (BatchLDL._build), and the attributes it consists of
_LDL_STRUCTURES: dict[tuple[object, ...], dict[str, Any]] = {}
_LDL_STRUCTURE_ATTRS = (
    "n", "m", "size", "n_triplets", "inv_perm", "perm", "_pr", "_pc", "n_slots", "_init",
    "_levels", "_order", "_fwd", "_bwd", "_fs_all", "_bs_all", "_perm_r", "_inv_r", "_pc_r",
    "_kmat", "_lower_rows", "_kf", "_ks", "_init_csr", "_kmat_csr", "_nw", "_nj",
)  # fmt: skip


class BatchLDL(_SparseKKT):
    """The same systems, factorised by our own L D L^T, vectorised over the blocks.

    Every block has the same pattern and, with static diagonal pivots in one fixed
    fill-reducing order, the same elimination: the symbolic factorisation (fill of L, the
    elimination tree) is computed once, and the numeric factorisation runs level by level of
    the elimination tree (the columns of one level do not depend on each other), each level a
    few numpy gathers and one ``np.add.reduceat`` over all blocks at once. The triangular solves
    go level by level too. The order is SuperLU's MMD on A^T + A of the pattern (what the
    serial sparse path uses), so the pivots are the ones SuperLU's static diagonal pivoting
    takes, and the inertia is read from D as there; a zero pivot makes only its own block
    fail. Arrays are slot-major ((slots, k)), so every gather is a contiguous row copy.
    """

    def _build(self, n: int, m: int, w_pattern: Triplets, j_pattern: Triplets) -> None:
        # the structure (order, symbolic factorisation, index arrays) depends on the patterns
        # only: built once per pattern and process (a sweep makes a solver per chunk; 35-40 ms
        # each on 40 turbines), shared read-only
        key = (n, m, *(np.asarray(a, dtype=np.int64).tobytes() for a in (*w_pattern, *j_pattern)))
        cached = _LDL_STRUCTURES.get(key)
        if cached is None:
            self._structure(n, m, w_pattern, j_pattern)
            cached = {a: getattr(self, a) for a in _LDL_STRUCTURE_ATTRS}
            if len(_LDL_STRUCTURES) >= 16:
                _LDL_STRUCTURES.pop(next(iter(_LDL_STRUCTURES)))
            _LDL_STRUCTURES[key] = cached
        self._adopt(cached)

    def _adopt(self, cached: dict[str, Any]) -> None:
        """Take the structure ``cached`` (shared, read only) as this solver's."""
        self._kern = _kernel
        #: the path this solver runs, "c" or "numpy" (:func:`ldl_path`)
        self.path = "numpy" if self._kern is None else "c"
        self.__dict__.update(cached)
        #: the structure's shared attributes, where the one-block plan is kept once made
        self._shared = cached
        self._one: tuple[FloatArray, ...] | None = None  # factorise_block's buffers
        self._block_factor = False  #: the last factorisation was factorise_block's, by the plan
        #: the plan's k-block factor (lf, lb, dr, kv, one row per block) and its scratch (vt, s),
        #: kept across iterations (rows for the most blocks seen)
        self._cols: tuple[FloatArray, ...] | None = None
        self._cols_factor = False  #: this iteration's factor is the plan's, in _cols

    @classmethod
    def sharing(cls, other: BatchLDL, delta_c: float, refine_steps: int) -> BatchLDL:
        """A new solver with ``other``'s structure (shared, read only) and these settings, as
        ``BatchLDL(n, m, w_pattern, j_pattern, delta_c, refine_steps)`` of ``other``'s patterns
        makes it, without the patterns' key (their bytes, hashed: a few hundred microseconds
        on the ROWP, a tenth of a short serial solve); factors, buffers and counts its own."""
        new = cls.__new__(cls)
        new.delta_c, new.refine_steps, new.factorisations = delta_c, refine_steps, 0
        new._adopt(other._shared)
        return new

    def _structure(self, n: int, m: int, w_pattern: Triplets, j_pattern: Triplets) -> None:
        self.n, self.m, self.size = n, m, n + m
        size = self.size
        rows, cols = _kkt_triplets(n, m, w_pattern, j_pattern)
        self.n_triplets = rows.size
        self._nw, self._nj = int(np.size(w_pattern[0])), int(np.size(j_pattern[0]))
        # the fill-reducing order (structural: values only keep SuperLU from stopping)
        pat = Pattern.from_triplets(rows, cols, (size, size))
        probe = np.where(rows == cols, np.where(rows < n, 10.0, -10.0), 1e-3)
        data = np.bincount(pat.slot, weights=probe, minlength=pat.nnz)
        mat = sp.csc_matrix((data, pat.indices, pat.indptr), shape=(size, size))
        inv_perm = _fill_reducing_order(mat)
        self.inv_perm = inv_perm  # old index -> new position
        self.perm = np.argsort(inv_perm)  # new position -> old index
        pr, pc = inv_perm[rows], inv_perm[cols]
        self._pr, self._pc = pr, pc
        self._symbolic(pr, pc)
        self._pack()

    def _pack(self) -> None:
        """The levels as flat int64 arrays and a table per level, for the compiled kernel
        (_batch_ldl.c): the same index arrays as the numpy path's, concatenated."""
        i64 = np.int64
        meta: list[list[int]] = []
        parts: dict[str, list[IntArray]] = {
            k: [] for k in ("pp", "q", "kk", "st", "uq", "ls", "lj")
        }
        at = {"pp": 0, "st": 0, "ls": 0}
        for pp, q, kk, starts, width, uniq, ls, lj in self._levels:
            meta.append([at["pp"], pp.size, at["st"], uniq.size, width, at["ls"], ls.size])
            for key, a in (("pp", pp), ("q", q), ("kk", kk), ("st", starts), ("uq", uniq)):
                parts[key].append(a)
            parts["ls"].append(ls)
            parts["lj"].append(lj)
            at["pp"] += pp.size
            at["st"] += uniq.size
            at["ls"] += ls.size

        def cat(a: list[IntArray]) -> IntArray:
            return np.ascontiguousarray(np.concatenate(a) if a else np.zeros(0), dtype=i64)

        self._kf = (np.array(meta, dtype=i64).reshape(-1, 7), *(cat(parts[k]) for k in parts))
        solves: list[IntArray] = []
        for steps in (self._fwd, self._bwd):
            m_: list[list[int]] = []
            idx_: list[IntArray] = []
            st_: list[IntArray] = []
            io = so = 0
            for lo, hi, idx, st, v0, v1, w in steps:
                m_.append([lo, hi, io, so, v0, v1, w])
                idx_.append(idx)
                st_.append(st)
                io += idx.size
                so += st.size
            solves += [np.array(m_, dtype=i64).reshape(-1, 7), cat(idx_), cat(st_)]
        self._ks = tuple(solves)
        self._init_csr = (
            self._init.indptr.astype(i64),
            self._init.indices.astype(i64),
            np.ascontiguousarray(self._init.data, dtype=float),
        )
        lower = np.zeros(self.size, dtype=i64)
        lower[self._lower_rows] = 1
        self._kmat_csr = (
            self._kmat.indptr.astype(i64),
            self._kmat.indices.astype(i64),
            np.ascontiguousarray(self._kmat.data, dtype=float),
            np.ascontiguousarray(self._pc_r, dtype=i64),
            lower,
        )

    def _symbolic(self, pr: IntArray, pc: IntArray) -> None:
        """The symbolic factorisation of K's pattern in its fill-reducing order (triplet rows
        ``pr``, columns ``pc``): the fill of L and the elimination tree, the slots of D and L,
        the numeric factorisation's and the solves' plans level by level of the tree, and the
        solves' level order."""
        size = self.size
        lower = pr >= pc
        lr, lc = pr[lower], pc[lower]
        l_cols, level = _elimination_tree(lr, lc, size)
        slot, self.n_slots = _slots(l_cols, size)
        # initial values: the lower triangle's triplets summed into D and L slots
        tgt = np.array(
            [j if i == j else slot[(i, j)] for i, j in zip(lr.tolist(), lc.tolist(), strict=True)],
            dtype=np.int64,
        )
        trip = np.flatnonzero(lower)
        self._init = sp.csr_matrix(
            (np.ones(trip.size), (tgt, trip)), shape=(self.n_slots + 1, self.n_triplets)
        )  # the last slot stays zero: the padding of the solves' gathers
        fwd, bwd = self._level_plans(l_cols, level, slot)
        self._solve_order(l_cols, level, fwd, bwd)

    def _level_plans(
        self, l_cols: list[list[int]], level: IntArray, slot: dict[tuple[int, int], int]
    ) -> tuple[_SolvePlan, _SolvePlan]:
        """The numeric factorisation's updates per level of the elimination tree (set as
        ``_levels``) and the forward and backward solves' entries per level (returned)."""
        size = self.size
        # rows of L: for each j, the columns k < j with L_jk != 0
        l_rows: list[list[int]] = [[] for _ in range(size)]
        for k, col in enumerate(l_cols):
            for i in col:
                l_rows[i].append(k)
        n_levels = int(level.max()) + 1 if size else 0
        self._levels: list[
            tuple[IntArray, IntArray, IntArray, IntArray, int, IntArray, IntArray, IntArray]
        ] = []
        fwd: _SolvePlan = []
        bwd: _SolvePlan = []
        for lev in range(n_levels):
            cols_l = np.flatnonzero(level == lev)
            t, p_, q, kk = [], [], [], []
            for j in cols_l.tolist():
                for k in l_rows[j]:
                    qs = slot[(j, k)]
                    for i in l_cols[k]:
                        if i < j:
                            continue
                        t.append(j if i == j else slot[(i, j)])
                        p_.append(qs if i == j else slot[(i, k)])
                        q.append(qs)
                        kk.append(k)
            ta = np.array(t, dtype=np.int64)
            o = np.argsort(ta, kind="stable")
            uniq, starts = _groups(ta[o])
            ls = np.array(
                [slot[(i, j)] for j in cols_l.tolist() for i in l_cols[j]], dtype=np.int64
            )
            lj = np.array([j for j in cols_l.tolist() for _ in l_cols[j]], dtype=np.int64)
            self._levels.append(
                (
                    *self._padded(
                        starts,
                        np.array(p_, dtype=np.int64)[o],
                        np.array(q, dtype=np.int64)[o],
                        np.array(kk, dtype=np.int64)[o],
                    ),
                    uniq,
                    ls,
                    lj,
                )
            )
            # forward solve: rows j of this level, entries L_jk, each updating its row j
            fwd.append(_solve_step([(j, k) for j in cols_l.tolist() for k in l_rows[j]], slot, 0))
            # backward solve: columns k of this level, entries L_ik, each updating its column k
            bwd.append(_solve_step([(i, k) for k in cols_l.tolist() for i in l_cols[k]], slot, 1))
        return fwd, bwd

    def _solve_order(
        self, l_cols: list[list[int]], level: IntArray, fwd: _SolvePlan, bwd: _SolvePlan
    ) -> None:
        """The solves' plans in level order (below), and the permutations to and from it."""
        size = self.size
        # The solves run in "level order": the columns renumbered level by level (children
        # before parents, so a topological order of the tree), the roots last in each level.
        # Then the rows a level updates are one contiguous range (a slice, no gather or
        # scatter) and L's values are gathered once per factorisation, in solve order. The
        # sums keep their terms and their order, so the results are those of the permuted
        # order bit for bit.
        has_parent = np.array([bool(c) for c in l_cols], dtype=bool)
        order = np.lexsort((~has_parent, level)) if size else np.zeros(0, dtype=np.int64)
        rank = np.empty(size, dtype=np.int64)
        rank[order] = np.arange(size)
        self._order = order.astype(np.int64)
        self._fwd: list[tuple[int, int, IntArray, IntArray, int, int, int]] = []
        self._bwd: list[tuple[int, int, IntArray, IntArray, int, int, int]] = []
        fs_all: list[IntArray] = []
        bs_all: list[IntArray] = []
        for steps, out, vals_all in ((fwd, self._fwd, fs_all), (bwd, self._bwd, bs_all)):
            at = 0
            for ls_, other, uniq, starts in steps:
                if ls_.size == 0:
                    continue
                # the groups in rank order (a stable sort keeps each group's terms in order)
                grp = np.repeat(np.arange(uniq.size), np.diff(np.append(starts, ls_.size)))
                go = np.argsort(rank[uniq], kind="stable")
                new_pos = np.empty(uniq.size, dtype=np.int64)
                new_pos[go] = np.arange(uniq.size)
                o = np.argsort(new_pos[grp], kind="stable")
                ru = rank[uniq][go]
                if not np.array_equal(ru, np.arange(ru[0], ru[0] + ru.size)):
                    raise AssertionError("a level's rows are not contiguous in level order")
                gs = new_pos[grp][o]
                _, st = _groups(gs)
                width = int(np.max(np.diff(np.append(st, gs.size))))
                lo, hi = int(ru[0]), int(ru[-1]) + 1
                if width > _PAD_MAX:
                    out.append((lo, hi, rank[other[o]], st, at, at + ls_.size, 0))
                    vals_all.append(ls_[o])
                    at += ls_.size
                    continue
                # np.add.reduceat sums a group of g <= 8 terms as t_0 + (t_1 + ... + t_g-1),
                # the inner sum left to right: so does t_first + sum(rest, axis=1) over the
                # rest padded with zero terms (the zero slot times the zero row of y), in
                # whole-level operations, the same sums bit for bit (zero's sign aside)
                in_grp = np.arange(gs.size) - st[gs]
                first = in_grp == 0
                o_rest = np.full((uniq.size, width - 1), size, dtype=np.int64)
                s_rest = np.full((uniq.size, width - 1), self.n_slots, dtype=np.int64)
                o_rest[gs[~first], in_grp[~first] - 1] = rank[other[o]][~first]
                s_rest[gs[~first], in_grp[~first] - 1] = ls_[o][~first]
                idx = np.concatenate([rank[other[o]][first], o_rest.ravel()])
                sl = np.concatenate([ls_[o][first], s_rest.ravel()])
                out.append((lo, hi, idx, st, at, at + sl.size, width))
                vals_all.append(sl)
                at += sl.size
        self._fs_all = np.concatenate(fs_all) if fs_all else np.zeros(0, dtype=np.int64)
        self._bs_all = np.concatenate(bs_all) if bs_all else np.zeros(0, dtype=np.int64)
        perm_r = self.perm[order]  # level-order position -> old index
        self._perm_r = perm_r
        self._inv_r = rank[self.inv_perm]  # old index -> level-order position
        self._pc_r = rank[self._pc]
        # K x in level order, for the refinement (all triplets, both triangles)
        self._kmat = sp.csr_matrix(
            (np.ones(self.n_triplets), (rank[self._pr], np.arange(self.n_triplets))),
            shape=(size, self.n_triplets),
        )
        self._lower_rows = np.flatnonzero(perm_r >= self.n)  # (2,2) block, level order

    def _padded(
        self, starts: IntArray, p_: IntArray, q: IntArray, kk: IntArray
    ) -> tuple[IntArray, IntArray, IntArray, IntArray, int]:
        """A level's update terms as the solves pad them (see there): (p, q, kk, starts, width),
        width 0 where a group has more than _PAD_MAX terms (then np.add.reduceat)."""
        if p_.size == 0:
            return p_, q, kk, starts, 0
        sizes = np.diff(np.append(starts, p_.size))
        width = int(sizes.max())
        if width > _PAD_MAX:
            return p_, q, kk, starts, 0
        gs = np.repeat(np.arange(starts.size), sizes)
        col = np.arange(p_.size) - starts[gs]
        first = col == 0
        out = []
        for a in (p_, q, kk):
            rest = np.full((starts.size, width - 1), self.n_slots, dtype=np.int64)
            rest[gs[~first], col[~first] - 1] = a[~first]
            out.append(np.concatenate([a[first], rest.ravel()]))
        return out[0], out[1], out[2], starts, width

    def _forget(self, k: int) -> None:
        self._k = k
        self._block_factor = False  # factorise_block's factor is not this one
        self._cols_factor = False
        # the factor's arrays are made by the first factorisation (_keep): a factorisation of
        # all blocks, the usual case, keeps its own arrays, and zeroing four (entries, k)
        # arrays per iteration here cost about 1 % of a 40-turbine sweep
        self._made = False

    def factorise_with(
        self, delta_w: FloatArray, positions: IntArray
    ) -> tuple[BoolArray, BoolArray]:
        p = positions
        if (
            self._k <= _PLAN_BLOCKS_MAX
            and hasattr(self._kern, "plan_factorise_cols")  # (a kernel built before: general)
            and self._plan() is not None
        ):
            return self._factorise_cols(delta_w, p)
        self._block_factor = self._cols_factor = False
        self.factorisations += 1
        if p.size == self._k:  # all blocks, in their order (as _keep takes them): no gathers
            w_, d_, jd_, fr_ = self._w, self._diag, self._jd, self._free
        else:
            w_, d_, jd_, fr_ = self._w[p], self._diag[p], self._jd[p], self._free[p]
        diag = np.where(fr_, d_ + delta_w[:, None], 1.0)
        # the triplet values (W, Sigma + dw, J, J^T, -dc), slot-major
        nw, nj = self._w.shape[1], self._jd.shape[1]
        vt = np.empty((self.n_triplets, p.size))
        jt = jd_.T
        vt[:nw] = w_.T
        vt[nw : nw + self.n] = diag.T
        vt[nw + self.n : nw + self.n + nj] = jt
        vt[nw + self.n + nj : nw + self.n + 2 * nj] = jt
        vt[nw + self.n + 2 * nj :] = -self.delta_c
        if self._kern is not None and p.size:
            # the same operations as the numpy path below, in the same order (_batch_ldl.c)
            s = np.empty((self.n_slots + 1, p.size))
            self._kern.csr_matvecs(*self._init_csr, vt, s, p.size)
            self._kern.factorise(s, *self._kf, p.size)
        else:
            s = self._factorise_numpy(vt)
        return self._keep(s, vt, p)

    def _factorise_cols(self, delta_w: FloatArray, p: IntArray) -> tuple[BoolArray, BoolArray]:
        """factorise_with of the blocks at ``p`` of an iteration of at most
        ``_PLAN_BLOCKS_MAX`` blocks, by the one-block plan in one kernel call for all of them
        (_batch_ldl.c ``plan_factorise_cols``): the diagonal as factorise_with
        forms it (1 for a fixed variable), given as sigma with delta_w 0 (the plan adds +0.0,
        which turns a -0.0 into +0.0: the factor's sums start at +0.0, where a zero's sign is
        lost either way, so the same floats), W's values at their own positions. The general
        path's floats: each block's are the plan's, and the plan's are the general path's."""
        plan, sizes = self._plan()  # type: ignore[misc]
        k, cg = self._k, np.ascontiguousarray
        bufs = self._cols
        if bufs is None or bufs[0].shape[0] < k:
            bufs = self._cols = (
                *(np.empty((k, s)) for s in sizes[2:]),
                np.empty(sizes[0]),
                np.empty(sizes[1]),
            )
        lf, lb, dr, kv, vt, s = bufs
        if p.size == k:  # all blocks, in their order (as factorise_with takes them)
            w_, d_, jd_, fr_ = self._w, self._diag, self._jd, self._free
            p = _arange(k)
        else:
            w_, d_, jd_, fr_ = self._w[p], self._diag[p], self._jd[p], self._free[p]
        diag = np.where(fr_, d_ + delta_w[:, None], 1.0)
        inertia = np.empty((p.size, 3), dtype=np.int64)
        self._kern.plan_factorise_cols(
            plan, cg(w_, dtype=np.float64), diag, cg(jd_, dtype=np.float64),
            cg(p, dtype=np.int64), vt, s, lf, lb, dr, kv, inertia, self.delta_c, p.size,
            lf.shape[0],
        )  # fmt: skip
        self.factorisations += 1
        self._cols_factor, self._block_factor = True, False
        ok = inertia[:, 0] != 0
        return ok, ok & (inertia[:, 1] == self.n) & (inertia[:, 2] == self.m)

    def _factorise_numpy(self, vt: FloatArray) -> FloatArray:
        """The numeric factorisation's slots (n_slots + 1, k) by numpy, level by level."""
        s = np.asarray(self._init @ vt)
        with np.errstate(all="ignore"):
            k = vt.shape[1]
            for pp, q, kk, starts, width, uniq, ls, lj in self._levels:
                if pp.size:
                    t = s[pp] * s[q] * s[kk]
                    if width == 0:
                        s[uniq] -= np.add.reduceat(t, starts, axis=0)
                    elif width == 1:
                        s[uniq] -= t
                    else:
                        ng = uniq.size
                        s[uniq] -= t[:ng] + t[ng:].reshape(ng, width - 1, k).sum(axis=1)
                if ls.size:
                    s[ls] /= s[lj]
        return s

    def _keep(self, s: FloatArray, vt: FloatArray, p: IntArray) -> tuple[BoolArray, BoolArray]:
        """Inertia and the factor's values kept for the solves, from the factorised slots."""
        size = self.size
        d = s[:size]
        ok = np.all(np.isfinite(s), axis=0) & np.all(d != 0.0, axis=0)
        npos = np.sum(d > 0, axis=0)
        nneg = np.sum(d < 0, axis=0)
        right = ok & (npos == self.n) & (nneg == self.m)
        # L's values in the solves' order, and D in level order: one gather each per
        # factorisation instead of one per level and solve
        lf, lb, dr = s[self._fs_all], s[self._bs_all], d[self._order]
        if p.size == self._k:  # all blocks (positions are distinct): keep, do not copy
            self._vals, self._lf, self._lb, self._dr = vt, lf, lb, dr
            self._made = True
        else:
            if not self._made:  # a first factorisation of some blocks only
                k = self._k
                self._vals = np.zeros((self.n_triplets, k))
                self._lf = np.zeros((self._fs_all.size, k))
                self._lb = np.zeros((self._bs_all.size, k))
                self._dr = np.zeros((self.size, k))
                self._made = True
            self._vals[:, p] = vt
            self._lf[:, p] = lf
            self._lb[:, p] = lb
            self._dr[:, p] = dr
        return ok, right

    def _solve_reg(
        self, lf: FloatArray, lb: FloatArray, dr: FloatArray, b: FloatArray
    ) -> FloatArray:
        """(L D L^T)^-1 b, all in level order (b (N, k))."""
        size, k = self.size, b.shape[1]
        y = np.empty((size + 1, k))
        y[:size] = b
        y[size] = 0.0  # the padding's row
        if self._kern is not None and k:
            # the same operations as below, in the same order (_batch_ldl.c)
            cg = np.ascontiguousarray
            self._kern.solve(y, cg(lf), cg(lb), cg(dr), *self._ks, k)
            return y[:size]

        def level(
            lv: FloatArray, lo: int, hi: int, idx: IntArray, starts: IntArray, w: int
        ) -> None:
            t = lv * y[idx]
            if w == 0:
                y[lo:hi] -= np.add.reduceat(t, starts, axis=0)
            elif w == 1:
                y[lo:hi] -= t
            else:
                ng = hi - lo
                y[lo:hi] -= t[:ng] + t[ng:].reshape(ng, w - 1, k).sum(axis=1)

        for lo, hi, fk, starts, a, c, w in self._fwd:
            level(lf[a:c], lo, hi, fk, starts, w)
        y[:size] /= dr
        for lo, hi, bj, starts, a, c, w in reversed(self._bwd):
            level(lb[a:c], lo, hi, bj, starts, w)
        return y[:size]

    def solve(self, rhs: FloatArray, positions: IntArray) -> FloatArray:
        """Solve the unregularised systems of the blocks at ``positions`` (rhs (k, N))."""
        p = positions
        if self._cols_factor:  # _factorise_cols' factor: the plan's solves, one call
            lf, lb, dr, kv = self._cols[:4]  # type: ignore[index]
            out = np.empty((p.size, self.size))
            self._kern.plan_solve_cols(
                self._plan()[0],  # type: ignore[index]
                np.ascontiguousarray(rhs, dtype=np.float64), lf, lb, dr, kv,
                np.ascontiguousarray(p, dtype=np.int64), out, self.delta_c, self.refine_steps,
                p.size, lf.shape[0],
            )  # fmt: skip
            return out
        if self._kern is not None and p.size and hasattr(self._kern, "refined_solve_cols"):
            # the lines below in one call, the same operations in the same order, on the
            # factor's columns p without numpy's gathers (_batch_ldl.c)
            cg = np.ascontiguousarray
            out = np.empty((p.size, self.size))
            self._kern.refined_solve_cols(
                cg(rhs, dtype=np.float64),
                out,
                cg(self._lf),
                cg(self._lb),
                cg(self._dr),
                cg(self._vals),
                *self._ks,
                self._perm_r,
                self._inv_r,
                *self._kmat_csr,
                cg(p, dtype=np.int64),
                self.delta_c,
                self.refine_steps,
                p.size,
                self._k,
            )
            return out
        if p.size == self._k:  # all blocks: the factor itself, no copy
            lf, lb, dr, vals = self._lf, self._lb, self._dr, self._vals
        else:
            lf, lb, dr = self._lf[:, p], self._lb[:, p], self._dr[:, p]
            vals = self._vals[:, p]
        b = np.ascontiguousarray(rhs[:, self._perm_r].T)  # (N, k), level order
        norm = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
        with np.errstate(all="ignore"):
            sol = self._solve_reg(lf, lb, dr, b)
            lower = self._lower_rows
            for _ in range(self.refine_steps):
                if self._kern is not None and p.size:  # the same operations (_batch_ldl.c)
                    res = b.copy()
                    cg = np.ascontiguousarray
                    self._kern.kkt_residual(
                        *self._kmat_csr, cg(vals), cg(sol), res, self.delta_c, p.size
                    )
                else:
                    res = b - self._kmat @ (vals * sol[self._pc_r])
                    res[lower] -= self.delta_c * sol[lower]
                need = np.max(np.abs(res), axis=0) > 1e-15 * norm
                if not np.any(need):
                    break
                res[:, ~need] = 0.0
                # a block refined while its own residual asks for it: one that needs no step
                # keeps its solution (adding the solve of its zeros could flip a -0.0), so
                # that a block's solution is the same whatever the others need, as the
                # kernel's tiles of blocks take it (_batch_ldl.c, refine_tile)
                sol = np.where(need, sol + self._solve_reg(lf, lb, dr, res), sol)
        return np.asarray(sol.T[:, self._inv_r])

    # ---- one block (the serial method's sparse path, serial_ldl.py): one kernel call each
    def _plan(self) -> tuple[Any, tuple[int, ...]] | None:
        """The compiled kernel's one-block plan of this structure (_batch_ldl.c,
        ``serial_plan``: the index arrays of :func:`_one_block_plan`, checked once and copied)
        and the sizes of its factor's buffers, made at the first one-block call and kept with
        the structure; None without the kernel (or with a kernel built before the plan: the
        general path, the same floats)."""
        if self._kern is None or not hasattr(self._kern, "serial_plan"):
            return None
        made = self._shared.get("_kernel_plan")
        if made is None:
            args, sizes = _one_block_plan(self)
            made = self._shared["_kernel_plan"] = (self._kern.serial_plan(*args), sizes)
        return made

    def factorise_block(
        self,
        w_data: FloatArray,
        w_pos: IntArray,
        sigma: FloatArray,
        jd: FloatArray,
        delta_w: float,
    ) -> tuple[bool, int, int]:
        """Factorise one block with every variable free: W's values ``w_data`` summed into the
        structure's W entries at ``w_pos`` (as ``np.add.at`` onto zeros), the diagonal
        ``sigma + delta_w``, J's values ``jd`` (C-contiguous float64 arrays; ``w_pos`` int64);
        return (ok, n_positive, n_negative). By the kernel's one-block plan in one call where
        it is built, else by :meth:`begin` and :meth:`factorise_with` with one block: the same
        floats (the plan's arithmetic is theirs, _batch_ldl.c). Solve with :meth:`solve_block`
        after it."""
        made = self._plan()
        self._block_factor = made is not None
        self._cols_factor = False  # not the k-block factor
        if made is None:
            w_values = np.zeros(self._nw)
            np.add.at(w_values, w_pos, w_data)
            self.begin(w_values[None, :], sigma[None, :], jd[None, :], _all_free(self.n))
            ok, _ = self.factorise_with(np.array([delta_w]), _ZERO_POS)
            d = self._dr[:, 0]
            return bool(ok[0]), int(np.count_nonzero(d > 0)), int(np.count_nonzero(d < 0))
        plan, sizes = made
        one = self._one
        if one is None:  # vt, s (scratch), and the factor: lf, lb, dr, kv
            one = self._one = tuple(np.empty(k) for k in sizes)
        self.factorisations += 1
        ok, n_pos, n_neg = self._kern.serial_factorise(
            plan, w_data, w_pos, sigma, jd, *one, float(delta_w), self.delta_c
        )
        return bool(ok), int(n_pos), int(n_neg)

    def solve_block(self, rhs: FloatArray) -> FloatArray:
        """:meth:`solve` of one block (``rhs`` (N,), C-contiguous float64) with the factor of
        the last :meth:`factorise_block`, in one kernel call where it is built (the same
        floats)."""
        made = self._plan()
        if made is None or not self._block_factor or self._one is None:
            return np.asarray(self.solve(rhs[None, :], _ZERO_POS)[0])
        _, _, lf, lb, dr, kv = self._one
        out = np.empty(self.size)
        self._kern.serial_solve(made[0], rhs, out, lf, lb, dr, kv, self.delta_c, self.refine_steps)
        return out


_ZERO_POS = np.zeros(1, dtype=np.int64)
_ARANGES: dict[int, IntArray] = {}


def _arange(n: int) -> IntArray:
    """np.arange(n) as int64, one array per n (read only)."""
    a = _ARANGES.get(n)
    if a is None:
        a = _ARANGES[n] = np.arange(n, dtype=np.int64)
        a.setflags(write=False)
    return a


def _all_free(n: int) -> BoolArray:
    """One block with every variable free."""
    return np.ones((1, n), dtype=bool)


def _compact_groups(
    ng: int, starts: IntArray, n_terms: int, width: int, real: BoolArray
) -> tuple[IntArray, IntArray, IntArray]:
    """A level's groups as the one-block plan takes them (_batch_ldl.c, ``serial_plan``): the
    mode of each group (0: np.add.reduceat's, width 0; 1: one term; 2: padded to ``width``),
    where its terms start and end in the returned term list, and the term list (indices into
    the level's terms, each group's in order, the padding terms (``real`` False) left out)."""
    if width == 0:
        bounds = np.append(starts, n_terms).astype(np.int64)
        return np.zeros(ng, dtype=np.int64), bounds, np.arange(n_terms, dtype=np.int64)
    if width == 1:
        return np.ones(ng, dtype=np.int64), np.arange(ng + 1, dtype=np.int64), np.arange(ng)
    g = np.arange(ng, dtype=np.int64)
    idx = np.empty((ng, width), dtype=np.int64)
    idx[:, 0] = g
    idx[:, 1:] = ng + g[:, None] * (width - 1) + np.arange(width - 1)[None, :]
    keep = real[idx]
    keep[:, 0] = True  # the first term of a group is never padding
    bounds = np.concatenate([[0], np.cumsum(keep.sum(axis=1))]).astype(np.int64)
    return np.full(ng, 2, dtype=np.int64), bounds, idx[keep]


def _by_length(
    mode: IntArray, bounds: IntArray, terms: IntArray
) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    """A level's groups (:func:`_compact_groups`) reordered by mode and number of terms, their
    terms in that order too: (the order of the groups, their modes, bounds and terms). The
    groups of a level are independent (none reads a row another one writes: what lets numpy
    compute a level's terms at once), so their order changes no number; runs of groups of one
    length make the kernel's loops predictable (measured: the one-block solves and
    factorisation of the ROWP, docs/ipm.md "Cost per iteration")."""
    size = np.diff(bounds)
    order = np.lexsort((size, mode)).astype(np.int64)
    new_bounds = np.concatenate([[0], np.cumsum(size[order])]).astype(np.int64)
    first = np.repeat(bounds[:-1][order], size[order])
    within = np.arange(terms.size) - np.repeat(new_bounds[:-1], size[order])
    return order, mode[order], new_bounds, terms[first + within]


def _one_block_plan(ldl: BatchLDL) -> tuple[tuple[Any, ...], tuple[int, ...]]:
    """The arguments of the kernel's ``serial_plan`` for ``ldl``'s structure (its sizes, the
    initial sum's CSR, the factorisation's groups, D's level order, the solves' groups with
    the slot of each term's L value, the permutations, the refinement's K with each entry's
    row of the solution: padding left out, :func:`_compact_groups`), and the sizes of
    ``serial_factorise``'s buffers (vt, s, lf, lb, dr, kv)."""
    i64 = np.int64
    size, pad = ldl.size, ldl.n_slots

    def cat(parts: list[IntArray]) -> IntArray:
        if not parts:
            return np.zeros(0, dtype=i64)
        return np.ascontiguousarray(np.concatenate(parts), dtype=i64).reshape(-1)

    f_lev, f_grp, f_pp, f_q, f_kk, f_ls, f_lj = ([] for _ in range(7))
    ng_at = nt_at = nd_at = 0
    for pp, q, kk, starts, width, uniq, ls, lj in ldl._levels:
        ng = uniq.size if pp.size else 0
        if ng:
            order, mode, bounds, terms = _by_length(
                *_compact_groups(ng, starts, pp.size, width, pp != pad)
            )
            out = uniq[order]
            f_grp.append(np.stack([out, mode, nt_at + bounds[:-1], nt_at + bounds[1:]], 1))
            f_pp.append(pp[terms])
            f_q.append(q[terms])
            f_kk.append(kk[terms])
            nt_at += terms.size
        f_lev.append(np.array([ng_at, ng_at + ng, nd_at, nd_at + ls.size], dtype=i64))
        f_ls.append(ls)
        f_lj.append(lj)
        ng_at += ng
        nd_at += ls.size

    def solve_plan(
        steps: list[tuple[int, int, IntArray, IntArray, int, int, int]], slots: IntArray
    ) -> list[IntArray]:
        """Levels, groups, the slot of each term's L value and its row of y."""
        lev, grp, vals, idx = [], [], [], []
        g_at = t_at = 0
        for lo, hi, other, st, a, c, w in steps:
            ng = hi - lo
            order, mode, bounds, terms = _by_length(
                *_compact_groups(ng, st, c - a, w, other != size)
            )
            rows = np.arange(lo, hi, dtype=i64)[order]
            grp.append(np.stack([rows, mode, t_at + bounds[:-1], t_at + bounds[1:]], 1))
            vals.append(slots[a + terms])
            idx.append(other[terms])
            lev.append(np.array([g_at, g_at + ng], dtype=i64))
            g_at += ng
            t_at += terms.size
        return [cat(lev), cat(grp), cat(vals), cat(idx)]

    init_ip, init_ix, init_a = ldl._init_csr
    k_ip, k_ix, k_a, pc_r, lower = ldl._kmat_csr
    fwd = solve_plan(ldl._fwd, ldl._fs_all)
    bwd = solve_plan(list(reversed(ldl._bwd)), ldl._bs_all)
    args = (
        ldl.n,
        ldl.m,
        ldl.n_slots,
        ldl._nw,
        ldl._nj,
        init_ip,
        init_ix,
        init_a,
        cat(f_lev),
        cat(f_grp),
        cat(f_pp),
        cat(f_q),
        cat(f_kk),
        cat(f_ls),
        cat(f_lj),
        np.ascontiguousarray(ldl._order, dtype=i64),
        *fwd,
        *bwd,
        np.ascontiguousarray(ldl._perm_r, dtype=i64),
        np.ascontiguousarray(ldl._inv_r, dtype=i64),
        k_ip,
        k_ix,
        k_a,
        np.ascontiguousarray(pc_r[k_ix], dtype=i64),
        lower,
    )
    sizes = (ldl.n_triplets, ldl.n_slots + 1, fwd[2].size, bwd[2].size, size, k_ix.size)
    return args, sizes


def _int64_pattern(pattern: Triplets) -> Triplets:
    """A pattern's rows and columns as int64 arrays (as a problem may give them otherwise)."""
    rows, cols = pattern
    return np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)


class PerPathKKT:
    """Routes each block of ``problem`` to its linear-algebra path, as the serial method chooses
    it for the block's own problem, which has no fixed variables (``fixed`` (B, n);
    optimize/fixed.py): dense (here the null-space method on the problem's ``basis_columns``,
    where it gives them) when its n + m is at most ``dense_threshold``, sparse (here
    :class:`BatchLDL`) above. All blocks of a path share one solver: the sparse path uses the
    fill-reducing order of the whole pattern, with a stopped turbine's P and Q as identity
    rows; the serial method orders its reduced problem instead (docs/ipm.md: what that moves).
    """

    def __init__(self, problem: BatchNonlinearProgram, fixed: BoolArray, opt: IPMOptions) -> None:
        m = problem.m
        self.n, self.m = problem.n, m
        self._wp = _int64_pattern(problem.hessian_pattern)
        self._jp = _int64_pattern(problem.jacobian_pattern)
        self._opt = opt
        basis_attr = getattr(problem, "basis_columns", None)
        basis = None if basis_attr is None else np.asarray(basis_attr, dtype=np.int64)
        self._basis = basis
        n_free = np.sum(~fixed, axis=1)
        dense = (n_free + m <= opt.dense_threshold) & (basis is not None)
        if basis is not None:
            dense &= ~np.any(fixed[:, basis], axis=1)
        self._group = np.where(dense, 0, 1).astype(np.int64)
        groups = np.unique(self._group)
        #: the one path every block of the problem takes, if one (None: both are taken)
        self._single = int(groups[0]) if groups.size == 1 else None
        self._solvers: dict[int, BlockKKT | BatchLDL | NullSpaceKKT] = {}
        self._members: list[tuple[int, IntArray]] = []
        self._local = np.zeros(0, dtype=np.int64)
        self._gpos = np.zeros(0, dtype=np.int64)
        self._one_group: int | None = None  #: this iteration's one path, if one

    @property
    def factorisations(self) -> int:
        return sum(sv.factorisations for sv in self._solvers.values())

    def _make(self, g: int) -> BlockKKT | BatchLDL | NullSpaceKKT:
        n, m, opt = self.n, self.m, self._opt
        if g == 0:
            assert self._basis is not None
            return NullSpaceKKT(n, m, self._wp, self._jp, self._basis)
        if _SPARSE == "superlu":
            return BlockKKT(n, m, self._wp, self._jp, opt.delta_c, opt.refine_steps)
        return BatchLDL(n, m, self._wp, self._jp, opt.delta_c, opt.refine_steps)

    def begin(
        self, w: FloatArray, diag: FloatArray, jd: FloatArray, free: BoolArray, blocks: IntArray
    ) -> None:
        self._one_group = self._single
        if self._one_group is not None:  # every block on one path: no gathers, no scatters
            g = self._one_group
            if g not in self._solvers:
                self._solvers[g] = self._make(g)
            self._solvers[g].begin(w, diag, jd, free)
            return
        grp = self._group[blocks]
        self._gpos = grp
        self._local = np.zeros(blocks.size, dtype=np.int64)
        self._members = []
        for g in np.unique(grp).tolist():
            sel = np.flatnonzero(grp == g)
            self._local[sel] = np.arange(sel.size)
            if g not in self._solvers:
                self._solvers[g] = self._make(g)
            self._solvers[g].begin(w[sel], diag[sel], jd[sel], free[sel])
            self._members.append((g, sel))

    def factorise_with(
        self, delta_w: FloatArray, positions: IntArray
    ) -> tuple[BoolArray, BoolArray]:
        if self._one_group is not None:
            return self._solvers[self._one_group].factorise_with(delta_w, positions)
        ok = np.zeros(positions.size, dtype=bool)
        right = np.zeros(positions.size, dtype=bool)
        grp = self._gpos[positions]
        for g, _ in self._members:
            sel = np.flatnonzero(grp == g)
            if sel.size:
                o, r = self._solvers[g].factorise_with(delta_w[sel], self._local[positions[sel]])
                ok[sel], right[sel] = o, r
        return ok, right

    def solve(self, rhs: FloatArray, positions: IntArray) -> FloatArray:
        if self._one_group is not None:
            return self._solvers[self._one_group].solve(rhs, positions)
        out = np.zeros_like(rhs)
        grp = self._gpos[positions]
        for g, _ in self._members:
            sel = np.flatnonzero(grp == g)
            if sel.size:
                out[sel] = self._solvers[g].solve(rhs[sel], self._local[positions[sel]])
        return out


class NullSpaceKKT:
    """The same systems for small blocks, dense and batched, by the null-space method.

    ``basis`` are m columns of J that form a nonsingular square matrix J_B (for the dispatch:
    the network state, angles, voltages, P_d, Q_d and the losses: the power-flow Jacobian
    extended by identity blocks). With N the other columns, Z = [-J_B^-1 J_N; I] spans the
    null space of J, and K = [[H, J^T], [J, 0]] (H = W + Sigma + dw I) has the inertia
    (n, m, 0) exactly when the reduced Hessian Z^T H Z is positive definite [NW06, sec. 16.2;
    Gould 1985]: its smallest eigenvalue (LAPACK syevd, batched) is the per-block inertia test,
    and R = Z^T H Z with J_B^-1 (both explicit, (k, m, m) and (k, n-m, n-m) stacks) solve
    K exactly: dx = x_p + Z du with x_p = [J_B^-1 r_2; 0], R du = Z^T (r_1 - H x_p), and
    J_B^T dlam = (r_1 - H dx)_B. No dual regularisation and no refinement are needed. Fixed
    variables must be outside the basis (their du is 0).
    """

    def __init__(
        self, n: int, m: int, w_pattern: Triplets, j_pattern: Triplets, basis: IntArray
    ) -> None:
        self.n, self.m = n, m
        self.basis = basis
        self.other = np.setdiff1d(np.arange(n), basis)
        self.nu = self.other.size
        wr, wc = w_pattern
        jr, jc = j_pattern
        self._w_flat = wr * n + wc
        # J's entries straight into J_B (k, m, m) and J_N (k, m, nu), each C order: J
        # scattered whole and then gathered at the basis columns cost 3.3 of the 58 ms of a
        # begin of 1865 blocks (the paper park's hour, best of 7), the gathered J_B's copy to
        # C order 2.8 more
        pos = np.empty(n, dtype=np.int64)
        pos[basis] = np.arange(m)
        pos[self.other] = np.arange(self.nu)
        in_b = np.isin(jc, basis)
        self._jb_sel, self._jn_sel = np.flatnonzero(in_b), np.flatnonzero(~in_b)
        self._jb_flat = jr[in_b] * m + pos[jc[in_b]]
        self._jn_flat = jr[~in_b] * self.nu + pos[jc[~in_b]]
        self.factorisations = 0

    def begin(self, w: FloatArray, diag: FloatArray, jd: FloatArray, free: BoolArray) -> None:
        k, n, m = w.shape[0], self.n, self.m
        b, o, nu = self.basis, self.other, self.nu
        h0 = scatter(w, self._w_flat, n * n).reshape(k, n, n)
        h0[:, np.arange(n), np.arange(n)] += diag
        jb = scatter(jd[:, self._jb_sel], self._jb_flat, m * m).reshape(k, m, m)
        jn = scatter(jd[:, self._jn_sel], self._jn_flat, m * nu).reshape(k, m, nu)
        ok = np.all(np.isfinite(h0), axis=(1, 2)) & np.all(np.isfinite(jd), axis=1)
        eye_m = np.eye(m)
        # a non-finite block: the identity in its place; C order either way (the einsums of
        # solve round by their operands' layout)
        jb = jb if np.all(ok) else np.where(ok[:, None, None], jb, eye_m)
        inv = np.empty_like(jb)
        try:
            inv[:] = np.linalg.inv(jb)
        except np.linalg.LinAlgError:  # a singular basis somewhere: find it (rare path)
            for j in range(k):
                try:
                    inv[j] = np.linalg.inv(jb[j])
                except np.linalg.LinAlgError:
                    ok[j] = False
                    inv[j] = eye_m
        z = np.zeros((k, n, nu))
        z[:, b, :] = -inv @ jn
        z[:, o, :] = np.eye(nu)
        fixed_u = ~free[:, o]
        np.copyto(z, 0.0, where=fixed_u[:, None, :])  # du = 0 for fixed variables (in place)
        hz = h0 @ z
        r0 = np.swapaxes(z, 1, 2) @ hz
        fz = free[:, :, None] * z
        g = np.swapaxes(z, 1, 2) @ fz  # Z^T E_free Z: how dw enters R
        idx = np.arange(nu)
        r0[:, idx, idx] += fixed_u  # identity rows and columns of the fixed ones
        self._h0, self._inv, self._z, self._r0, self._g = h0, inv, z, r0, g
        self._free, self._fixed_u, self._ok = free, fixed_u, ok
        self._dw = np.zeros(k)
        self._rinv = np.zeros((k, nu, nu))
        self._rinv[:, idx, idx] = 1.0

    def factorise_with(
        self, delta_w: FloatArray, positions: IntArray
    ) -> tuple[BoolArray, BoolArray]:
        """The inertia test of the blocks at ``positions`` with primal regularisations delta_w;
        keeps R^-1 of those that pass."""
        p = positions
        self.factorisations += 1
        r = self._r0[p] + delta_w[:, None, None] * self._g[p]
        ok = self._ok[p] & np.all(np.isfinite(r), axis=(1, 2))
        eye = np.eye(self.nu)
        if not np.all(ok):  # the identity in a failed block's place (r is a new array)
            r[~ok] = eye
        # the smallest eigenvalue of the Jacobi-scaled R (unit diagonal; inertia unchanged by
        # Sylvester's law): R's diagonal spans many decades where Sigma is large, and the
        # unscaled eigenvalues' absolute round-off would decide the sign of the smallest
        dg = np.diagonal(r, axis1=1, axis2=2)
        pos_diag = np.all(dg > 0.0, axis=1)
        s_ = 1.0 / np.sqrt(np.where(pos_diag[:, None], dg, 1.0))
        rs = r * s_[:, :, None] * s_[:, None, :]
        if not np.all(pos_diag):
            rs[~pos_diag] = eye
        try:
            ev = np.linalg.eigvalsh(rs)[:, 0] if self.nu else np.ones(p.size)
        except np.linalg.LinAlgError:
            return np.zeros(p.size, dtype=bool), np.zeros(p.size, dtype=bool)
        right = ok & pos_diag & (ev > 0.0)
        rp = p[right]
        if rp.size:
            try:
                self._rinv[rp] = np.linalg.inv(r[right])
            except np.linalg.LinAlgError:  # a block positive to round-off only: fails the test
                right = right.copy()
                for j in np.flatnonzero(right).tolist():  # the rare path, block by block
                    try:
                        self._rinv[p[j]] = np.linalg.inv(r[j])
                    except np.linalg.LinAlgError:
                        right[j] = False  # as an inertia failure: delta_w is raised for it
                rp = p[right]
            self._dw[rp] = delta_w[right]
        return ok, right

    def solve(self, rhs: FloatArray, positions: IntArray) -> FloatArray:
        """Exact solutions of K [dx; dlam] = rhs for the blocks at ``positions``."""
        p, n, b = positions, self.n, self.basis
        r1, r2 = rhs[:, :n], rhs[:, n:]
        if p.size == self._h0.shape[0] and np.array_equal(p, np.arange(p.size)):
            # all blocks in order: the arrays themselves, not gathered copies
            h0, inv, z, free, dw = self._h0, self._inv, self._z, self._free, self._dw
            rinv, fixed_u = self._rinv, self._fixed_u
        else:
            h0, inv, z, free, dw = self._h0[p], self._inv[p], self._z[p], self._free[p], self._dw[p]
            rinv, fixed_u = self._rinv[p], self._fixed_u[p]

        def h_times(v: FloatArray) -> FloatArray:
            return np.asarray(np.einsum("kij,kj->ki", h0, v) + dw[:, None] * free * v)

        xp = np.zeros_like(r1)
        xp[:, b] = np.einsum("kij,kj->ki", inv, r2)
        ru = np.einsum("kji,kj->ki", z, r1 - h_times(xp))
        ru = np.where(fixed_u, 0.0, ru)
        du = np.einsum("kij,kj->ki", rinv, ru)
        dx = xp + np.einsum("kij,kj->ki", z, du)
        t = (r1 - h_times(dx))[:, b]
        dlam = np.einsum("kji,kj->ki", inv, t)
        return np.hstack([dx, dlam])

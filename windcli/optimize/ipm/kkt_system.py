"""The augmented (KKT) system of our interior point method: assembly, factorisation, inertia and
the inertia correction [WB06, sec. 3.1] (split out of :mod:`windcli.optimize.ipm.serial` to be
tested
alone: tests/optimize/test_ipm_parts.py).

    K = [ W + Sigma + dw I     J^T   ]
        [ J                  -dc I   ]

assembled by one ``bincount`` into a fixed CSC pattern in the fill-reducing order (SuperLU's MMD
on A^T + A) found at the first factorisation; SuperLU with diagonal pivots gives an L D L^T
factor, whose pivot signs are the inertia; dc > 0 (tiny) keeps K quasi-definite [Van95], and
iterative refinement on the unregularised system removes its effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, cast

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.pattern import Pattern
from windcli.core.types import FloatArray
from windcli.optimize.ipm.rules import correction_growth, first_correction
from windcli.optimize.ipm.rules import max_1d as _max
from windcli.optimize.ipm.rules import sum_1d as _sum
from windcli.optimize.records import fast_init

if TYPE_CHECKING:
    import scipy.sparse.linalg as spla


#: what was built for a pattern of K, by the *values* of W's and J's index arrays, so that the
#: solves of one pattern build it once, also across problems that do not share a prepared park
#: (every DispatchProblem(...) built without ``prepared`` has index arrays of its own: the
#: benchmark's, a CLI command's): (kind, n, m, the arrays' dtypes and bytes) -> (those arrays,
#: the payload). A pattern changed in place has other bytes, so another key. Bounded.
_BUILT: dict[tuple[object, ...], tuple[tuple[npt.NDArray[np.int32], ...], dict[str, object]]] = {}


def _built_for(
    kind: str, n: int, m: int, w: sp.csr_matrix, jac: sp.csr_matrix
) -> tuple[tuple[object, ...], tuple[npt.NDArray[np.int32], ...], dict[str, object] | None]:
    refs = (w.indptr, w.indices, jac.indptr, jac.indices)
    key: tuple[object, ...] = (kind, n, m, *((a.dtype.str, a.tobytes()) for a in refs))
    hit = _BUILT.get(key)
    return key, refs, (hit[1] if hit is not None else None)


def _remember_built(
    key: tuple[object, ...], refs: tuple[npt.NDArray[np.int32], ...], payload: dict[str, object]
) -> None:
    if len(_BUILT) >= 32:
        _BUILT.clear()
    _BUILT[key] = (refs, payload)


class KKTSystem:
    """Assembles and factorises the augmented system on a fixed pattern.

    The pattern of K is built from the first W and J (and rebuilt only if a problem returns a
    different pattern later); the fill-reducing ordering of the first factorisation is kept and
    K is assembled directly in that symmetric permutation, so later factorisations skip the
    ordering (symbolic reuse) and assembly is one ``bincount``.
    """

    def __init__(self, n: int, m: int, delta_c: float, refine_steps: int) -> None:
        self.n, self.m = n, m
        self.delta_c = delta_c
        self.refine_steps = refine_steps
        self.perm: npt.NDArray[np.int64] | None = None
        self.inv_perm: npt.NDArray[np.int64] | None = None
        self.factorisations = 0
        self._lu: spla.SuperLU | None = None
        self._k: sp.csc_matrix | None = None  # K (regularised), in permuted order once known
        self._key: tuple[npt.NDArray[np.int32], ...] | None = None
        self._rows = self._cols = np.zeros(0, dtype=np.int64)
        self._pattern: Pattern | None = None
        self._reg_mask = np.zeros(0)
        #: where to record this run's ordering for the next run on the same pattern
        self._built: tuple[tuple[object, ...], tuple[npt.NDArray[np.int32], ...]] | None = None

    def _build_pattern(self, w: sp.csr_matrix, jac: sp.csr_matrix) -> None:
        n, m = self.n, self.m
        first = self._key is None and self.perm is None
        key, refs, built = _built_for("sparse", n, m, w, jac)
        if first and built is not None and "perm" in built:
            # a run on this pattern found its ordering already: the same pattern gives the same
            # (structural) ordering, so take it and skip the ordering factorisation
            self._rows, self._cols = built["rows"], built["cols"]  # type: ignore[assignment]
            self._key = built["key"]  # type: ignore[assignment]
            self.perm, self.inv_perm = built["perm"], built["inv_perm"]  # type: ignore[assignment]
            self._pattern = built["pattern"]  # type: ignore[assignment]
            return
        wc, jc = w.tocoo(), jac.tocoo()
        diag_n, diag_m = np.arange(n), n + np.arange(m)
        self._rows = np.concatenate([wc.row, diag_n, n + jc.row, jc.col, diag_m]).astype(np.int64)
        self._cols = np.concatenate([wc.col, diag_n, jc.col, n + jc.row, diag_m]).astype(np.int64)
        self._key = (w.indptr.copy(), w.indices.copy(), jac.indptr.copy(), jac.indices.copy())
        self._set_order()
        self._built = (key, refs) if first else None

    def _set_order(self) -> None:
        size = self.n + self.m
        if self.inv_perm is None:
            rows, cols = self._rows, self._cols
        else:
            rows, cols = self.inv_perm[self._rows], self.inv_perm[self._cols]
        self._pattern = _csc_pattern(rows, cols, size)

    def factorise(
        self, w: sp.csr_matrix, jac: sp.csr_matrix, sigma: FloatArray, delta_w: float
    ) -> tuple[bool, int, int]:
        """Factorise K(W + diag(sigma) + delta_w I, J); return (ok, n_positive, n_negative)."""
        m = self.m
        w = _as_csr(w)
        jac = _as_csr(jac)
        key = self._key
        if key is None or not (
            np.array_equal(key[0], w.indptr)
            and np.array_equal(key[1], w.indices)
            and np.array_equal(key[2], jac.indptr)
            and np.array_equal(key[3], jac.indices)
        ):
            self._build_pattern(w, jac)
        assert self._pattern is not None
        values = np.concatenate(
            [w.data, sigma + delta_w, jac.data, jac.data, np.full(m, -self.delta_c)]
        )
        self._k = self._pattern.csc(values)
        self.factorisations += 1
        import scipy.sparse.linalg as spla  # the sparse path only (import cost: docs/ipm.md)

        try:
            if self.perm is None:
                lu = spla.splu(
                    self._k,
                    permc_spec="MMD_AT_PLUS_A",
                    diag_pivot_thresh=0.0,
                    options={"SymmetricMode": True},
                )
                # keep this ordering for good: assemble K permuted from now on
                # SuperLU factors A Pc with Pc[i, perm_c[i]] = 1: old index i moves to
                # position perm_c[i]; perm maps new positions to old indices
                self.inv_perm = np.asarray(lu.perm_c, dtype=np.int64)
                self.perm = np.argsort(self.inv_perm)
                self._set_order()
                self._k = self._pattern.csc(values)
                if self._built is not None:
                    _remember_built(
                        *self._built,
                        {
                            "rows": self._rows,
                            "cols": self._cols,
                            "key": self._key,
                            "perm": self.perm,
                            "inv_perm": self.inv_perm,
                            "pattern": self._pattern,
                        },
                    )
                    self._built = None
            lu = spla.splu(
                self._k,
                permc_spec="NATURAL",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
        except RuntimeError:  # exactly singular
            self._lu = None
            return False, 0, 0
        self._lu = lu
        return self._inertia(lu)

    @staticmethod
    def _inertia(lu: spla.SuperLU) -> tuple[bool, int, int]:
        d = lu.U.diagonal()
        if not np.all(np.isfinite(d)):
            return False, 0, 0
        pivots_diagonal = bool(np.array_equal(lu.perm_r, lu.perm_c))
        # Pivots of -dc size are expected (a constraint row eliminated before its variables);
        # only exact zeros mean a singular factor.
        if not pivots_diagonal or np.any(d == 0.0):
            return False, 0, 0
        return True, int(np.sum(d > 0)), int(np.sum(d < 0))

    def _solve_reg(self, rhs_p: FloatArray) -> FloatArray:
        assert self._lu is not None
        return np.asarray(self._lu.solve(rhs_p))

    def solve(self, rhs: FloatArray) -> FloatArray:
        """Solve the unregularised system by refinement on the regularised factor."""
        assert self._k is not None and self.perm is not None and self.inv_perm is not None
        perm, n = self.perm, self.n
        rhs_p = rhs[perm]
        lower = perm >= n  # rows of the (2,2) block in permuted order
        sol = self._solve_reg(rhs_p)
        norm_rhs = max(float(np.max(np.abs(rhs_p))), 1e-300)
        for _ in range(self.refine_steps):
            # residual of the unregularised system K0 = K + dc E_m
            res = rhs_p - self._k @ sol
            res[lower] -= self.delta_c * sol[lower]
            if float(np.max(np.abs(res))) <= 1e-15 * norm_rhs:
                break
            sol = sol + self._solve_reg(res)
        return np.asarray(sol[self.inv_perm])


class DenseKKTSystem:
    """The same K, for small problems, as a dense array factorised by LAPACK's Bunch-Kaufman
    symmetric indefinite factorisation (dsytrf: P K P^T = L D L^T with 1x1 and 2x2 pivots).

    Why: on the paper park (39 variables, 29 equalities) a sparse factorisation costs more in
    scipy.sparse call overhead (matrix objects, SuperLU set-up, U extracted for the inertia) than
    in arithmetic; the dense factor of a 68 x 68 matrix is a few microseconds (docs/ipm.md has
    the figures). Inertia: each 1x1 pivot by its sign, each 2x2 pivot block has one positive and
    one negative eigenvalue (Bunch-Kaufman chooses 2x2 pivots with negative determinant)
    [Golub-Van Loan, sec. 4.4]. The same -dc (2,2) block and the same refinement on the
    unregularised system as the sparse path, so both solve the same equations; only round-off
    differs.
    """

    def __init__(self, n: int, m: int, delta_c: float, refine_steps: int) -> None:
        from scipy.linalg import lapack

        self.n, self.m = n, m
        self.delta_c = delta_c
        self.refine_steps = refine_steps
        self.factorisations = 0
        self._sytrf = lapack.dsytrf
        self._sytrs = lapack.dsytrs
        self._key: tuple[npt.NDArray[np.int32], ...] | None = None
        self._key_ids: tuple[int, ...] = ()
        self._key_refs: tuple[npt.NDArray[np.int32], ...] = ()
        self._flat = np.zeros(0, dtype=np.int64)
        self._minus_dc = np.full(m, -delta_c)
        self._k = np.zeros((0, 0))  # K, assembled by factorise
        self._ldu: FloatArray | None = None
        self._ipiv: npt.NDArray[np.int32] | None = None

    def _build_pattern(self, w: sp.csr_matrix, jac: sp.csr_matrix) -> None:
        n, m = self.n, self.m
        size = n + m
        key, refs, built = _built_for("dense", n, m, w, jac)
        if built is not None:  # another run on this pattern built it
            self._flat = built["flat"]  # type: ignore[assignment]
            self._key = built["key"]  # type: ignore[assignment]
            self._remember(w, jac)
            return
        w_rows = np.repeat(np.arange(n), np.diff(w.indptr))
        j_rows = np.repeat(np.arange(m), np.diff(jac.indptr))
        diag_n, diag_m = np.arange(n), n + np.arange(m)
        rows = np.concatenate([w_rows, diag_n, n + j_rows, jac.indices, diag_m]).astype(np.int64)
        cols = np.concatenate([w.indices, diag_n, jac.indices, n + j_rows, diag_m]).astype(np.int64)
        self._flat = rows * size + cols
        self._key = (w.indptr.copy(), w.indices.copy(), jac.indptr.copy(), jac.indices.copy())
        self._remember(w, jac)
        _remember_built(key, refs, {"flat": self._flat, "key": self._key})

    def _remember(self, w: sp.csr_matrix, jac: sp.csr_matrix) -> None:
        # the index arrays themselves: matrices of one fixed pattern share them
        # (windcli.core.pattern.with_data), so the next call can skip the comparison
        self._key_refs = (w.indptr, w.indices, jac.indptr, jac.indices)
        self._key_ids = tuple(id(a) for a in self._key_refs)

    def _same_pattern(self, w: sp.csr_matrix, jac: sp.csr_matrix) -> bool:
        if (id(w.indptr), id(w.indices), id(jac.indptr), id(jac.indices)) == self._key_ids:
            return True  # the very arrays of the last pattern (kept alive in _key_refs)
        key = self._key
        same = key is not None and (
            np.array_equal(key[0], w.indptr)
            and np.array_equal(key[1], w.indices)
            and np.array_equal(key[2], jac.indptr)
            and np.array_equal(key[3], jac.indices)
        )
        if same:
            self._remember(w, jac)
        return same

    def factorise(
        self, w: sp.csr_matrix, jac: sp.csr_matrix, sigma: FloatArray, delta_w: float
    ) -> tuple[bool, int, int]:
        """Factorise K(W + diag(sigma) + delta_w I, J); return (ok, n_positive, n_negative)."""
        size = self.n + self.m
        w = as_csr(w)
        jac = as_csr(jac)
        if not self._same_pattern(w, jac):
            self._build_pattern(w, jac)
        # sigma + 0.0 is sigma but for a -0.0, which the assembly's sums (from +0) turn +0 too
        diag = sigma if delta_w == 0.0 else sigma + delta_w
        values = np.concatenate([w.data, diag, jac.data, jac.data, self._minus_dc])
        k = np.bincount(self._flat, weights=values, minlength=size * size)
        self._k = cast(FloatArray, k.reshape(size, size))
        self.factorisations += 1
        self._ldu = None
        if not _all_finite(values):
            return False, 0, 0
        ldu, ipiv, info = self._sytrf(self._k, 1)  # 1: lower
        if info != 0:  # info > 0: D exactly singular
            return False, 0, 0
        self._ldu, self._ipiv = ldu, ipiv
        return self._inertia(ldu, ipiv)

    @staticmethod
    def _inertia(ldu: FloatArray, ipiv: npt.NDArray[np.int32]) -> tuple[bool, int, int]:
        d = ldu.diagonal()
        if not _all_finite(d):
            return False, 0, 0
        # rows of 1x1 pivots have ipiv > 0, both rows of a 2x2 block the same ipiv < 0 (never
        # 0: LAPACK's pivot indices are 1-based)
        one = d[ipiv > 0]
        if np.count_nonzero(one) < one.size:  # an exact zero pivot (one.all(), in one call)
            return False, 0, 0
        n_two = (d.size - one.size) // 2
        n_pos = int(np.count_nonzero(one > 0))
        return True, n_pos + n_two, one.size - n_pos + n_two

    def _solve_reg(self, rhs: FloatArray) -> FloatArray:
        assert self._ldu is not None and self._ipiv is not None
        sol, _ = self._sytrs(self._ldu, self._ipiv, rhs, lower=1)
        return np.asarray(sol)

    def solve(self, rhs: FloatArray) -> FloatArray:
        """Solve the unregularised system by refinement on the regularised factor."""
        n, dc = self.n, self.delta_c
        assert self._ldu is not None and self._ipiv is not None
        ldu, ipiv, sytrs, dot = self._ldu, self._ipiv, self._sytrs, self._k.dot
        sol = sytrs(ldu, ipiv, rhs, 1)[0]  # 1: lower (positional: a little less call overhead)
        small = 1e-15 * max(float(_max(np.abs(rhs))), 1e-300)
        for _ in range(self.refine_steps):
            # K.dot(sol) is the BLAS dgemv of K @ sol, with less call overhead (the same bits)
            res = rhs - dot(sol)
            res[n:] -= dc * sol[n:]
            # max |res| <= small, as a count (a NaN fails both tests)
            if np.count_nonzero(np.abs(res) <= small) == res.size:
                break
            sol += sytrs(ldu, ipiv, res, 1, 1)[0]  # 1, 1: lower, overwrite res
        return sol


def _all_finite(a: FloatArray) -> bool:
    """np.isfinite(a).all(), by one reduction where it can: an inf or NaN makes the sum inf or
    NaN, so a finite sum means every entry is finite; a non-finite sum (or an overflow of
    finite entries) is settled by the elementwise test."""
    return math.isfinite(_sum(a)) or np.count_nonzero(np.isfinite(a)) == a.size


def _csc_pattern(rows: npt.NDArray[np.int64], cols: npt.NDArray[np.int64], size: int) -> Pattern:
    # K is symmetric: its CSR pattern read as CSC is the same matrix
    return Pattern.from_triplets(rows, cols, (size, size))


def as_csr(a: sp.spmatrix) -> sp.csr_matrix:
    return a if isinstance(a, sp.csr_matrix) else sp.csr_matrix(a)


_as_csr = as_csr


@fast_init
@dataclass(frozen=True)
class InertiaOutcome:
    """Result of :func:`correct_inertia`."""

    ok: bool  #: K factorised with n positive and m negative pivots
    delta_w: float  #: the primal regularisation of that factorisation
    corrected: bool  #: delta_w had to be raised above the first trial (delta_w_boost)


class Factorisable(Protocol):
    """What the inertia correction needs of a KKT system (KKTSystem, DenseKKTSystem and
    serial_ldl.LDLKKTSystem)."""

    n: int
    m: int

    def factorise(
        self, w: sp.csr_matrix, jac: sp.csr_matrix, sigma: FloatArray, delta_w: float
    ) -> tuple[bool, int, int]: ...

    def solve(self, rhs: FloatArray) -> FloatArray: ...


def correct_inertia(
    kkt: Factorisable,
    w: sp.csr_matrix,
    jac: sp.csr_matrix,
    sigma: FloatArray,
    delta_w_boost: float,
    delta_w_last: float,
    delta_w_init: float,
    delta_w_max: float,
) -> InertiaOutcome:
    """Factorise K with the smallest delta_w of the sequence of [WB06, Alg. IC] that gives the
    inertia (n, m, 0): first delta_w_boost (0 unless a failed line search asked for more);
    then delta_w_init the first time (or delta_w_last / 3, not below 1e-20), raised x100 the
    first time and x8 after, until the inertia is right or delta_w passes delta_w_max."""
    n, m = kkt.n, kkt.m
    delta_w = delta_w_boost
    ok, npos, nneg = kkt.factorise(w, jac, sigma, delta_w)
    if ok and npos == n and nneg == m:
        return InertiaOutcome(True, delta_w, False)
    delta_w = first_correction(delta_w_boost, delta_w_last, delta_w_init)
    while True:
        ok, npos, nneg = kkt.factorise(w, jac, sigma, delta_w)
        if ok and npos == n and nneg == m:
            break
        delta_w *= correction_growth(delta_w_last)
        if delta_w > delta_w_max:
            break
    return InertiaOutcome(delta_w <= delta_w_max, delta_w, True)

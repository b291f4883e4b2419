"""The relaxation's cone program written as sparse matrices and handed to Clarabel directly.

:func:`windcli.dispatch.relaxation.solve_relaxation` wrote its rows in cvxpy, whose compilation
(canonicalisation) was two thirds of a relaxation's time on the ROWP and was paid again at each
node of the branch and bound (windcli/dispatch/relaxation_bnb.py): every row there is affine in
the variables with coefficients from numbers (the flow bounds, a node's box, the vertices), so
the rows are built here as sparse matrices with scipy, in the same order and the same scaling as
before, and Clarabel gets

    minimise 1/2 x' P x + q' x   s.t.  A x + s = b,  s in (zero cone) x (nonnegative orthant)
                                                       x (second-order cones)

the form its Python interface takes (clarabel.DefaultSolver). :class:`Affine` is a vector of
affine expressions ``a @ x + c`` (``a`` sparse); :class:`ConeProgram` collects the variables, the
rows and a sum of squares objective. This module knows nothing about wind parks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from windcli.core.types import FloatArray

#: Clarabel's statuses in cvxpy's words (cvxpy/reductions/solvers/conic_solvers/clarabel_conif.py,
#: STATUS_MAP), which :mod:`windcli.dispatch.relaxation` maps onto ours
CLARABEL_STATUS = {
    "Solved": "optimal",
    "AlmostSolved": "optimal_inaccurate",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible_inaccurate",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded_inaccurate",
    "MaxIterations": "user_limit",
    "MaxTime": "user_limit",
}


class Affine:
    """A vector of affine expressions ``a @ x + c`` over a :class:`ConeProgram`'s variables
    (``a``: CSR, rows x variables so far; a narrower ``a`` is padded with zero columns)."""

    __slots__ = ("a", "c")
    __array_ufunc__ = None  # numpy defers ``array * e``, ``array - e`` to the methods here

    def __init__(self, a: sp.csr_matrix, c: FloatArray) -> None:
        self.a = a
        self.c = c

    @property
    def size(self) -> int:
        return int(self.c.size)

    def _pair(self, other: Affine | FloatArray | float) -> tuple[Any, FloatArray]:
        if isinstance(other, Affine):
            n = max(self.a.shape[1], other.a.shape[1])
            return _widen(self.a, n) + _widen(other.a, n), self.c + other.c
        return self.a, self.c + np.asarray(other, dtype=float)

    def __add__(self, other: Affine | FloatArray | float) -> Affine:
        a, c = self._pair(other)
        return Affine(sp.csr_matrix(a), np.broadcast_to(c, (self.size,)).copy())

    __radd__ = __add__

    def __neg__(self) -> Affine:
        return Affine(-self.a, -self.c)

    def __sub__(self, other: Affine | FloatArray | float) -> Affine:
        return self + (-other)

    def __rsub__(self, other: FloatArray | float) -> Affine:
        return (-self) + other

    def __mul__(self, d: FloatArray | float) -> Affine:
        """Elementwise by a number or a vector of this size."""
        d = np.broadcast_to(np.asarray(d, dtype=float), (self.size,))
        a = self.a
        data = a.data * np.repeat(d, np.diff(a.indptr))  # row i times d_i
        return Affine(sp.csr_matrix((data, a.indices, a.indptr), shape=a.shape), d * self.c)

    __rmul__ = __mul__

    def __getitem__(self, idx: Any) -> Affine:
        idx = np.atleast_1d(np.arange(self.size)[idx])
        return Affine(self.a[idx], self.c[idx])

    def __rmatmul__(self, m: Any) -> Affine:
        """A dense matrix times the vector (a sparse one: :func:`lin`)."""
        return lin(m, self)

    def value(self, x: FloatArray) -> FloatArray:
        """The expressions at the program's solution ``x``."""
        return np.asarray(_widen(self.a, x.size) @ x + self.c, dtype=float)


def lin(m: Any, e: Affine) -> Affine:
    """The matrix ``m`` (sparse or dense) times the vector ``e``."""
    return Affine(sp.csr_matrix(m @ e.a), np.asarray(m @ e.c, dtype=float).ravel())


def _widen(a: sp.csr_matrix, n: int) -> sp.csr_matrix:
    """``a`` with zero columns appended up to ``n``."""
    if a.shape[1] == n:
        return a
    return sp.csr_matrix((a.data, a.indices, a.indptr), shape=(a.shape[0], n))


@dataclass
class ConeProgram:
    """Variables, rows (``== 0``, ``>= 0``, second-order cones) and a sum of squares objective
    ``sum_k w_k ||e_k||^2`` (affine e_k), written as Clarabel's matrices by :meth:`solve`."""

    n: int = 0
    zero: list[Affine] = field(default_factory=list)
    nonneg: list[Affine] = field(default_factory=list)
    soc: list[tuple[int, Affine]] = field(default_factory=list)  #: (cone dimension, rows)
    squares: list[tuple[float, Affine]] = field(default_factory=list)
    #: :meth:`matrices`' answer, kept for a second solve with another scale
    _data: tuple[Any, FloatArray, Any, FloatArray, list[Any], float] | None = None

    def variable(self, size: int = 1, nonneg: bool = False) -> Affine:
        """``size`` new variables (``nonneg``: held >= 0)."""
        cols = np.arange(self.n, self.n + size)
        self.n += size
        a = sp.csr_matrix((np.ones(size), (np.arange(size), cols)), shape=(size, self.n))
        var = Affine(a, np.zeros(size))
        if nonneg:
            self.nonneg.append(var)
        return var

    def eq(self, e: Affine) -> None:
        self.zero.append(e)

    def ge(self, e: Affine) -> None:
        self.nonneg.append(e)

    def cones(self, t: Affine, xs: list[Affine]) -> None:
        """The second-order cones ||(xs[0]_k, xs[1]_k, ...)|| <= t_k, one per k."""
        dim, m = 1 + len(xs), t.size
        order = np.arange(dim * m).reshape(dim, m).T.ravel()  # cone k's rows together
        stacked = _vstack([t, *xs])
        self.soc.append((dim, Affine(stacked.a[order], stacked.c[order])))

    def minimise_square(self, weight: float, e: Affine) -> None:
        """Add ``weight * ||u||^2`` to the objective with new variables u == e (as cvxpy
        writes a square: expanding ||e||^2 instead left a constant of 36 pu^2 beside an
        optimum of 1e-5 on the ROWP, and Clarabel's optimum lost its digits to it)."""
        u = self.variable(e.size)
        self.eq(u - e)
        self.squares.append((weight, u))

    def matrices(self) -> tuple[Any, FloatArray, Any, FloatArray, list[Any], float]:
        """Clarabel's (P, q, A, b, cones) and the objective's constant."""
        import clarabel

        if self._data is not None:
            return self._data

        n = self.n
        p_m = sp.csr_matrix((n, n))
        q = np.zeros(n)
        const = 0.0
        for w, e in self.squares:
            a = _widen(e.a, n)
            p_m = p_m + 2 * w * (a.T @ a)
            q += 2 * w * np.asarray(a.T @ e.c).ravel()
            const += w * float(e.c @ e.c)
        blocks, cones = [], []
        if self.zero:
            z = _vstack(self.zero)
            blocks.append((_widen(z.a, n), -z.c))  # a x + c == 0: A = a, b = -c
            cones.append(clarabel.ZeroConeT(z.size))
        rows = self.nonneg + [e for _, e in self.soc]
        for e in rows:
            blocks.append((-_widen(e.a, n), e.c))  # a x + c in K: A = -a, s = a x + c
        if self.nonneg:
            cones.append(clarabel.NonnegativeConeT(sum(e.size for e in self.nonneg)))
        for dim, e in self.soc:
            cones += [clarabel.SecondOrderConeT(dim)] * (e.size // dim)
        a_m = sp.vstack([blk[0] for blk in blocks]).tocsc()
        b = np.concatenate([blk[1] for blk in blocks])
        self._data = (sp.triu(p_m).tocsc(), q, a_m, b, cones, const)
        return self._data

    def solve(
        self, scale: float, tol: float, max_iter: int
    ) -> tuple[str, float, FloatArray | None]:
        """Clarabel on the program with the objective times ``scale``: (status in cvxpy's
        words, :data:`CLARABEL_STATUS`, or "solver_error"; the scaled optimal value with its
        constant; x, or None without a solution)."""
        import clarabel

        p_m, q, a_m, b, cones, const = self.matrices()
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
        settings.max_iter = max_iter
        try:
            sol = clarabel.DefaultSolver(scale * p_m, scale * q, a_m, b, cones, settings).solve()
        except Exception as exc:  # Clarabel raises plain exceptions on bad data
            return f"solver_error: {exc}", float("nan"), None
        status = CLARABEL_STATUS.get(str(sol.status), "solver_error")
        if status not in ("optimal", "optimal_inaccurate"):
            return status, float("nan"), None
        return status, float(sol.obj_val) + scale * const, np.asarray(sol.x, dtype=float)


def _vstack(parts: list[Affine]) -> Affine:
    n = max(e.a.shape[1] for e in parts)
    return Affine(
        sp.csr_matrix(sp.vstack([_widen(e.a, n) for e in parts])),
        np.concatenate([e.c for e in parts]),
    )

"""A base NLP extended by composition: extra variables, rows and objective terms.

In the manner of cvxpy's ``Reduction`` (cvxpy/reductions/reduction.py: ``apply`` builds the new
problem, ``invert`` maps its solution back), a variant of a problem says only what it adds, as an
:class:`Extension`; one class, :class:`ExtendedProblem`, implements the
:class:`~windcli.optimize.nlp.NonlinearProgram` protocol for the base and the additions, and maps
a point back (:meth:`ExtendedProblem.base_point`) or forward (:meth:`ExtendedProblem.lift`).

The extended problem, with the base's variables, rows and multipliers first::

    x = [x_b, y]                      y: the extension's variables (bounds, start)
    c(x) = [c_b(x_b); c_e(x)]         its equality rows after the base's
    h(x) = [h_b(x_b); h_e(x)]         its inequality rows after the base's
    f(x) = f_b(x_b) + f_e(x)          or f_e(x) alone (``replaces_objective``)

The Jacobians and the Hessian are the base's matrices with the extension's triplets (fixed
rows and columns, values at each x) summed in after the base's entries, on a pattern built at the
first call (:class:`~windcli.core.pattern.Pattern`), so the base's matrices must keep one
sparsity pattern from call to call (as the dispatch problems do: explicit zeros stay); a base
matrix with nothing added is returned as the base gives it (widened by empty columns for new
variables). The numbers, and the order in which duplicates are summed, are those of the
hand-written wrappers this replaced, so the interior point method sees the same evaluations bit
for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

import numpy as np
import scipy.sparse as sp

from windcli.core.pattern import Pattern
from windcli.core.types import FloatArray, IntArray
from windcli.optimize.nlp import NonlinearProgram

_EMPTY_I = np.zeros(0, dtype=np.int64)


def _none() -> FloatArray:
    return np.zeros(0)


class Extension:
    """What a variant adds to a base problem; nothing, unless a subclass says otherwise.

    Rows of the triplet patterns count from the extension's first row (0); columns are those of
    the extended problem (the base's first, then the extension's variables at ``n_base + j``).
    """

    #: variables appended after the base's
    n_var: int = 0
    #: equality rows appended after the base's
    m_eq: int = 0
    #: inequality rows (h <= 0) appended after the base's
    m_ineq: int = 0
    #: f = f_e alone (the base's objective and its Hessian dropped); otherwise f = f_b + f_e
    replaces_objective: bool = False

    def var_bounds(self) -> tuple[FloatArray, FloatArray]:
        """Lower and upper bounds of the new variables."""
        return _none(), _none()

    def var_start(self, x_base: FloatArray) -> FloatArray:
        """The new variables' values at a point ``x_base`` of the base (a start)."""
        return _none()

    def var_scale(self) -> FloatArray | None:
        """The new variables' scales d (the method's variables d y, windcli/optimize/scaling.py
        ``VariableScaled``), or None: none declared (1 for each, unless the base declares
        scales, :attr:`ExtendedProblem.variable_scale`)."""
        return None

    def objective(self, x: FloatArray) -> float | None:
        """The added objective term f_e(x), or None (no term)."""
        return None

    def gradient(self, x: FloatArray) -> tuple[IntArray, FloatArray] | None:
        """(columns, values) of grad f_e, added there to the base's gradient; or None."""
        return None

    def eq_values(self, x: FloatArray) -> FloatArray:
        return _none()

    def eq_pattern(self) -> tuple[IntArray, IntArray]:
        """(rows, columns) of the triplets of d c_e / dx."""
        return _EMPTY_I, _EMPTY_I

    def eq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return _none()

    def ineq_values(self, x: FloatArray) -> FloatArray:
        return _none()

    def ineq_pattern(self) -> tuple[IntArray, IntArray]:
        """(rows, columns) of the triplets of d h_e / dx."""
        return _EMPTY_I, _EMPTY_I

    def ineq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return _none()

    def hessian_pattern(self) -> tuple[IntArray, IntArray]:
        """(rows, columns) of the triplets of the added Hessian (both triangles)."""
        return _EMPTY_I, _EMPTY_I

    def hessian_values(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> FloatArray:
        """Values of obj_factor Hess f_e + lam_eq^T Hess c_e + lam_ineq^T Hess h_e on
        :meth:`hessian_pattern` (``lam_*``: the multipliers of the extension's rows only)."""
        return _none()


B = TypeVar("B", bound=NonlinearProgram)
E = TypeVar("E", bound=Extension)


def _widen(m: sp.spmatrix, shape: tuple[int, int]) -> sp.csr_matrix:
    """``m`` with empty rows and columns appended up to ``shape`` (new variables it does not
    see; a Hessian gains their empty rows too)."""
    c = sp.csr_matrix(m)
    indptr = np.append(c.indptr, np.full(shape[0] - c.shape[0], c.indptr[-1]))
    return sp.csr_matrix((c.data, c.indices, indptr), shape=shape)


class _Stack:
    """A base matrix with triplets stacked after its entries, on one pattern built once."""

    def __init__(self, rows: IntArray, cols: IntArray, row_offset: bool) -> None:
        self.rows, self.cols, self.row_offset = rows, cols, row_offset
        self.pattern: Pattern | None = None

    def matrix(
        self, base: sp.spmatrix | None, values: FloatArray, shape: tuple[int, int]
    ) -> sp.csr_matrix:
        """The matrix of ``base``'s entries and then the triplet ``values`` (``base`` None: a
        base without rows, whose empty matrix need not be built)."""
        if base is None:
            if self.pattern is None:
                self.pattern = Pattern.from_triplets(self.rows, self.cols, shape)
            return self.pattern.matrix(values)
        if self.pattern is None:
            coo = base.tocoo()
            rows = self.rows + base.shape[0] if self.row_offset else self.rows
            self.pattern = Pattern.from_triplets(
                np.concatenate([coo.row, rows]), np.concatenate([coo.col, self.cols]), shape
            )
        # a CSR matrix's data are in the order of its triplets (tocoo keeps it)
        data = base.data if base.format == "csr" else base.tocoo().data
        return self.pattern.matrix(np.concatenate([data, values]))


class ExtendedProblem(Generic[B, E]):
    """``base`` with the additions of ``extension``; a
    :class:`~windcli.optimize.nlp.NonlinearProgram` (module docstring)."""

    def __init__(self, base: B, extension: E) -> None:
        self.base = base
        self.extension = extension
        self._n_base = base.n
        k = extension.n_var
        if k:
            lo, hi = extension.var_bounds()
            self._lo = np.append(base.x_lower, lo)
            self._hi = np.append(base.x_upper, hi)
        self._jac_eq = _Stack(*extension.eq_pattern(), row_offset=True)
        self._jac_ineq = _Stack(*extension.ineq_pattern(), row_offset=True)
        h_rows, h_cols = extension.hessian_pattern()
        self._hess = _Stack(h_rows, h_cols, row_offset=False) if h_rows.size else None

    # ---- the map between the base's points and ours (cvxpy's apply / invert)
    def base_point(self, x: FloatArray) -> FloatArray:
        """The base's variables of a point of this problem."""
        return x[: self._n_base] if self.extension.n_var else x

    def lift(self, x_base: FloatArray) -> FloatArray:
        """A point of this problem from one of the base: the new variables at their start."""
        if not self.extension.n_var:
            return x_base
        return np.append(x_base[: self._n_base], self.extension.var_start(x_base))

    # ---- NonlinearProgram protocol
    @property
    def n(self) -> int:
        return self._n_base + self.extension.n_var

    @property
    def m_eq(self) -> int:
        return self.base.m_eq + self.extension.m_eq

    @property
    def m_ineq(self) -> int:
        return self.base.m_ineq + self.extension.m_ineq

    @property
    def x_lower(self) -> FloatArray:
        return self._lo if self.extension.n_var else self.base.x_lower

    @property
    def x_upper(self) -> FloatArray:
        return self._hi if self.extension.n_var else self.base.x_upper

    @property
    def variable_scale(self) -> FloatArray | None:
        """The scales of the base's variables then the extension's (1 where one side declares
        none), or None where neither declares any (windcli/optimize/nlp.py)."""
        base = getattr(self.base, "variable_scale", None)
        ext = self.extension.var_scale() if self.extension.n_var else None
        if base is None and ext is None:
            return None
        d_base = np.ones(self._n_base) if base is None else np.asarray(base, dtype=float)
        if not self.extension.n_var:
            return d_base
        return np.append(d_base, np.ones(self.extension.n_var) if ext is None else ext)

    def initial_point(self) -> FloatArray:
        return self.lift(self.base.initial_point())

    def objective(self, x: FloatArray) -> float:
        term = self.extension.objective(x)
        if self.extension.replaces_objective:
            return 0.0 if term is None else float(term)
        f = self.base.objective(self.base_point(x))
        return f if term is None else f + term

    def gradient(self, x: FloatArray) -> FloatArray:
        ext = self.extension
        added = ext.gradient(x)
        if ext.replaces_objective:
            g = np.zeros(self.n)
        else:
            g = self.base.gradient(self.base_point(x))
            if ext.n_var:
                g = np.append(g, np.zeros(ext.n_var))
            elif added is not None:
                g = g.copy()  # the base's array is its own
        if added is not None:
            g[added[0]] += added[1]
        return g

    def eq_constraints(self, x: FloatArray) -> FloatArray:
        c = self.base.eq_constraints(self.base_point(x))
        return np.append(c, self.extension.eq_values(x)) if self.extension.m_eq else c

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        j = self.base.eq_jacobian(self.base_point(x))
        ext = self.extension
        return self._stacked(j, self._jac_eq, ext.m_eq, ext.eq_jacobian_values, x)

    def ineq_constraints(self, x: FloatArray) -> FloatArray:
        h = self.base.ineq_constraints(self.base_point(x))
        return np.append(h, self.extension.ineq_values(x)) if self.extension.m_ineq else h

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        ext = self.extension
        if ext.m_ineq and not self.base.m_ineq:  # the extension's rows alone
            return self._jac_ineq.matrix(None, ext.ineq_jacobian_values(x), (ext.m_ineq, self.n))
        j = self.base.ineq_jacobian(self.base_point(x))
        return self._stacked(j, self._jac_ineq, ext.m_ineq, ext.ineq_jacobian_values, x)

    def _stacked(
        self,
        j: sp.spmatrix,
        stack: _Stack,
        m: int,
        values: Callable[[FloatArray], FloatArray],
        x: FloatArray,
    ) -> sp.csr_matrix:
        """A base Jacobian ``j`` with the extension's ``m`` rows (their triplet values at x)."""
        if not m:
            return _widen(j, (j.shape[0], self.n)) if self.extension.n_var else j
        return stack.matrix(j, values(x), (j.shape[0] + m, self.n))

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.csr_matrix:
        ext = self.extension
        mb, mib = self.base.m_eq, self.base.m_ineq
        f0 = 0.0 if ext.replaces_objective else obj_factor
        h = self.base.lagrangian_hessian(self.base_point(x), f0, lam_eq[:mb], lam_ineq[:mib])
        if self._hess is None:
            return _widen(h, (self.n, self.n)) if ext.n_var else h
        values = ext.hessian_values(x, obj_factor, lam_eq[mb:], lam_ineq[mib:])
        return self._hess.matrix(h, values, (self.n, self.n))


__all__ = ["ExtendedProblem", "Extension"]

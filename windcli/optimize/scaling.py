"""Automatic scaling shared by our solvers and the KKT checker [WB06, sec. 3.8].

The objective is scaled by 1/||grad f(x0)||_inf and each constraint row by 1/||grad c_i(x0)||_inf,
both clipped to [1e-6, 1e6], so that one stopping test means the same for every solver. The
dispatch objective is ~1e-7 pu^2 at the optimum of the paper's case b; scaled, its gradient at
the start is 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from windcli.core.pattern import with_data
from windcli.core.types import FloatArray
from windcli.optimize.nlp import NonlinearProgram, StoredBounds

SCALE_MIN, SCALE_MAX = 1e-6, 1e6


@dataclass(frozen=True)
class Scaling:
    """Objective factor and row factors of the equalities and inequalities."""

    objective: float
    eq: FloatArray
    ineq: FloatArray

    @classmethod
    def identity(cls, m_eq: int, m_ineq: int) -> Scaling:
        return cls(1.0, np.ones(m_eq), np.ones(m_ineq))


def row_max(a: sp.spmatrix) -> FloatArray:
    """Largest absolute entry of each row (0 for empty rows)."""
    a = a if isinstance(a, sp.csr_matrix) else sp.csr_matrix(a)  # read only: no copy needed
    out = np.zeros(a.shape[0])
    if a.shape[0] == 0 or a.nnz == 0:
        return out
    nonempty = np.diff(a.indptr) > 0
    out[nonempty] = np.maximum.reduceat(np.abs(a.data), a.indptr[:-1][nonempty])
    return out


def compute_scaling(problem: NonlinearProgram, x: FloatArray) -> Scaling:
    """Gradient-based scaling at ``x``."""
    return scaling_at(problem, x)[0]


def scaling_at(problem: NonlinearProgram, x: FloatArray) -> tuple[Scaling, FloatArray, sp.spmatrix]:
    """:func:`compute_scaling` at ``x`` and the (unscaled) gradient and equality Jacobian it
    was computed from, for a caller that needs them at the same point (read only)."""
    g = problem.gradient(x)
    gmax = float(np.abs(g).max()) if g.size else 1.0
    obj = min(max(1.0 / max(gmax, 1e-300), SCALE_MIN), SCALE_MAX)
    jac = problem.eq_jacobian(x)
    eq = _clip(1.0 / np.maximum(row_max(jac), 1e-300))
    if problem.m_ineq:
        ineq = _clip(1.0 / np.maximum(row_max(problem.ineq_jacobian(x)), 1e-300))
    else:
        ineq = np.zeros(0)
    return Scaling(obj, eq, ineq), g, jac


def _clip(a: FloatArray) -> FloatArray:
    """np.clip(a, SCALE_MIN, SCALE_MAX), which is minimum(maximum(a, lo), hi), without its
    dispatch layer (the same numbers)."""
    return np.minimum(np.maximum(a, SCALE_MIN), SCALE_MAX)


def interior_point(
    problem: NonlinearProgram, x0: FloatArray, push: float = 1e-2, frac: float = 1e-2
) -> FloatArray:
    """``x0`` pushed strictly inside the bounds [WB06, (3.6)]."""
    lo = np.asarray(problem.x_lower, dtype=float)
    hi = np.asarray(problem.x_upper, dtype=float)
    x = np.array(x0, dtype=float)
    has_l, has_u = np.isfinite(lo), np.isfinite(hi)
    width = np.where(has_l & has_u, hi - lo, np.inf)
    if push != 0.0 and frac != 0.0:
        # no 0 * inf, the only invalid operation here: the same numbers without np.errstate
        push_l = np.minimum(push * np.maximum(1.0, np.abs(lo)), frac * width)
        push_u = np.minimum(push * np.maximum(1.0, np.abs(hi)), frac * width)
    else:
        with np.errstate(invalid="ignore"):
            push_l = np.minimum(push * np.maximum(1.0, np.abs(lo)), frac * width)
            push_u = np.minimum(push * np.maximum(1.0, np.abs(hi)), frac * width)
    x[has_l] = np.maximum(x[has_l], lo[has_l] + push_l[has_l])
    x[has_u] = np.minimum(x[has_u], hi[has_u] - push_u[has_u])
    return x


# ------------------------------------------------------------------------ variable scaling
def declared_scale(problem: object) -> FloatArray | None:
    """The per-variable scales ``problem`` declares (its optional ``variable_scale``: d with
    the method's variables x~ = d x, IPOPT's ``x_scaling`` [WB06, sec. 3.8]), or None where it
    declares none (then the method runs on the problem itself, bit for bit as before)."""
    d = getattr(problem, "variable_scale", None)
    return None if d is None else np.asarray(d, dtype=float)


class VariableScaled(StoredBounds):
    """``problem`` in the scaled variables x~ = d x (d > 0 per variable): a
    :class:`~windcli.optimize.nlp.NonlinearProgram` whose functions are the problem's at
    x = x~ / d, so that grad~ = grad / d, J~ = J D^-1 and W~ = D^-1 W D^-1; the rows, their
    values and their multipliers are the problem's. Where d is 1 every number is the problem's
    (x / 1 and v / 1 are x and v exactly)."""

    def __init__(self, problem: NonlinearProgram, d: FloatArray) -> None:
        self.problem = problem
        self.d = np.asarray(d, dtype=float)
        if self.d.shape != (problem.n,) or not np.all(np.isfinite(self.d) & (self.d > 0)):
            raise ValueError("variable_scale must be n finite positive numbers")
        self._lo = self.d * np.asarray(problem.x_lower, dtype=float)
        self._hi = self.d * np.asarray(problem.x_upper, dtype=float)

    def scaled(self, x: FloatArray) -> FloatArray:
        """x~ = d x."""
        return self.d * np.asarray(x, dtype=float)

    def unscaled(self, xs: FloatArray) -> FloatArray:
        """x = x~ / d."""
        return np.asarray(xs, dtype=float) / self.d

    def _columns(self, a: sp.spmatrix) -> sp.csr_matrix:
        a = a if isinstance(a, sp.csr_matrix) else sp.csr_matrix(a)
        return with_data(a, a.data / self.d[a.indices])

    @property
    def n(self) -> int:
        return self.problem.n

    @property
    def m_eq(self) -> int:
        return self.problem.m_eq

    @property
    def m_ineq(self) -> int:
        return self.problem.m_ineq

    def initial_point(self) -> FloatArray:
        return self.scaled(self.problem.initial_point())

    def objective(self, x: FloatArray) -> float:
        return self.problem.objective(self.unscaled(x))

    def gradient(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.problem.gradient(self.unscaled(x))) / self.d

    def eq_constraints(self, x: FloatArray) -> FloatArray:
        return self.problem.eq_constraints(self.unscaled(x))

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return self._columns(self.problem.eq_jacobian(self.unscaled(x)))

    def ineq_constraints(self, x: FloatArray) -> FloatArray:
        return self.problem.ineq_constraints(self.unscaled(x))

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return self._columns(self.problem.ineq_jacobian(self.unscaled(x)))

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.csr_matrix:
        w = self.problem.lagrangian_hessian(self.unscaled(x), obj_factor, lam_eq, lam_ineq)
        w = w if isinstance(w, sp.csr_matrix) else sp.csr_matrix(w)
        rows = np.repeat(np.arange(w.shape[0]), np.diff(w.indptr))
        return with_data(w, w.data / (self.d[rows] * self.d[w.indices]))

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

from windcli.core.types import FloatArray
from windcli.optimize.nlp import NonlinearProgram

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

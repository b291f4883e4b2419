"""The feasibility (restoration) problem of our interior point method [WB06, sec. 3.3].

When the filter line search of :func:`windcli.optimize.ipm.serial.solve_ipm` finds no acceptable
step
(and its nonconvex safeguards have not helped), the method minimises the infeasibility instead.
With the scaled constraints c~ = D_c c and h~ = D_h h of the main problem and the reference point
x_R where the main method got stuck::

    min   1/2 ||c~(x)||^2 + 1/2 ||max(h~(x), 0)||^2 + (zeta / 2) ||D_R (x - x_R)||^2
    s.t.  x_L <= x <= x_U

a bound-constrained nonlinear least-squares problem, solved by the same interior point method
with the Gauss-Newton Hessian J~^T J~ + zeta D_R^2 (no further restoration inside).

Departure from IPOPT, which minimises the l1 norm through elastic variables p, n >= 0
(c(x) - p + n = 0) with the exact Hessian of lam^T c, lam in [-rho, rho]: on the power-flow
equations that Hessian is indefinite wherever the violation is large, and on a 1000-turbine park
(windcli park generate --feeders 10 --per-feeder 100) our l1 restoration needed more than 300
iterations with an inertia correction delta_w ~ 1 in nearly every one, on a KKT system 3x the
size of the main one (n + 2m elastic variables). The Gauss-Newton Hessian is positive
semidefinite (no inertia correction; the KKT system is n x n: there are no equality rows), the
method converges quadratically where the constraints can be met and linearly, at the rate of
the residual curvature, to a point of least infeasibility where they cannot. The proximal term
(zeta = 1e-8, D_R = diag(min(1, 1/|x_R|)), [WB06, (30)]) only keeps the Hessian nonsingular on
the null space of J~ within the bounds; it moves the least-infeasible point by O(zeta).

A stationary point of this problem with c~ != 0 is a point of locally least (l2) infeasibility:
the main problem is then reported ``locally_infeasible`` there, with this problem's bound
multipliers, which say which bounds stop the violation from decreasing further.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from windcli.core.types import FloatArray
from windcli.optimize.nlp import NonlinearProgram

#: weight of the proximal term
PROXIMAL_WEIGHT = 1e-8


class FeasibilityProblem:
    """The least-squares feasibility problem above for ``problem``; a
    :class:`~windcli.optimize.nlp.NonlinearProgram` with bounds only."""

    def __init__(
        self,
        problem: NonlinearProgram,
        c_scale: FloatArray,
        h_scale: FloatArray,
        x_ref: FloatArray,
        zeta: float = PROXIMAL_WEIGHT,
    ) -> None:
        self.base = problem
        self.c_scale = np.asarray(c_scale, dtype=float)
        self.h_scale = np.asarray(h_scale, dtype=float)
        self.x_ref = np.asarray(x_ref, dtype=float).copy()
        self.zeta = float(zeta)
        self.d2 = np.minimum(1.0, 1.0 / np.maximum(np.abs(self.x_ref), 1e-300)) ** 2

    @property
    def n(self) -> int:
        return self.base.n

    @property
    def m_eq(self) -> int:
        return 0

    @property
    def m_ineq(self) -> int:
        return 0

    @property
    def x_lower(self) -> FloatArray:
        return self.base.x_lower

    @property
    def x_upper(self) -> FloatArray:
        return self.base.x_upper

    def initial_point(self) -> FloatArray:
        return self.x_ref

    def residuals(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Scaled c~(x) and max(h~(x), 0)."""
        c = self.c_scale * self.base.eq_constraints(x)
        if self.base.m_ineq:
            h = np.maximum(self.h_scale * self.base.ineq_constraints(x), 0.0)
        else:
            h = np.zeros(0)
        return c, h

    def _jacobians(self, x: FloatArray) -> tuple[sp.csr_matrix, sp.csr_matrix | None]:
        jc = sp.csr_matrix(sp.diags_array(self.c_scale) @ self.base.eq_jacobian(x))
        if not self.base.m_ineq:
            return jc, None
        active = (self.h_scale * self.base.ineq_constraints(x) > 0).astype(float)
        jh = sp.csr_matrix(sp.diags_array(self.h_scale * active) @ self.base.ineq_jacobian(x))
        return jc, jh

    def objective(self, x: FloatArray) -> float:
        c, h = self.residuals(x)
        dx = x - self.x_ref
        return float(0.5 * (c @ c + h @ h) + 0.5 * self.zeta * (self.d2 @ (dx * dx)))

    def gradient(self, x: FloatArray) -> FloatArray:
        c, h = self.residuals(x)
        jc, jh = self._jacobians(x)
        g = np.asarray(jc.T @ c) + self.zeta * self.d2 * (x - self.x_ref)
        if jh is not None:
            g = g + np.asarray(jh.T @ h)
        return np.asarray(g, dtype=float)

    def eq_constraints(self, x: FloatArray) -> FloatArray:
        return np.zeros(0)

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return sp.csr_matrix((0, self.n))

    def ineq_constraints(self, x: FloatArray) -> FloatArray:
        return np.zeros(0)

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return sp.csr_matrix((0, self.n))

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.csr_matrix:
        """obj_factor (J~^T J~ + zeta D_R^2): the Gauss-Newton Hessian (docstring)."""
        jc, jh = self._jacobians(x)
        w = jc.T @ jc
        if jh is not None:
            w = w + jh.T @ jh
        w = sp.csr_matrix(w + sp.diags_array(self.zeta * self.d2))
        w.sort_indices()
        return sp.csr_matrix(obj_factor * w)

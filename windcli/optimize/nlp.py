"""The generic sparse NLP that our solvers accept.

    minimise    f(x)
    subject to  c(x) = 0            (m_eq equalities)
                h(x) <= 0           (m_ineq general inequalities)
                x_lower <= x <= x_upper   (bounds; +-inf where absent)

Lagrangian and sign convention (used by every result in windcli):

    L(x, lam, nu, z_l, z_u) = f(x) + lam^T c(x) + nu^T h(x)
                              - z_l^T (x - x_lower) - z_u^T (x_upper - x)

with nu, z_l, z_u >= 0 at a KKT point. ``lam_i`` is the sensitivity of the optimal objective to a
perturbation c_i(x) = -eps_i, i.e. d f*/d eps_i.

A problem may declare per-variable scales as an optional attribute ``variable_scale`` (n
positive numbers d, or None; not part of the protocol, read by
:func:`windcli.optimize.scaling.declared_scale`): our IPM then works in x~ = d x (IPOPT's
``nlp_scaling_method=user-scaling``, Waechter and Biegler 2006, sec. 3.8;
windcli/optimize/scaling.py ``VariableScaled``), with its stopping test and its answer in x.
Without it, or with None, the method runs on x itself.
:class:`~windcli.optimize.compose.ExtendedProblem` and
:class:`~windcli.optimize.fixed.WithoutFixed` pass their parts' scales on.

A problem with extra variables, rows or objective terms on top of another is an
:class:`~windcli.optimize.compose.ExtendedProblem` (windcli/optimize/compose.py); one with its
fixed variables taken out is a :class:`~windcli.optimize.fixed.WithoutFixed`.
"""

from __future__ import annotations

from typing import Protocol

import scipy.sparse as sp

from windcli.core.types import FloatArray


class StoredBounds:
    """The bounds ``x_lower <= x <= x_upper`` of an NLP held as the arrays ``_lo`` and ``_hi``
    (a mixin for the problems that build their bounds once)."""

    _lo: FloatArray
    _hi: FloatArray

    @property
    def x_lower(self) -> FloatArray:
        return self._lo

    @property
    def x_upper(self) -> FloatArray:
        return self._hi


class NonlinearProgram(Protocol):
    """What a problem must provide. Jacobians are sparse (m x n); the Hessian is the sparse,
    symmetric (full, not triangular) n x n Hessian of

        obj_factor * f(x) + lam_eq^T c(x) + lam_ineq^T h(x).
    """

    @property
    def n(self) -> int: ...

    @property
    def m_eq(self) -> int: ...

    @property
    def m_ineq(self) -> int: ...

    @property
    def x_lower(self) -> FloatArray: ...

    @property
    def x_upper(self) -> FloatArray: ...

    def initial_point(self) -> FloatArray: ...

    def objective(self, x: FloatArray) -> float: ...

    def gradient(self, x: FloatArray) -> FloatArray: ...

    def eq_constraints(self, x: FloatArray) -> FloatArray: ...

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix: ...

    def ineq_constraints(self, x: FloatArray) -> FloatArray: ...

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix: ...

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.spmatrix: ...

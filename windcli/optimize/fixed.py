"""Fixed variables (x_lower = x_upper) taken out of an NLP, as IPOPT's default
``fixed_variable_treatment = make_parameter`` does [WB06, sec. 3.5].

A stopped turbine's P and Q (bounds 0..0), or P at Po with ``deload_pct = 0``, are variables with
coinciding bounds. An interior point method can only keep them inside bounds relaxed by round-off,
where the barrier terms z/s of both bounds are ~1e12: the Newton systems become ill-conditioned
and the line search can fail where IPOPT (which removes them) converges. :class:`WithoutFixed`
is the same NLP over the free variables only, the fixed ones held at their value; any solver of
:mod:`windcli.optimize.nlp` solves it, and :meth:`WithoutFixed.full` maps its point back.

[WB06] A. Waechter, L. T. Biegler, Math. Program. 106, 2006.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.types import FloatArray
from windcli.optimize.nlp import NonlinearProgram, StoredBounds

R = TypeVar("R")


def fixed_mask(problem: NonlinearProgram) -> npt.NDArray[np.bool_]:
    """Variables whose lower and upper bounds coincide."""
    lo = np.asarray(problem.x_lower, dtype=float)
    hi = np.asarray(problem.x_upper, dtype=float)
    return np.isfinite(lo) & (lo == hi)


class WithoutFixed(StoredBounds):
    """``problem`` over its free variables; implements
    :class:`~windcli.optimize.nlp.NonlinearProgram`.

    The equalities and their multipliers are the original ones (same rows, same order), so a
    solver's ``lam_eq`` needs no mapping; only x does (:meth:`full`, :meth:`reduced`).
    """

    def __init__(self, problem: NonlinearProgram) -> None:
        self.problem = problem
        self.fixed = fixed_mask(problem)
        self.free = np.flatnonzero(~self.fixed)
        self._x_full = np.where(self.fixed, np.asarray(problem.x_lower, dtype=float), 0.0)
        self._lo = np.asarray(problem.x_lower, dtype=float)[self.free]
        self._hi = np.asarray(problem.x_upper, dtype=float)[self.free]
        # column selection as a sparse product: J[:, free] = J @ S (S is n x n_free)
        n = problem.n
        self._select = sp.csr_matrix(
            (np.ones(self.free.size), (self.free, np.arange(self.free.size))),
            shape=(n, self.free.size),
        )

    @property
    def any_fixed(self) -> bool:
        return bool(self.fixed.any())

    def full(self, x_free: FloatArray) -> FloatArray:
        """The point of the original problem: free values from ``x_free``, fixed at their bound."""
        x = self._x_full.copy()
        x[self.free] = x_free
        return x

    def reduced(self, x: FloatArray) -> FloatArray:
        return np.asarray(x, dtype=float)[self.free]

    # ---- NonlinearProgram protocol
    @property
    def n(self) -> int:
        return int(self.free.size)

    @property
    def m_eq(self) -> int:
        return self.problem.m_eq

    @property
    def m_ineq(self) -> int:
        return self.problem.m_ineq

    @property
    def variable_scale(self) -> FloatArray | None:
        """The free variables' declared scales (windcli/optimize/nlp.py), or None."""
        d = getattr(self.problem, "variable_scale", None)
        return None if d is None else np.asarray(d, dtype=float)[self.free]

    def initial_point(self) -> FloatArray:
        return self.reduced(self.problem.initial_point())

    def objective(self, x: FloatArray) -> float:
        return self.problem.objective(self.full(x))

    def gradient(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.problem.gradient(self.full(x)))[self.free]

    def eq_constraints(self, x: FloatArray) -> FloatArray:
        return self.problem.eq_constraints(self.full(x))

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return sp.csr_matrix(self.problem.eq_jacobian(self.full(x)) @ self._select)

    def ineq_constraints(self, x: FloatArray) -> FloatArray:
        return self.problem.ineq_constraints(self.full(x))

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return sp.csr_matrix(self.problem.ineq_jacobian(self.full(x)) @ self._select)

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.csr_matrix:
        h = self.problem.lagrangian_hessian(self.full(x), obj_factor, lam_eq, lam_ineq)
        return sp.csr_matrix(self._select.T @ h @ self._select)


def solve_without_fixed(
    solve: Callable[..., R], problem: NonlinearProgram, *args: Any, **kwargs: Any
) -> R:
    """``solve(problem, *args, **kwargs)`` with the fixed variables taken out (a no-op when
    there are none), the result mapped back to ``problem``'s variables.

    ``solve`` is any solver function of the protocol (``solve_ipm``, ``solve_scp``) returning a
    dataclass with ``x`` and optionally ``z_lower`` / ``z_upper``; an ``x0`` keyword is reduced.
    The bound multipliers of a fixed variable are those stationarity gives it, with free sign
    split as in :mod:`windcli.optimize.kkt`: v = -(grad f + J^T lam)_i, z_u = max(v, 0),
    z_l = max(-v, 0).
    """
    red = WithoutFixed(problem)
    if not red.any_fixed:
        return solve(problem, *args, **kwargs)
    if kwargs.get("x0") is not None:
        kwargs["x0"] = red.reduced(kwargs["x0"])
    ws = kwargs.get("warm_start")
    if ws is not None:  # a primal-dual start: its x and bound multipliers reduced likewise
        kwargs["warm_start"] = dataclasses.replace(
            ws, x=red.reduced(ws.x), z_lower=ws.z_lower[red.free], z_upper=ws.z_upper[red.free]
        )
    res: Any = solve(red, *args, **kwargs)
    x = red.full(np.asarray(res.x, dtype=np.float64))
    changes: dict[str, Any] = {"x": x}
    if hasattr(res, "z_lower") and hasattr(res, "z_upper"):
        lam = np.asarray(res.lam_eq, dtype=np.float64)
        fix = red.fixed
        with np.errstate(all="ignore"):
            rd = np.asarray(problem.gradient(x), dtype=np.float64)
            if lam.size:
                rd = rd + np.asarray(problem.eq_jacobian(x).T @ lam)
        v = -rd[fix]
        z_l = np.zeros(problem.n)
        z_u = np.zeros(problem.n)
        z_l[red.free], z_u[red.free] = res.z_lower, res.z_upper
        z_l[fix], z_u[fix] = np.maximum(-v, 0.0), np.maximum(v, 0.0)
        changes["z_lower"], changes["z_upper"] = z_l, z_u
    return cast(R, dataclasses.replace(res, **changes))

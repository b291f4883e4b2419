"""Our interior point method on small problems with known solutions (scipy's
test_minimize_constrained.py style), independent of wind parks."""

from __future__ import annotations

import numpy as np
import pytest
from nlp_cases import DenseNLP, circle, equality_quadratic, hs071

from windcli.core.status import SolverStatus
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.serial import solve_ipm

Arr = np.ndarray


def test_hs071() -> None:
    res = solve_ipm(hs071())
    assert res.status is SolverStatus.OPTIMAL, res.message
    # literature optimum, printed to 8 significant digits
    assert res.objective == pytest.approx(17.0140173, rel=1e-8)
    np.testing.assert_allclose(res.x, [1.0, 4.7429994, 3.8211503, 1.3794082], atol=1e-6)
    # both constraints active; multipliers with our sign convention: nu >= 0 for h <= 0
    assert res.lam_ineq[0] > 0
    # stationarity of L = f + lam c + nu h - z_l (x - l) - z_u (u - x) with the returned duals
    p = hs071()
    grad_l = (
        p.g(res.x)
        + res.lam_eq[0] * p.jc(res.x)
        + res.lam_ineq[0] * p.jh(res.x)
        - res.z_lower
        + res.z_upper
    )
    # 1e-8: the stopping test is relative at 1e-10 on scaled quantities of order 10
    assert np.max(np.abs(grad_l)) < 1e-8
    assert res.iterations <= 30


def test_box_nonconvex_objective() -> None:
    """min -x1^2 - x2^2 on the box [-1, 2]^2: a concave objective; from (1, 1.2) the method
    must end at the vertex (2, 2), f = -8 (a local minimiser)."""
    p = DenseNLP(
        n=2,
        f=lambda x: -(x @ x),
        g=lambda x: -2 * x,
        hf=lambda x: -2 * np.eye(2),
        x0=np.array([1.0, 1.2]),
        x_lower=np.full(2, -1.0),
        x_upper=np.full(2, 2.0),
    )
    res = solve_ipm(p)
    assert res.status is SolverStatus.OPTIMAL
    assert res.objective == pytest.approx(-8.0, rel=1e-8)


def test_inertia_correction_on_the_circle() -> None:
    """min x1 + x2 s.t. x1^2 + x2^2 = 2, no bounds: x* = (-1, -1), lam* = 1/2. With lam0 = 0 the
    Lagrangian Hessian is zero, so the first KKT matrix is singular on the constraint's tangent:
    the method must regularise (delta_w > 0) and still converge."""
    p = circle()
    res = solve_ipm(p)
    assert res.status is SolverStatus.OPTIMAL, res.message
    np.testing.assert_allclose(res.x, [-1.0, -1.0], atol=1e-9)
    assert res.lam_eq[0] == pytest.approx(0.5, rel=1e-8)
    assert any(h.delta_w > 0 for h in res.history)


def test_equality_only_quadratic() -> None:
    """min (x1-1)^2 + (x2-2)^2 s.t. x1 + x2 = 1 (no bounds): x* = (0, 1), lam* = 2."""
    p = equality_quadratic()
    res = solve_ipm(p)
    assert res.status is SolverStatus.OPTIMAL
    np.testing.assert_allclose(res.x, [0.0, 1.0], atol=1e-10)
    # sign convention: grad f + lam grad c = 0 -> lam = -(2(x1-1)) = 2
    assert res.lam_eq[0] == pytest.approx(2.0, rel=1e-8)


def test_infeasible_is_reported() -> None:
    """x1^2 + x2^2 = -1 has no solution: the method must not report optimal."""
    p = DenseNLP(
        n=2,
        f=lambda x: x @ x,
        g=lambda x: 2 * x,
        hf=lambda x: 2 * np.eye(2),
        x0=np.array([0.5, 0.5]),
        x_lower=np.full(2, -3.0),
        x_upper=np.full(2, 3.0),
        c=lambda x: np.array([x @ x + 1.0]),
        jc=lambda x: 2 * x,
        hc=[lambda x: 2 * np.eye(2)],
    )
    res = solve_ipm(p, IPMOptions(max_iter=200))
    assert res.status is not SolverStatus.OPTIMAL
    assert res.status in (
        SolverStatus.LOCALLY_INFEASIBLE,
        SolverStatus.NUMERICAL_FAILURE,
        SolverStatus.ITERATION_LIMIT,
    )
    assert res.residuals.primal_abs > 0.5


def test_iteration_limit_status() -> None:
    res = solve_ipm(hs071(), IPMOptions(max_iter=2))
    assert res.status is SolverStatus.ITERATION_LIMIT
    assert not res.success
    assert res.iterations == 2
    assert len(res.history) == 2

"""The IPM's variable scaling (docs/ipm.md, "Variable scaling"): a problem may declare scales d
(its ``variable_scale``, x~ = d x) and the method runs in x~ (windcli/optimize/scaling.py,
``VariableScaled``), its stopping test and its answer in the problem's own variables.

* Scales of 1 change nothing: the same iterations, the same point and multipliers, bit for bit
  (x / 1, v / 1 and 1 * v are x and v exactly; tests/ipm_histories.py's cases, polish on).
* ``VariableScaled``'s derivatives are the chain rule's (against the problem's own, exactly
  where d is a power of two: a division by 2^k only moves the exponent).
* Scales of powers of two on hs071 and the paper park's case b: the same optimum (to the
  tolerance below), and the result is in the problem's variables.
* The rating rows, asked to (``scaled``), declare d = 1 / G for their loadings j,
  G = 2 max(|y_1|, |y_2|) / I_max (rounded to a power of two); nothing unasked or in the
  inequality form.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from ipm_histories import CASES

from tests.dispatch.test_ratings_bind import _avail, _park
from windcli.dispatch.problem import Request, Weights
from windcli.dispatch.variants.ratings import RatedDispatchProblem, RatingConstraints
from windcli.dispatch.variants.variant import dispatch_problem
from windcli.optimize.fixed import WithoutFixed
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.serial import solve_ipm
from windcli.optimize.nlp import NonlinearProgram
from windcli.optimize.scaling import VariableScaled, declared_scale

#: two runs of one problem that stop at tol = 1e-10 (relative, scaled) on one optimum from
#: paths that differ (the scaling moves every iterate: hs071 16 against 35 iterations):
#: measured 6.8e-10 of 1 + ||x|| on x and 5e-10 relative on f for hs071, 5e-15 and 3e-12 on
#: the paper park (polished); 1e-6 leaves room for the path and fails on any other point
SAME_OPTIMUM = 1e-6


class Declaring:
    """``problem`` with the variable scales ``d`` declared (everything else delegated)."""

    def __init__(self, problem: NonlinearProgram, d: np.ndarray) -> None:
        self._p = problem
        self.variable_scale = d

    def __getattr__(self, name: str) -> Any:
        return getattr(self._p, name)


def _same(a: Any, b: Any) -> None:
    assert a.status is b.status
    assert a.iterations == b.iterations
    assert a.history == b.history  # every field of every iteration, exactly
    for k in ("x", "lam_eq", "lam_ineq", "z_lower", "z_upper"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.objective == b.objective
    assert a.residuals == b.residuals


@pytest.mark.parametrize("name", ["hs071", "circle", "paper_b", "generated_3x4"])
@pytest.mark.parametrize("sparse", [False, True])
def test_unit_scales_change_nothing(name: str, sparse: bool) -> None:
    opt = IPMOptions(dense_threshold=0) if sparse else IPMOptions()
    problem = CASES[name]()
    plain = solve_ipm(problem, opt)
    scaled = solve_ipm(Declaring(problem, np.ones(problem.n)), opt)
    _same(scaled, plain)


def test_no_declared_scale_means_none() -> None:
    problem = CASES["hs071"]()
    assert declared_scale(problem) is None
    assert declared_scale(WithoutFixed(problem)) is None


def test_scaled_derivatives_are_the_chain_rule() -> None:
    problem = CASES["paper_b"]()
    rng = np.random.default_rng(7)
    d = np.exp2(rng.integers(-12, 12, problem.n).astype(float))
    sc = VariableScaled(problem, d)
    x = problem.initial_point()
    xs = d * x
    np.testing.assert_array_equal(sc.unscaled(xs), x)  # powers of two: exact
    np.testing.assert_array_equal(sc.x_lower, d * problem.x_lower)
    np.testing.assert_array_equal(sc.gradient(xs), problem.gradient(x) / d)
    inv = np.diag(1.0 / d)
    jac = problem.eq_jacobian(x).toarray()
    np.testing.assert_array_equal(sc.eq_jacobian(xs).toarray(), jac @ inv)
    lam = rng.standard_normal(problem.m_eq)
    w = problem.lagrangian_hessian(x, 1.0, lam, np.zeros(0)).toarray()
    got = sc.lagrangian_hessian(xs, 1.0, lam, np.zeros(0)).toarray()
    np.testing.assert_array_equal(got, inv @ w @ inv)
    with pytest.raises(ValueError, match="positive"):
        VariableScaled(problem, np.zeros(problem.n))


@pytest.mark.parametrize("name", ["hs071", "paper_b"])
def test_scales_keep_the_optimum(name: str) -> None:
    problem = CASES[name]()
    d = np.exp2(np.resize([-6.0, 3.0, 0.0, 5.0], problem.n))
    plain = solve_ipm(problem)
    scaled = solve_ipm(Declaring(problem, d))
    assert plain.status.success and scaled.status.success, scaled.message
    scale = 1.0 + np.abs(plain.x).max()
    np.testing.assert_allclose(scaled.x, plain.x, rtol=0, atol=SAME_OPTIMUM * scale)
    assert scaled.objective == pytest.approx(plain.objective, rel=SAME_OPTIMUM)
    # the answer is in the problem's variables: the bounds hold there, and the stopping
    # test's measures are below tol there
    assert np.all(scaled.x >= problem.x_lower - 1e-9) and np.all(scaled.x <= problem.x_upper + 1e-9)
    r = scaled.residuals
    assert max(r.feasibility, r.stationarity, r.complementarity) <= IPMOptions().tol


def test_the_rating_rows_declare_their_loadings_scale() -> None:
    park = _park()
    base = dispatch_problem(park, Request(4.4, -2.0), Weights.case("b"), _avail(park))
    assert declared_scale(RatedDispatchProblem(base, form="variable")) is None  # not asked
    rated = RatedDispatchProblem(base, form="variable", scaled=True)
    rows: RatingConstraints = rated.ratings
    d = rows.var_scale()
    assert d is not None and d.shape == (rows.n_var,)
    adm = base.adm
    k = rows.branches[rows.row_branch]
    y = np.maximum(np.abs(adm.y_ff[k]), np.abs(adm.y_ft[k]))  # the from ends (one per branch)
    g = 2.0 * y / rows.i_max_pu[rows.row_branch]
    np.testing.assert_array_equal(np.log2(d), -np.round(np.log2(g)))  # a power of two near 1/G
    full = rated.variable_scale
    assert full is not None
    np.testing.assert_array_equal(full[: base.n], np.ones(base.n))
    np.testing.assert_array_equal(full[base.n :], d)
    ineq = RatedDispatchProblem(base, form="inequality", scaled=True)
    assert ineq.ratings.var_scale() is None and declared_scale(ineq) is None

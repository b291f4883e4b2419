"""The composition of NLPs (windcli/optimize/compose.py): a base problem with an Extension's
variables, rows and objective terms is a NonlinearProgram whose values and derivatives are the
base's and the extension's together, and which solves to the optimum of the same problem written
out by hand."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields

import numpy as np
import pytest
import scipy.sparse as sp
from nlp_cases import DenseNLP, hs071

from windcli.core.types import FloatArray, IntArray
from windcli.optimize.compose import ExtendedProblem, Extension
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.serial import solve_ipm


class _FixedPattern(DenseNLP):
    """hs071 whose matrices keep every entry, zeros too: one pattern from call to call, as
    ExtendedProblem requires of its base (DenseNLP drops zeros)."""

    @staticmethod
    def _full(m: sp.spmatrix) -> sp.csr_matrix:
        d = m.toarray()
        r, c = np.indices(d.shape)
        return sp.csr_matrix((d.ravel(), (r.ravel(), c.ravel())), shape=d.shape)

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return self._full(super().eq_jacobian(x))

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return self._full(super().ineq_jacobian(x))

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.csr_matrix:
        return self._full(super().lagrangian_hessian(x, obj_factor, lam_eq, lam_ineq))


def _hs071() -> _FixedPattern:
    return _FixedPattern(**{f.name: getattr(hs071(), f.name) for f in fields(DenseNLP)})


class _Toy(Extension):
    """One variable y in [-1, 5]; c_e = y - x0 x1 = 0; h_e = y^2 + x2 - 10 <= 0;
    f_e = 0.5 y^2 + x3 y (on hs071, whose n = 4: y is column 4)."""

    n_var, m_eq, m_ineq = 1, 1, 1

    def __init__(self, replaces: bool = False) -> None:
        self.replaces_objective = replaces

    def var_bounds(self) -> tuple[FloatArray, FloatArray]:
        return np.array([-1.0]), np.array([5.0])

    def var_start(self, x_base: FloatArray) -> FloatArray:
        return np.array([x_base[0] * x_base[1]])

    def objective(self, x: FloatArray) -> float:
        return 0.5 * x[4] ** 2 + x[3] * x[4]

    def gradient(self, x: FloatArray) -> tuple[IntArray, FloatArray]:
        return np.array([3, 4]), np.array([x[4], x[4] + x[3]])

    def eq_values(self, x: FloatArray) -> FloatArray:
        return np.array([x[4] - x[0] * x[1]])

    def eq_pattern(self) -> tuple[IntArray, IntArray]:
        return np.array([0, 0, 0]), np.array([0, 1, 4])

    def eq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return np.array([-x[1], -x[0], 1.0])

    def ineq_values(self, x: FloatArray) -> FloatArray:
        return np.array([x[4] ** 2 + x[2] - 10.0])

    def ineq_pattern(self) -> tuple[IntArray, IntArray]:
        return np.array([0, 0]), np.array([2, 4])

    def ineq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return np.array([1.0, 2.0 * x[4]])

    def hessian_pattern(self) -> tuple[IntArray, IntArray]:
        return np.array([4, 3, 4, 0, 1, 4]), np.array([4, 4, 3, 1, 0, 4])

    def hessian_values(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> FloatArray:
        return np.array(
            [obj_factor, obj_factor, obj_factor, -lam_eq[0], -lam_eq[0], 2.0 * lam_ineq[0]]
        )


def _lagrangian(
    p: ExtendedProblem, x: FloatArray, sigma: float, le: FloatArray, li: FloatArray
) -> float:
    return sigma * p.objective(x) + le @ p.eq_constraints(x) + li @ p.ineq_constraints(x)


def _fd_gradient(fun: Callable[[FloatArray], float], x: FloatArray, h: float = 1e-6) -> FloatArray:
    """Central differences: their error is O(h^2) times the third derivative (about 1e-10
    here), so 1e-6 relative agreement tests the derivatives, not the rounding."""
    e = np.eye(x.size)
    return np.array([(fun(x + h * e[i]) - fun(x - h * e[i])) / (2 * h) for i in range(x.size)])


POINTS = np.random.default_rng(7).uniform(1.0, 4.0, size=(5, 5))


@pytest.mark.parametrize("replaces", [False, True])
@pytest.mark.parametrize("x", list(POINTS))
def test_derivatives_are_those_of_the_values(x: FloatArray, replaces: bool) -> None:
    p = ExtendedProblem(_hs071(), _Toy(replaces))
    assert (p.n, p.m_eq, p.m_ineq) == (5, 2, 2)
    np.testing.assert_allclose(p.gradient(x), _fd_gradient(p.objective, x), rtol=1e-6, atol=1e-8)
    for values, jac in (
        (p.eq_constraints, p.eq_jacobian),
        (p.ineq_constraints, p.ineq_jacobian),
    ):
        j = jac(x).toarray()
        assert j.shape == (2, 5)
        for row in range(2):
            fd = _fd_gradient(lambda z, r=row, v=values: v(z)[r], x)
            np.testing.assert_allclose(j[row], fd, rtol=1e-6, atol=1e-8)
    sigma, le, li = 0.7, np.array([0.3, -1.2]), np.array([0.5, 2.0])
    hess = p.lagrangian_hessian(x, sigma, le, li).toarray()
    fd = np.array(
        [
            _fd_gradient(
                lambda z, i=i: _fd_gradient(lambda w: _lagrangian(p, w, sigma, le, li), z, 1e-4)[i],
                x,
                1e-4,
            )
            for i in range(5)
        ]
    )
    # nested central differences with h = 1e-4: O(h^2) = 1e-8 truncation, rounding ~1e-7
    np.testing.assert_allclose(hess, fd, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(hess, hess.T)


def test_points_map_back_and_forth() -> None:
    base = _hs071()
    p = ExtendedProblem(base, _Toy())
    x0 = p.initial_point()
    np.testing.assert_array_equal(p.base_point(x0), base.initial_point())
    assert x0[4] == base.initial_point()[0] * base.initial_point()[1]
    np.testing.assert_array_equal(p.x_lower, np.append(base.x_lower, -1.0))
    np.testing.assert_array_equal(p.x_upper, np.append(base.x_upper, 5.0))
    # an extension that adds nothing hands the base's matrices through unchanged
    plain = ExtendedProblem(base, Extension())
    x = base.initial_point()
    assert plain.n == base.n and plain.objective(x) == base.objective(x)
    np.testing.assert_array_equal(plain.eq_jacobian(x).toarray(), base.eq_jacobian(x).toarray())


def _by_hand() -> DenseNLP:
    """hs071 with the toy's additions written out as one dense problem."""
    b = hs071()
    z = np.zeros

    def f(x: FloatArray) -> float:
        return b.f(x[:4]) + 0.5 * x[4] ** 2 + x[3] * x[4]

    def g(x: FloatArray) -> FloatArray:
        out = np.append(b.g(x[:4]), x[4] + x[3])
        out[3] += x[4]
        return out

    def hf(x: FloatArray) -> FloatArray:
        h = z((5, 5))
        h[:4, :4] = b.hf(x[:4])
        h[4, 4] = h[3, 4] = h[4, 3] = 1.0
        return h

    def pad(m: FloatArray) -> FloatArray:
        out = z((5, 5))
        out[:4, :4] = m
        return out

    def c(x: FloatArray) -> FloatArray:
        return np.append(b.c(x[:4]), x[4] - x[0] * x[1])

    def jc(x: FloatArray) -> FloatArray:
        j = z((2, 5))
        j[0, :4] = b.jc(x[:4])
        j[1] = [-x[1], -x[0], 0.0, 0.0, 1.0]
        return j

    def hc_new(x: FloatArray) -> FloatArray:
        h = z((5, 5))
        h[0, 1] = h[1, 0] = -1.0
        return h

    def h(x: FloatArray) -> FloatArray:
        return np.append(b.h(x[:4]), x[4] ** 2 + x[2] - 10.0)

    def jh(x: FloatArray) -> FloatArray:
        j = z((2, 5))
        j[0, :4] = b.jh(x[:4])
        j[1] = [0.0, 0.0, 1.0, 0.0, 2.0 * x[4]]
        return j

    def hh_new(x: FloatArray) -> FloatArray:
        m = z((5, 5))
        m[4, 4] = 2.0
        return m

    x0 = np.append(b.x0, b.x0[0] * b.x0[1])
    return DenseNLP(
        n=5, f=f, g=g, hf=hf, x0=x0,
        x_lower=np.append(b.x_lower, -1.0), x_upper=np.append(b.x_upper, 5.0),
        c=c, jc=jc, hc=[lambda x, m=m: pad(m(x[:4])) for m in b.hc] + [hc_new],
        h=h, jh=jh, hh=[lambda x, m=m: pad(m(x[:4])) for m in b.hh] + [hh_new],
    )  # fmt: skip


def test_solves_to_the_optimum_of_the_problem_written_out() -> None:
    options = IPMOptions(tol=1e-10)
    composed = solve_ipm(ExtendedProblem(_hs071(), _Toy()), options)
    by_hand = solve_ipm(_by_hand(), options)
    assert composed.success and by_hand.success
    # the same problem from the same start: both stop within tol of one KKT point
    np.testing.assert_allclose(composed.x, by_hand.x, rtol=1e-7, atol=1e-8)
    assert composed.objective == pytest.approx(by_hand.objective, rel=1e-9)

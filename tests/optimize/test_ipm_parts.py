"""The parts of our interior point method, each alone: the KKT system and its inertia
correction, the iteration state's measures and Newton direction, the Mehrotra and monotone
targets, the filter and its line search."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from windcli.optimize.ipm.filter import (
    Filter,
    Reference,
    acceptable,
    filter_line_search,
    reference_point,
)
from windcli.optimize.ipm.kkt_system import KKTSystem, correct_inertia
from windcli.optimize.ipm.mehrotra import affine_rhs, mehrotra_target, monotone_target
from windcli.optimize.ipm.state import (
    Direction,
    Frame,
    Iterate,
    fraction_to_boundary,
    max_steps,
    measures,
    newton_direction,
)

RNG = np.random.default_rng(3)


def _kkt_dense(w: np.ndarray, j: np.ndarray, sigma: np.ndarray, dw: float) -> np.ndarray:
    m = j.shape[0]
    return np.block([[w + np.diag(sigma + dw), j.T], [j, np.zeros((m, m))]])


# ---- KKT system and inertia correction
def test_kkt_inertia_and_refined_solve() -> None:
    n, m = 6, 2
    a = RNG.standard_normal((n, n))
    w = a @ a.T + np.eye(n)  # positive definite: inertia (n, m)
    j = RNG.standard_normal((m, n))
    kkt = KKTSystem(n, m, delta_c=1e-9, refine_steps=3)
    ok, npos, nneg = kkt.factorise(sp.csr_matrix(w), sp.csr_matrix(j), np.ones(n), 0.0)
    assert (ok, npos, nneg) == (True, n, m)
    rhs = RNG.standard_normal(n + m)
    sol = kkt.solve(rhs)
    # refinement removes the dc = 1e-9 regularisation: the unregularised system is solved to
    # round-off (condition number of this K is ~1e2)
    exact = np.linalg.solve(_kkt_dense(w, j, np.ones(n), 0.0), rhs)
    np.testing.assert_allclose(sol, exact, rtol=1e-12, atol=1e-12)


def test_inertia_correction_raises_delta_w_until_the_inertia_is_right() -> None:
    n, m = 4, 1
    w = np.diag([1.0, 1.0, -5.0, 1.0])  # indefinite on the null space of J
    j = np.array([[1.0, 0.0, 0.0, 0.0]])
    kkt = KKTSystem(n, m, delta_c=1e-9, refine_steps=3)
    out = correct_inertia(
        kkt, sp.csr_matrix(w), sp.csr_matrix(j), np.zeros(n), 0.0, 0.0, 1e-4, 1e40
    )
    assert out.ok and out.corrected
    # the first trial 1e-4 and then x100 each: 1e-4, 1e-2, 1, 100 > 5 is the first that works
    assert out.delta_w == pytest.approx(100.0)
    _, npos, nneg = kkt.factorise(sp.csr_matrix(w), sp.csr_matrix(j), np.zeros(n), out.delta_w)
    assert (npos, nneg) == (n, m)
    # already right: no correction, delta_w_boost used as it is
    good = correct_inertia(
        kkt, sp.csr_matrix(np.eye(n)), sp.csr_matrix(j), np.zeros(n), 0.0, 0.0, 1e-4, 1e40
    )
    assert good.ok and not good.corrected and good.delta_w == 0.0
    # a cap below what is needed: failure is reported, not a wrong factor
    capped = correct_inertia(
        kkt, sp.csr_matrix(w), sp.csr_matrix(j), np.zeros(n), 0.0, 0.0, 1e-4, 1.0
    )
    assert not capped.ok


# ---- iteration state
def _state(n: int = 3, m: int = 1) -> tuple[Frame, Iterate]:
    fr = Frame(n, m, 0, np.arange(n), np.array([0]))
    x = np.array([0.5, 1.0, 2.0])
    st = Iterate(
        x=x,
        s=np.zeros(0),
        sl=x.copy(),  # lower bounds at 0
        su=np.array([1.5]),  # upper bound of x0 at 2
        lam=np.array([0.3]),
        nu=np.zeros(0),
        zl=np.array([0.2, 0.1, 0.05]),
        zu=np.array([0.4]),
        f=1.0,
        c=np.array([0.5 + 1.0 + 2.0 - 3.0]),
        h=np.zeros(0),
        g=np.array([1.0, -1.0, 0.5]),
        jc=sp.csr_matrix(np.ones((1, n))),
        jh=sp.csr_matrix((0, n)),
    )
    return fr, st


def test_measures_by_hand() -> None:
    fr, st = _state()
    me = measures(fr, st)
    rd = st.g + 0.3 - st.zl
    rd[0] += 0.4
    np.testing.assert_allclose(me.rd, rd, rtol=0, atol=1e-15)
    gap = 0.5 * 0.2 + 1.0 * 0.1 + 2.0 * 0.05 + 1.5 * 0.4
    assert me.mu == pytest.approx(gap / 4, rel=1e-15)
    assert me.comp == pytest.approx(gap / 3.0, rel=1e-15)  # 1 + ||x||_inf = 3
    assert me.feas == pytest.approx(0.5 / 3.0, rel=1e-15)
    assert me.stat == pytest.approx(np.max(np.abs(rd)) / 1.4, rel=1e-15)


def test_newton_direction_solves_the_linearised_kkt_conditions() -> None:
    fr, st = _state()
    n, m = fr.n, fr.m
    w = np.diag([2.0, 1.0, 3.0])
    sig = np.zeros(n)
    sig[fr.il] += st.zl / st.sl
    sig[fr.iu] += st.zu / st.su
    kkt = KKTSystem(n, m, delta_c=1e-9, refine_steps=3)
    kkt.factorise(sp.csr_matrix(w), st.jc, sig, 0.0)
    rd = measures(fr, st).rd
    target = 0.01
    r_l = st.sl * st.zl - target
    r_u = st.su * st.zu - target
    d = newton_direction(fr, st, kkt, rd, r_l, r_u, np.zeros(0))
    # stationarity: W dx + J^T dlam - dzl + dzu = -rd ; feasibility: J dx = -c
    lin = w @ d.dx + st.jc.T @ d.dlam
    lin[fr.il] -= d.dzl
    lin[fr.iu] += d.dzu
    np.testing.assert_allclose(lin, -rd, atol=1e-12)
    np.testing.assert_allclose(st.jc @ d.dx, -st.c, atol=1e-12)
    # complementarity: Z dx + X dz = -(X Z e - target)
    np.testing.assert_allclose(st.zl * d.dx + st.sl * d.dzl, -r_l, atol=1e-12)
    np.testing.assert_allclose(-st.zu * d.dx[fr.iu] + st.su * d.dzu, -r_u, atol=1e-12)


def test_fraction_to_boundary() -> None:
    v = np.array([1.0, 2.0])
    assert fraction_to_boundary(v, np.array([1.0, 1.0]), 0.99) == 1.0
    assert fraction_to_boundary(v, np.array([-2.0, 0.0]), 0.99) == pytest.approx(0.495)
    fr, st = _state()
    d = Direction(np.array([-1.0, 0.0, 0.0]), np.zeros(1), -st.zl, np.zeros(1), *[np.zeros(0)] * 2)
    ap, ad = max_steps(fr, st, d, 0.99)
    assert ap == pytest.approx(0.99 * 0.5)  # x0 = 0.5 from its lower bound
    assert ad == pytest.approx(0.99)  # every z_l halves... to zero at alpha = 1


# ---- barrier targets
def test_mehrotra_target() -> None:
    fr, st = _state()
    mu = measures(fr, st).mu
    # an affine step that closes every complementarity gap exactly at alpha = 1
    aff = Direction(
        np.array([-st.sl[0] * 0.5, 0.0, 0.0]),
        np.zeros(1),
        -st.zl,
        -st.zu,
        np.zeros(0),
        np.zeros(0),
    )
    t = mehrotra_target(fr, st, aff, mu, 0.0, mu, 1e-10, 0.0, 1.0, 1e-12)
    assert t.sigma == pytest.approx(0.0, abs=1e-30)
    assert t.target == pytest.approx(1e-12)  # the floor min(mu, mu_min)
    # the corrector adds dX_aff dZ_aff
    np.testing.assert_allclose(
        t.r_l, st.sl * st.zl + aff.dx[fr.il] * aff.dzl - t.target, rtol=1e-15
    )
    # feasibility far behind complementarity: at least 0.1 centring
    t2 = mehrotra_target(fr, st, aff, mu, 1.0, 1e-6, 1e-10, 0.0, 1.0, 1e-12)
    assert t2.sigma == pytest.approx(0.1)
    # no step at all: mu_aff = mu, sigma = 1 (pure centring)
    still = Direction(np.zeros(3), np.zeros(1), np.zeros(3), np.zeros(1), np.zeros(0), np.zeros(0))
    t3 = mehrotra_target(fr, st, still, mu, 0.0, mu, 1e-10, 0.0, 1.0, 1e-12)
    assert t3.sigma == pytest.approx(1.0)
    np.testing.assert_allclose(affine_rhs(st)[0], st.sl * st.zl)


def test_monotone_target_decreases_mu_bar_once_its_problem_is_solved() -> None:
    fr, st = _state()
    mu = measures(fr, st).mu
    t, mu_bar, dec = monotone_target(fr, st, mu, -1.0, 10.0, 10.0, 1e-12)  # not solved: keep
    assert mu_bar == pytest.approx(mu) and not dec and t.target == mu_bar
    t, mu_bar, dec = monotone_target(fr, st, mu, 10.0, 0.0, 0.0, 1e-12)  # solved to 10 mu_bar
    assert dec and mu_bar < 10.0


# ---- filter and line search
def test_filter_dominance() -> None:
    filt = Filter()
    assert filt.allows(1.0, 1.0)
    filt.augment(1.0, 1.0)
    assert not filt.allows(1.0, 1.0)  # the corner itself (with margins) is forbidden
    assert filt.allows(0.5, 2.0) and filt.allows(2.0, 0.5)
    assert not filt.allows(2.0, 2.0)
    filt.clear()
    assert len(filt) == 0


def test_acceptance_rules() -> None:
    ref = Reference(f=1.0, theta=1.0, phi=1.0, slope=-1.0, theta_min=0.1, theta_max=10.0)
    filt = Filter()
    # h-type (theta above theta_min): enough decrease of theta or of f
    assert acceptable(ref, filt, 1.0, 2.0, 0.5, 2.0, 1e-4) == (True, False)
    assert acceptable(ref, filt, 1.0, 2.0, 1.0, 2.0, 1e-4) == (False, False)
    assert acceptable(ref, filt, 1.0, 0.5, 1.0, 0.5, 1e-4) == (True, False)
    assert acceptable(ref, filt, 1.0, 0.5, 11.0, 0.5, 1e-4)[0] is False  # above theta_max
    # f-type (switching condition, theta below theta_min): Armijo on the barrier function
    ref2 = Reference(f=1.0, theta=0.0, phi=1.0, slope=-1.0, theta_min=0.1, theta_max=10.0)
    assert acceptable(ref2, filt, 1.0, 0.0, 0.0, 0.5, 1e-4) == (True, True)
    assert acceptable(ref2, filt, 1.0, 0.0, 0.0, 1.0, 1e-4) == (False, True)


def test_line_search_full_step_on_a_quadratic_and_backtracking() -> None:
    """min x^2 on x >= -10 from x = 3 with the Newton step dx = -3: the full step is taken; a
    direction twice too long is cut back once."""
    fr = Frame(1, 0, 0, np.array([0]), np.zeros(0, dtype=np.int64))

    def evaluate(x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        return float(x @ x), np.zeros(0), np.zeros(0)

    x = np.array([3.0])
    st = Iterate(
        x, np.zeros(0), x + 10.0, np.zeros(0), np.zeros(0), np.zeros(0), np.array([1e-9]),
        np.zeros(0), 9.0, np.zeros(0), np.zeros(0), 2 * x, sp.csr_matrix((0, 1)),
        sp.csr_matrix((0, 1)),
    )  # fmt: skip
    zeros = np.zeros(0)

    class NoEqualities:  # the second-order correction's solve: no equality rows
        def solve(self, rhs: np.ndarray) -> np.ndarray:
            return np.zeros_like(rhs)

    for dx, alpha_want in ((-3.0, 1.0), (-6.5, 0.5)):
        d = Direction(np.array([dx]), zeros, np.zeros(1), zeros, zeros, zeros)
        ref = reference_point(fr, st, d, 0.0, 1e-4, 1e4)
        ls = filter_line_search(
            fr, st, d, ref, Filter(), 1.0, 0.99, 0.0, evaluate, NoEqualities(), 1e-4, 0.5, 40
        )
        assert ls.accepted and ls.f_type
        assert ls.alpha == alpha_want
        assert ls.backtracks == (0 if alpha_want == 1.0 else 1)


def test_fast_init_keeps_a_frozen_dataclass() -> None:
    """records.fast_init: the same fields, defaults, equality and replace, and still frozen."""
    import dataclasses

    from windcli.optimize.records import IterationRecord

    rec = IterationRecord(1, 2.0, 3.0, 4.0, 5.0, 0.5, 1.0, 1.0, 0.0, 0)
    assert rec.phase == "main"  # the default
    assert rec == IterationRecord(
        iteration=1,
        objective=2.0,
        primal_infeasibility=3.0,
        dual_infeasibility=4.0,
        complementarity=5.0,
        sigma=0.5,
        alpha_primal=1.0,
        alpha_dual=1.0,
        delta_w=0.0,
        backtracks=0,
    )
    assert dataclasses.replace(rec, iteration=7).iteration == 7
    with pytest.raises(dataclasses.FrozenInstanceError):
        rec.iteration = 2  # type: ignore[misc]
    with pytest.raises(TypeError):
        IterationRecord(1, 2.0)  # type: ignore[call-arg]


def test_fast_init_refuses_what_it_would_skip() -> None:
    """A __post_init__ (validation), an init=False or a kw_only field would be skipped by the
    written __init__ without a word: fast_init refuses them."""
    import dataclasses

    from windcli.optimize.records import fast_init

    @dataclasses.dataclass(frozen=True)
    class Checked:
        a: float

        def __post_init__(self) -> None:
            if self.a < 0:
                raise ValueError("a < 0")

    @dataclasses.dataclass(frozen=True)
    class Derived:
        a: float
        b: float = dataclasses.field(init=False, default=0.0)

    @dataclasses.dataclass(frozen=True, kw_only=True)
    class Keywords:
        a: float

    for cls in (Checked, Derived, Keywords):
        with pytest.raises(TypeError):
            fast_init(cls)

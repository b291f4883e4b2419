"""Batched dispatch (windcli/dispatch/batch.py) against the serial IPM of the solver registry.

Steps are seeded random: per turbine an available power from 20 % to 100 % of its rating, about
one turbine in eight stopped (Po = 0: P and Q fixed at 0), a request from 30 % to 110 % of the
available power and Q from -0.3 P to 0.3 P; weights of cases a and b. Both methods stop at the
default tol 1e-10 (relative, scaled), so on the same local optimum their points agree far below
the 1e-6 MW asked of a sweep row (measured: 6e-8 pu at worst over 256 paper-park steps; the
tolerances below say why each is what it is).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from batch_steps import random_steps

import windcli.optimize.ipm.batched as batch_ipm
from windcli.core.errors import InputError
from windcli.core.status import SolverStatus
from windcli.dispatch.batch import BatchDispatchProblem, solve_dispatch_batch
from windcli.dispatch.problem import PreparedPark, Weights
from windcli.dispatch.solvers import SolveOptions, WarmStart, get_solver
from windcli.network.generate import generate_park_doc
from windcli.network.park import load_park, park_from_dict


def serial_outcomes(prepared, weights, requests, avail, options):
    ipm = get_solver("ipm")
    out = []
    for r, a in zip(requests, avail, strict=True):
        pb = prepared.problem(r, weights, a.p_max_mw, a.p_min_mw, a.q_min_mvar, a.q_max_mvar)
        out.append(ipm.solve(pb, options))
    return out


@pytest.fixture(scope="module")
def paper():
    park = load_park(None)
    return park, PreparedPark(park)


def assert_same_outcomes(park, prepared, batch, serial, tol: float, mw_tol: float, skip=()) -> int:
    """Every step: same status, set-points within ``mw_tol`` MW / MVAr, the whole point within
    1e-6 pu, multipliers within 1e-6 of their scale. Returns how many steps meet their request
    (objective ~0: case a's optimum is not unique there)."""
    lay = prepared.layout
    base = park.s_mva
    met = 0
    for k, (b, s) in enumerate(zip(batch, serial, strict=True)):
        assert b.status is s.status
        if k in skip:
            continue
        assert b.name == "ipm"
        assert b.x is not None and s.x is not None
        assert np.max(np.abs(b.x[lay.pg] - s.x[lay.pg])) * base <= mw_tol
        assert np.max(np.abs(b.x[lay.qg] - s.x[lay.qg])) * base <= mw_tol
        np.testing.assert_allclose(b.x, s.x, atol=1e-6)
        # multipliers: duals converge like the square root of the primal accuracy near
        # degenerate bounds; measured ~1e-9
        assert s.lam_eq is not None and b.lam_eq is not None
        scale = 1.0 + float(np.max(np.abs(s.lam_eq)))
        np.testing.assert_allclose(b.lam_eq, s.lam_eq, atol=1e-6 * scale)
        np.testing.assert_allclose(b.z_lower, s.z_lower, atol=1e-6 * scale)
        np.testing.assert_allclose(b.z_upper, s.z_upper, atol=1e-6 * scale)
        assert b.objective == pytest.approx(s.objective, rel=1e-6, abs=1e-14)
        if b.status is SolverStatus.OPTIMAL:
            assert b.residuals is not None and b.residuals.feasibility <= tol
        met += int(abs(s.objective) < 1e-12)
    return met


@pytest.mark.parametrize("case", ["a", "b"])
def test_paper_park_steps_equal_the_serial_ipm(paper, case: str) -> None:
    """Case a's optimum is not unique where the request is met (any split of P and Q among the
    turbines that meets it is optimal): the batch must follow the serial IPM's iterates to end
    where it ends. Those steps are most of the 60."""
    park, prepared = paper
    weights = Weights.case(case)
    requests, avail = random_steps(park, 60, seed=11 if case == "a" else 12)
    assert any(a.stopped.any() for a in avail)
    options = SolveOptions()
    batch = solve_dispatch_batch(prepared, weights, requests, avail, options)
    serial = serial_outcomes(prepared, weights, requests, avail, options)
    assert all(b.status is SolverStatus.OPTIMAL for b in batch)
    # set-points: 1e-6 MW (the sweep's promise) in case b (measured 1.0e-8 MW at worst); in
    # case a, where the request is met, every split is optimal and tol 1e-10 leaves the point
    # free along that valley: the batch's other rounding (exact null-space solves, not
    # regularised Bunch-Kaufman) moved one of the 60 steps 2.7e-6 MW along it (same
    # iterations, same delta_w sequence); 5e-6 MW is that measured gap with a margin
    mw_tol = 5e-6 if case == "a" else 1e-6
    met = assert_same_outcomes(park, prepared, batch, serial, options.tol, mw_tol)
    if case == "a":
        assert met >= 10  # measured: 14 of the 60 meet their request


@pytest.mark.parametrize("case", ["a", "b"])
def test_forty_turbine_park_steps_equal_the_serial_ipm(case: str) -> None:
    """On 40 turbines some steps are sensitive to round-off in the serial IPM itself (hard,
    nonconvex, 40-60 iterations): a start perturbed by 1e-14 relative sends it to another
    local optimum. Such a step may end elsewhere in the batch too (its linear algebra rounds
    differently); the test checks that every step where the batch differs is one of those, and
    that both ends are optima of nearly the same value. Every other step: as on the paper park."""
    park = park_from_dict(generate_park_doc(4, 10, preset="paper"))
    prepared = PreparedPark(park)
    weights = Weights.case(case)
    requests, avail = random_steps(park, 12, seed=3)
    options = SolveOptions()
    batch = solve_dispatch_batch(prepared, weights, requests, avail, options)
    serial = serial_outcomes(prepared, weights, requests, avail, options)
    ipm = get_solver("ipm")
    sensitive = []
    for k, (b, s) in enumerate(zip(batch, serial, strict=True)):
        assert b.x is not None and s.x is not None
        if np.max(np.abs(b.x - s.x)) <= 1e-6:
            continue
        r, a = requests[k], avail[k]
        pb = prepared.problem(r, weights, a.p_max_mw, a.p_min_mw, a.q_min_mvar, a.q_max_mvar)
        # the serial IPM is as sensitive here: from one of a few starts perturbed by round-off
        # (1e-14 or 1e-13 relative) it ends at the batch's point. Measured on step 7 of case
        # b: 5 of these 16 starts do (the first at seed 2, 1e-13), the others end at s.x
        reached = False
        for seed in range(8):
            rng = np.random.default_rng(seed)
            for eps in (1e-14, 1e-13):
                x0 = pb.initial_point() * (1.0 + eps * rng.standard_normal(prepared.layout.n))
                moved = ipm.solve(pb, SolveOptions(warm_start=WarmStart(x=x0)))
                assert moved.x is not None
                if np.max(np.abs(moved.x - b.x)) <= 1e-6:
                    reached = True
                    break
            if reached:
                break
        assert reached, f"step {k}: no perturbed serial start reaches the batch's point"
        assert b.status is SolverStatus.OPTIMAL is s.status
        assert b.objective == pytest.approx(s.objective, rel=5e-3)
        sensitive.append(k)
    assert len(sensitive) <= 2  # measured: step 7 in case b, none in case a
    # set-points: case b's split is fixed only weakly by tol 1e-10 (3.5e-5 MW from another
    # start, docs/scale.md); measured here 7e-6 MVAr at worst in case b, 7e-12 pu in case a
    mw_tol = 2e-5 if case == "b" else 1e-6
    met = assert_same_outcomes(park, prepared, batch, serial, options.tol, mw_tol, skip=sensitive)
    if case == "a":
        assert met >= 3  # measured: 3 of the 12 meet their request


def _stacked_derivatives(bp: BatchDispatchProblem, x, blocks, of, lam):
    """The Jacobian and Hessian data as the batch formed them before the distinct-value
    matrices: every triplet block stacked, then one slot sum (docs/ipm.md)."""
    import scipy.sparse as sp

    from windcli.dispatch.evaluate import _slot_sum
    from windcli.network import batch_forms as bf

    pp = bp.prepared
    vm, va = bp._polar(x)
    k, nb = x.shape[0], pp.net.n_bus
    s_th, s_vm = bf.jacobian_values(pp.sbus, vm, va)
    l_th, l_vm = bf.jacobian_values(pp.loss, vm, va)
    s_th, s_vm = s_th[:, pp._s_keep], s_vm[:, pp._s_keep]
    l_th, l_vm = l_th[:, pp._l_keep], l_vm[:, pp._l_keep]
    const = np.broadcast_to(pp._jac_const, (k, pp._jac_const.size))
    trip = np.hstack([s_th.real, s_vm.real, s_th.imag, s_vm.imag, -l_th.real, -l_vm.real, const])
    jac = (_slot_sum(pp._jac) @ trip.T).T
    lam_p, lam_q = np.empty((k, nb)), np.empty((k, nb))
    lam_p[:, pp.order], lam_q[:, pp.order] = lam[:, :nb], lam[:, nb : 2 * nb]
    saa, sav, svv = bf.hessian_values(pp.sbus, vm, va, lam_p - 1j * lam_q)
    laa, lav, lvv = bf.hessian_values(pp.loss, vm, va, -lam[:, 2 * nb :].astype(complex))
    keep = pp._h_keep
    obj = of[:, None] * bp._obj_hess[None, :]
    h_av = np.hstack([sav, lav])[:, keep]
    trip = np.hstack(
        [np.hstack([saa, laa])[:, keep], h_av, h_av, np.hstack([svv, lvv])[:, keep], obj]
    )
    hess = (sp.csr_matrix(_slot_sum(pp._hess)) @ trip.T).T
    return jac, hess


@pytest.mark.parametrize(("name", "k"), [("paper", 5), ("paper", 300), ("gen", 3), ("gen", 144)])
def test_derivatives_are_the_stacked_triplets_bit_for_bit(name: str, k: int) -> None:
    """eq_jacobian and lagrangian_hessian sum the distinct values with signs and factors in
    the matrix: the same bits as the stacked triplets, for batches below and above the size
    from which numpy reuses a temporary operand (the terms' copy in batch_forms)."""
    park = (
        load_park(None)
        if name == "paper"
        else park_from_dict(generate_park_doc(4, 10, preset="paper"))
    )
    prepared = PreparedPark(park)
    requests, avail = random_steps(park, k, seed=11)
    bp = BatchDispatchProblem.from_steps(prepared, Weights.case("b"), requests, avail)
    rng = np.random.default_rng(k)
    x = bp.initial_point() + 1e-2 * rng.standard_normal((k, bp.n))
    blocks = np.arange(k)
    lam = rng.standard_normal((k, bp.m))
    of = rng.uniform(0.5, 2.0, k)
    jac, hess = _stacked_derivatives(bp, x, blocks, of, lam)
    bp.eq_constraints(x, blocks)  # the terms then come from the cache, as in the IPM

    def bits(a):
        return np.ascontiguousarray(a).view(np.int64)

    np.testing.assert_array_equal(bits(bp.eq_jacobian(x, blocks)), bits(jac))
    np.testing.assert_array_equal(bits(bp.lagrangian_hessian(x, blocks, of, lam)), bits(hess))


def test_initial_point_is_the_serial_problems(paper) -> None:
    park, prepared = paper
    requests, avail = random_steps(park, 9, seed=5)
    w = Weights.case("b")
    bp = BatchDispatchProblem.from_steps(prepared, w, requests, avail)
    x0 = bp.initial_point()
    for k, (r, a) in enumerate(zip(requests, avail, strict=True)):
        pb = prepared.problem(r, w, a.p_max_mw, a.p_min_mw, a.q_min_mvar, a.q_max_mvar)
        # both power flows stop at 1e-12 pu mismatch: the states agree to ~1e-12
        np.testing.assert_allclose(x0[k], pb.initial_point(), atol=1e-10)
        np.testing.assert_array_equal(bp.x_lower[k], pb.x_lower)
        np.testing.assert_array_equal(bp.x_upper[k], pb.x_upper)
        xk = x0[k : k + 1] + 0.01
        blk = np.array([k])
        assert bp.objective(xk, blk)[0] == pytest.approx(pb.objective(xk[0]), rel=1e-14)
        np.testing.assert_allclose(
            bp.eq_constraints(xk, blk)[0], pb.eq_constraints(xk[0]), atol=1e-14
        )
        np.testing.assert_allclose(
            bp.eq_jacobian(xk, blk)[0], pb.eq_jacobian(xk[0]).data, atol=1e-13
        )
        lam = np.linspace(-1.0, 1.0, pb.m_eq)
        h = pb.lagrangian_hessian(xk[0], 0.7, lam, np.zeros(0))
        hb = bp.lagrangian_hessian(xk, blk, np.array([0.7]), lam[None, :])[0]
        np.testing.assert_allclose(hb, h.data, atol=1e-13)


def test_iteration_limit_batch_of_one_and_chunks(paper) -> None:
    park, prepared = paper
    w = Weights.case("b")
    requests, avail = random_steps(park, 12, seed=6)
    limited = solve_dispatch_batch(prepared, w, requests, avail, SolveOptions(max_iter=3))
    serial = serial_outcomes(prepared, w, requests, avail, SolveOptions(max_iter=3))
    for b, s in zip(limited, serial, strict=True):
        assert b.status is SolverStatus.ITERATION_LIMIT is s.status
        assert b.iterations == 3 == s.iterations
    whole = solve_dispatch_batch(prepared, w, requests, avail)
    chunks = solve_dispatch_batch(prepared, w, requests, avail, max_batch=5)
    for a, c in zip(whole, chunks, strict=True):
        # blocks do not see each other: chunking changes nothing beyond round-off (batched
        # BLAS kernels may sum in another order for another stack size)
        np.testing.assert_allclose(a.x, c.x, rtol=0.0, atol=1e-12)
        assert a.iterations == c.iterations
    one = solve_dispatch_batch(prepared, w, requests[3:4], avail[3:4])[0]
    s = serial_outcomes(prepared, w, requests[3:4], avail[3:4], SolveOptions())[0]
    assert one.iterations == s.iterations
    np.testing.assert_allclose(one.x, s.x, atol=1e-8)
    # the chunk's wall time is shared evenly
    assert len({o.solve_time_s for o in chunks[:5]}) == 1


def test_handed_back_blocks_are_solved_serially(paper, monkeypatch) -> None:
    park, prepared = paper
    w = Weights.case("a")
    requests, avail = random_steps(park, 6, seed=8)
    real = batch_ipm.solve_batch_ipm

    def flag_block_2(problem, options):
        res = real(problem, options)
        need = res.restoration_needed.copy()
        need[2] = True
        return dataclasses.replace(res, restoration_needed=need)

    monkeypatch.setattr(batch_ipm, "solve_batch_ipm", flag_block_2)
    out = solve_dispatch_batch(prepared, w, requests, avail)
    assert out[2].history  # the serial method's outcome, with its iteration table
    assert not out[1].history


def test_options_the_batch_cannot_honour_are_refused(paper) -> None:
    park, prepared = paper
    requests, avail = random_steps(park, 2, seed=9)
    ws = WarmStart(x=np.zeros(prepared.layout.n))
    with pytest.raises(InputError):
        solve_dispatch_batch(
            prepared, Weights.case("b"), requests, avail, SolveOptions(warm_start=ws)
        )
    with pytest.raises(InputError):
        solve_dispatch_batch(
            prepared, Weights.case("b"), requests, avail, SolveOptions(time_limit_s=1.0)
        )


@pytest.mark.parametrize(
    ("name", "k", "spread"),
    [("paper", 5, 0.2), ("paper", 300, 0.2), ("gen", 144, 0.2), ("gen", 144, 30.0)],
)
def test_shared_phasors_give_the_terms_bit_for_bit(name: str, k: int, spread: float) -> None:
    """The power and loss forms' terms with the phasors computed once per bus pair (cos + j
    sin, a backward term's sine negated) are those of two batch_forms.terms calls (np.exp) to
    the bit: zero angle differences of either sign included, and angles of many turns
    (``spread`` [rad]: cos and sin reduced by 2 pi)."""
    from windcli.network import batch_forms as bf

    park = (
        load_park(None)
        if name == "paper"
        else park_from_dict(generate_park_doc(4, 10, preset="paper"))
    )
    pp = PreparedPark(park)
    pairs = bf.shared_pairs(pp.sbus, pp.loss)
    assert pairs is not None
    rng = np.random.default_rng(4)
    nb = pp.net.n_bus
    vm = 1.0 + 0.05 * rng.standard_normal((k, nb))
    va = spread * rng.standard_normal((k, nb))
    va[0] = 0.0
    va[1, : nb // 2] = -0.0
    va[2, ::2] = va[2, 1::2][: va[2, ::2].size]  # pairs of buses at the same angle
    ts, tl = bf.terms_shared(pp.sbus, pp.loss, pairs, vm, va)

    def bits(a):
        return np.ascontiguousarray(a).view(np.int64)

    np.testing.assert_array_equal(bits(ts), bits(bf.terms(pp.sbus, vm, va)))
    np.testing.assert_array_equal(bits(tl), bits(bf.terms(pp.loss, vm, va)))


def test_shared_pairs_finds_every_twin_or_none() -> None:
    """shared_pairs maps each term of the other form to a term of the first with the same buses
    (any of equal ones: their phasors are the same bits), and says None if one has no twin."""
    from windcli.network import batch_forms as bf
    from windcli.network.forms import VoltageForm

    y = np.ones(4, dtype=complex)
    form = VoltageForm(np.arange(4), np.array([0, 0, 1, 2]), np.array([0, 1, 0, 2]), y, 4, 3)
    other = VoltageForm(np.zeros(3, int), np.array([1, 0, 2]), np.array([0, 0, 2]), y[:3], 1, 3)
    pairs = bf.shared_pairs(form, other)
    assert pairs is not None
    np.testing.assert_array_equal(form.a[pairs], other.a)
    np.testing.assert_array_equal(form.b[pairs], other.b)
    missing = VoltageForm(np.zeros(1, int), np.array([2]), np.array([1]), y[:1], 1, 3)
    assert bf.shared_pairs(form, missing) is None

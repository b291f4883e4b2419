"""The optimum polished (windcli/optimize/ipm/polish.py): one Newton step with the active bounds
held
after an optimal stop. It must reach the optimum to round-off from a point the stopping test
accepted, leave the method's iterations alone, refuse a step that a wrong active set makes (out
of bounds, a multiplier of the wrong sign), and give the same point on every linear-algebra path.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from nlp_cases import DenseNLP, circle

from windcli.optimize.ipm import polish
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.polish import (
    Derivatives,
    LinearSolve,
    Polished,
    batch_ldl_solve,
    dense_solve,
    polish_points,
    sparse_solve,
)
from windcli.optimize.ipm.serial import solve_ipm


def bounded_circle() -> DenseNLP:
    """nlp_cases.circle (min x1 + x2 s.t. x1^2 + x2^2 = 2) with x1 >= -0.5:
    x* = (-0.5, -sqrt(1.75)), the bound active (z = 1 - 1/(2 sqrt(1.75)) > 0)."""
    return dataclasses.replace(circle(), x_lower=np.array([-0.5, -np.inf]))


X_STAR = np.array([-0.5, -np.sqrt(1.75)])
#: the optimum with the bound relaxed by bound_relax (1e-12 x max(1, |bound|)), where the method
#: measures its slacks and the polish holds the active bounds
X_RELAXED = np.array([-0.5 - 1e-12, -np.sqrt(2.0 - (0.5 + 1e-12) ** 2)])


def test_a_loose_stop_is_polished_to_the_optimum() -> None:
    problem = bounded_circle()
    loose = solve_ipm(problem, IPMOptions(tol=1e-5, polish=False))
    polished = solve_ipm(problem, IPMOptions(tol=1e-5))
    assert loose.status.value == polished.status.value == "optimal"
    # the stopping test at 1e-5 leaves the point about that far from x* (measured 1e-6 .. 1e-5)
    assert np.max(np.abs(loose.x - X_STAR)) > 1e-9
    # one Newton step from there: quadratic convergence, an error e of ~1e-6 leaves ~e^2
    # (measured 1.7e-13), to the optimum at the relaxed bound, 1e-12 from x*
    np.testing.assert_allclose(polished.x, X_RELAXED, rtol=0, atol=1e-12)
    assert polished.stats["polished"] == 1.0
    z = 1.0 - 1.0 / (2.0 * np.sqrt(1.75))
    # read from stationarity; 1e-11: the relaxed bound moves them by ~1e-12
    assert polished.z_lower[0] == pytest.approx(z, rel=1e-11)
    assert polished.lam_eq[0] == pytest.approx(1.0 / (2.0 * np.sqrt(1.75)), rel=1e-11)
    # the step is not an iteration: the method's count and history are unchanged
    assert polished.iterations == loose.iterations
    assert polished.history == loose.history


def test_polish_off_is_the_method_alone() -> None:
    problem = bounded_circle()
    res = solve_ipm(problem, IPMOptions(polish=False))
    assert "polished" not in res.stats


# ---- polish_points on a small QP whose active set we choose


def _qp_evaluate(x: np.ndarray, lam: np.ndarray | None, sel: np.ndarray) -> Derivatives:
    """min 0.5 (x1 - 2)^2 + 0.5 (x2 - 0.5)^2 s.t. x1 + x2 = 1.2, 0 <= x <= 1, one block per row:
    x* = (1, 0.2), the upper bound of x1 active, lam* = 0.3, z_u* = 0.7."""
    k = x.shape[0]
    f = 0.5 * (x[:, 0] - 2) ** 2 + 0.5 * (x[:, 1] - 0.5) ** 2
    g = np.stack([x[:, 0] - 2, x[:, 1] - 0.5], axis=1)
    c = (x[:, 0] + x[:, 1] - 1.2)[:, None]
    jac = (np.array([0, 0]), np.array([0, 1]), np.ones((k, 2)))
    hess = None if lam is None else (np.array([0, 1]), np.array([0, 1]), np.ones((k, 2)))
    return Derivatives(f=f, g=g, c=c, jac=jac, hess=hess)


def _polish_qp(
    x: list[float], zl: list[float], zu: list[float], solve: LinearSolve = dense_solve
) -> Polished:
    relax = 1e-12
    return polish_points(
        np.array([x]),
        np.array([[0.25]]),
        np.array([zl]),
        np.array([zu]),
        np.array([[-relax, -relax]]),
        np.array([[1 + relax, 1 + relax]]),
        np.zeros((1, 2), dtype=bool),
        np.ones(1),
        np.ones((1, 1)),
        _qp_evaluate,
        solve,
    )


def test_the_right_active_set_is_accepted_at_the_optimum() -> None:
    # near x*, the bound's multiplier (0.7) far above its slack (1e-3)
    pol = _polish_qp([0.999, 0.2005], [1e-9, 1e-9], [0.7, 1e-9])
    assert pol.accepted[0]
    np.testing.assert_allclose(pol.x[0], [1 + 1e-12, 0.2 - 1e-12], rtol=0, atol=1e-15)
    # at the relaxed bound x1 = 1 + 1e-12: lam = 0.3 + 1e-12, z_u = 0.7 - 2e-12
    assert pol.lam_eq[0, 0] == pytest.approx(0.3 + 1e-12, abs=1e-15)
    assert pol.z_upper[0, 0] == pytest.approx(0.7 - 2e-12, abs=1e-15)
    assert pol.error_after[0] < 1e-15 < pol.error_before[0]


def test_a_step_out_of_the_bounds_is_refused_then_corrected(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # x2 claimed at its lower bound: with x2 = 0, x1 = 1.2 leaves [0, 1]
    claim = ([0.99, 0.01], [1e-9, 1.0], [1e-9, 1e-9])
    monkeypatch.setattr(polish, "CORRECTIONS", 0)
    assert not _polish_qp(*claim).accepted[0]
    monkeypatch.undo()
    # x1's upper bound joins, x2's lower bound (its multiplier then of the wrong sign) leaves:
    # the right set and the optimum
    pol = _polish_qp(*claim)
    assert pol.accepted[0]
    np.testing.assert_allclose(pol.x[0], [1 + 1e-12, 0.2 - 1e-12], rtol=0, atol=1e-15)


def test_a_multiplier_of_the_wrong_sign_is_refused_then_corrected(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # x2 claimed at its upper bound: x1 = 0.2 is inside, but z_u of x2 = -(x2 - 0.5 + lam) < 0
    claim = ([0.25, 0.99], [1e-9, 1e-9], [1e-9, 1.0])
    monkeypatch.setattr(polish, "CORRECTIONS", 0)
    pol = _polish_qp(*claim)
    assert not pol.accepted[0] and pol.z_upper[0, 1] < 0
    monkeypatch.undo()
    # x2's bound leaves the set; then x1 = 1.35 and x2 = -0.15 leave [0, 1], and only the more
    # violated bound joins (both would make x1 + x2 = 1.2 impossible): the optimum
    pol = _polish_qp(*claim)
    assert pol.accepted[0]
    np.testing.assert_allclose(pol.x[0], [1 + 1e-12, 0.2 - 1e-12], rtol=0, atol=1e-15)


@pytest.mark.parametrize("path", ["sparse", "batch_ldl"])
def test_every_linear_algebra_path_gives_the_same_point(path: str) -> None:
    solve = (
        sparse_solve(1e-9)
        if path == "sparse"
        else batch_ldl_solve(
            2, 1, (np.array([0, 1]), np.array([0, 1])), (np.array([0, 0]), np.array([0, 1])), 1e-9
        )
    )
    dense = _polish_qp([0.999, 0.2005], [1e-9, 1e-9], [0.7, 1e-9])
    other = _polish_qp([0.999, 0.2005], [1e-9, 1e-9], [0.7, 1e-9], solve)
    assert other.accepted[0]
    # the sparse paths' FREE_DIAGONAL (1e-10) is refined away on the exact matrix (REFINE_EXACT):
    # round-off of the refinement remains
    np.testing.assert_allclose(other.x, dense.x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(other.lam_eq, dense.lam_eq, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["paper_b", "generated_3x4", "meshed_2x5"])
def test_the_dispatch_optimum_is_polished_without_changing_the_iterations(name: str) -> None:
    from ipm_histories import CASES

    problem = CASES[name]()
    plain = solve_ipm(problem, IPMOptions(polish=False))
    polished = solve_ipm(problem, IPMOptions())
    assert polished.stats["polished"] == 1.0
    assert polished.history == plain.history and polished.iterations == plain.iterations
    # the same optimum: eq. (1) to 1e-10 relative (the stop at tol 1e-10 is that close:
    # measured 1.9e-11 .. 3.2e-11; the polish moves x by 1.7e-9 .. 2.7e-9 pu here)
    assert polished.objective == pytest.approx(plain.objective, rel=1e-10)
    np.testing.assert_allclose(polished.x, plain.x, rtol=0, atol=1e-7)
    # at round-off: measured 6e-17 .. 9e-17 (stationarity), 6e-16 .. 1.7e-15 (feasibility)
    assert polished.residuals.stationarity <= 1e-15
    assert polished.residuals.feasibility <= 1e-14
    assert polished.residuals.complementarity == 0.0  # held bounds: slack 0; free ones: z 0


def test_the_dispatch_polishes_above_its_size_threshold() -> None:
    """windcli's IPM back-end polishes dispatch problems above POLISH_FROM_ROWS rows (the whole
    problem's n + m, so that the batch and the single dispatch decide alike), unless the caller
    gives IPMOptions of its own."""
    from windcli.dispatch.solvers import SolveOptions, get_solver
    from windcli.dispatch.solvers.ipm import POLISH_FROM_ROWS

    ipm = get_solver("ipm")
    assert not ipm.ipm_options(SolveOptions(), POLISH_FROM_ROWS).polish  # type: ignore[attr-defined]
    assert ipm.ipm_options(SolveOptions(), POLISH_FROM_ROWS + 1).polish  # type: ignore[attr-defined]
    own = SolveOptions(extras={"ipm_options": IPMOptions(polish=True)})
    assert ipm.ipm_options(own, 10).polish  # type: ignore[attr-defined]
    # the paper park (39 + 29 rows) is not polished: its stop at tol is exact enough
    from windcli import api

    res = api.dispatch(case="b").result
    assert res.success and res.residuals is not None
    assert res.residuals.complementarity > 0.0  # a polished point has exactly 0

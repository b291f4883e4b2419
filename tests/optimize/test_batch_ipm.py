"""The batched interior point method (windcli/optimize/ipm/batched.py) on a small generic NLP.

Each block is

    min (x0 - a)^2 + (x1 - b)^2 + 0.1 x2^2   s.t.   x0^2 + x1^2 - r = 0,   x2 - x0 x1 = 0,
    bounds  0.1 <= x0 <= 3,  -3 <= x1 <= hi1,  x2 free

(the projection of (a, b) onto a circle, nonconvex), with per-block a, b, r, hi1 and, in some
blocks, x1 fixed (lower = upper bound). Every block is compared with the serial method
(windcli/optimize/ipm/serial.py, fixed variables taken out by windcli/optimize/fixed.py) on the same
problem: both stop at tol = 1e-10 relative, so their points agree to well below 1e-7 (measured
~1e-12; the directions differ only by round-off).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nlp_cases import DenseNLP

from windcli.core.status import SolverStatus
from windcli.optimize.fixed import solve_without_fixed
from windcli.optimize.ipm.batched import solve_batch_ipm
from windcli.optimize.ipm.interface import IPMOptions, WarmStart
from windcli.optimize.ipm.linalg import BatchLDL, BlockKKT, NullSpaceKKT
from windcli.optimize.ipm.serial import solve_ipm

N, M = 3, 2
J_ROWS = np.array([0, 0, 1, 1, 1])
J_COLS = np.array([0, 1, 0, 1, 2])
H_ROWS = np.array([0, 1, 0, 1, 2])
H_COLS = np.array([0, 1, 1, 0, 2])


class CircleBatch:
    """B blocks of the module docstring's problem (BatchNonlinearProgram)."""

    def __init__(
        self,
        a: np.ndarray,
        b: np.ndarray,
        r: np.ndarray,
        hi1: np.ndarray,
        fix1: np.ndarray | None = None,
        basis: bool = False,
    ) -> None:
        self.a, self.b, self.r = a, b, r
        k = a.size
        self.lo = np.tile([0.1, -3.0, -np.inf], (k, 1))
        self.hi = np.column_stack([np.full(k, 3.0), hi1, np.full(k, np.inf)])
        if fix1 is not None:
            fixed = np.isfinite(fix1)
            self.lo[fixed, 1] = self.hi[fixed, 1] = fix1[fixed]
        self._basis = basis

    def __getattr__(self, name: str) -> object:
        if name == "basis_columns" and self.__dict__.get("_basis"):
            return np.array([0, 2])  # J_B = [[2 x0, 0], [-x1, 1]]: nonsingular for x0 > 0
        raise AttributeError(name)

    n, m = N, M

    @property
    def batch_size(self) -> int:
        return int(self.a.size)

    @property
    def x_lower(self) -> np.ndarray:
        return self.lo

    @property
    def x_upper(self) -> np.ndarray:
        return self.hi

    jacobian_pattern = (J_ROWS, J_COLS)
    hessian_pattern = (H_ROWS, H_COLS)

    def initial_point(self) -> np.ndarray:
        return np.tile([1.0, 0.5, 0.5], (self.batch_size, 1))

    def objective(self, x: np.ndarray, blocks: np.ndarray) -> np.ndarray:
        return (
            (x[:, 0] - self.a[blocks]) ** 2 + (x[:, 1] - self.b[blocks]) ** 2 + 0.1 * x[:, 2] ** 2
        )

    def gradient(self, x: np.ndarray, blocks: np.ndarray) -> np.ndarray:
        return np.column_stack(
            [2 * (x[:, 0] - self.a[blocks]), 2 * (x[:, 1] - self.b[blocks]), 0.2 * x[:, 2]]
        )

    def eq_constraints(self, x: np.ndarray, blocks: np.ndarray) -> np.ndarray:
        return np.column_stack(
            [x[:, 0] ** 2 + x[:, 1] ** 2 - self.r[blocks], x[:, 2] - x[:, 0] * x[:, 1]]
        )

    def eq_jacobian(self, x: np.ndarray, blocks: np.ndarray) -> np.ndarray:
        one = np.ones(x.shape[0])
        return np.column_stack([2 * x[:, 0], 2 * x[:, 1], -x[:, 1], -x[:, 0], one])

    def lagrangian_hessian(
        self, x: np.ndarray, blocks: np.ndarray, obj_factor: np.ndarray, lam: np.ndarray
    ) -> np.ndarray:
        return np.column_stack(
            [
                2 * obj_factor + 2 * lam[:, 0],
                2 * obj_factor + 2 * lam[:, 0],
                -lam[:, 1],
                -lam[:, 1],
                0.2 * obj_factor,
            ]
        )

    def serial(self, k: int) -> DenseNLP:
        """Block k as a serial NonlinearProgram."""
        a, b, r = self.a[k], self.b[k], self.r[k]
        return DenseNLP(
            n=3,
            f=lambda x: (x[0] - a) ** 2 + (x[1] - b) ** 2 + 0.1 * x[2] ** 2,
            g=lambda x: np.array([2 * (x[0] - a), 2 * (x[1] - b), 0.2 * x[2]]),
            hf=lambda x: np.diag([2.0, 2.0, 0.2]),
            x0=np.array([1.0, 0.5, 0.5]),
            x_lower=self.lo[k].copy(),
            x_upper=self.hi[k].copy(),
            c=lambda x: np.array([x[0] ** 2 + x[1] ** 2 - r, x[2] - x[0] * x[1]]),
            jc=lambda x: np.array([[2 * x[0], 2 * x[1], 0.0], [-x[1], -x[0], 1.0]]),
            hc=[
                lambda x: np.diag([2.0, 2.0, 0.0]),
                lambda x: np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
            ],
        )


def random_batch(seed: int, k: int, basis: bool = False, fixed: bool = True) -> CircleBatch:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-2.0, 3.0, k)
    b = rng.uniform(-2.0, 3.0, k)
    r = rng.uniform(0.5, 4.0, k)
    hi1 = rng.uniform(0.2, 3.0, k)
    fix1 = np.where(rng.random(k) < 0.3, rng.uniform(-0.5, 0.5, k), np.nan) if fixed else None
    return CircleBatch(a, b, r, hi1, fix1, basis)


def serial_solve(problem: CircleBatch, k: int, opt: IPMOptions):
    return solve_without_fixed(solve_ipm, problem.serial(k), opt)


@pytest.mark.parametrize("basis", [False, True], ids=["block-sparse", "null-space"])
def test_every_block_equals_the_serial_method(basis: bool) -> None:
    problem = random_batch(1, 40, basis=basis)
    opt = IPMOptions()
    res = solve_batch_ipm(problem, opt)
    compared = 0
    for k in range(problem.batch_size):
        ser = serial_solve(problem, k, opt)
        if res.restoration_needed[k]:
            # handed back where the serial method starts its restoration phase (not batched)
            assert ser.restoration_iterations > 0
            continue
        compared += 1
        assert res.status[k] is ser.status
        if ser.status is SolverStatus.OPTIMAL:
            # both stop at tol 1e-10 (relative, scaled) on O(1) variables: points within 1e-7
            np.testing.assert_allclose(res.x[k], ser.x, atol=1e-7)
            np.testing.assert_allclose(res.lam_eq[k], ser.lam_eq, atol=1e-6)
            np.testing.assert_allclose(res.z_lower[k], ser.z_lower, atol=1e-6)
            np.testing.assert_allclose(res.z_upper[k], ser.z_upper, atol=1e-6)
            assert res.objective[k] == pytest.approx(ser.objective, rel=1e-7, abs=1e-12)
            assert abs(int(res.iterations[k]) - ser.iterations) <= 2
            assert res.feasibility[k] <= opt.tol and res.stationarity[k] <= opt.tol
    assert compared >= 30


def test_fixed_variables_keep_their_value() -> None:
    problem = random_batch(2, 30)
    res = solve_batch_ipm(problem, IPMOptions())
    fixed = problem.lo[:, 1] == problem.hi[:, 1]
    assert fixed.any() and (~fixed).any()
    np.testing.assert_array_equal(res.x[fixed, 1], problem.lo[fixed, 1])
    # exactly one of the two bound multipliers of a fixed variable is non-zero (sign split)
    assert np.all((res.z_lower[fixed, 1] == 0.0) | (res.z_upper[fixed, 1] == 0.0))


def test_max_iter_per_block_and_a_batch_of_one() -> None:
    problem = random_batch(3, 12, fixed=False)
    res = solve_batch_ipm(problem, IPMOptions(max_iter=3))
    assert all(s is SolverStatus.ITERATION_LIMIT for s in res.status)
    np.testing.assert_array_equal(res.iterations, 3)
    full = solve_batch_ipm(problem, IPMOptions())
    for k in (0, 5):
        one = CircleBatch(
            problem.a[k : k + 1],
            problem.b[k : k + 1],
            problem.r[k : k + 1],
            problem.hi[k : k + 1, 1],
        )
        single = solve_batch_ipm(one, IPMOptions())
        # the blocks of a batch do not see each other: the same run, to round-off
        np.testing.assert_allclose(single.x[0], full.x[k], rtol=0.0, atol=1e-12)
        assert single.iterations[0] == full.iterations[k]


def test_an_infeasible_block_does_not_disturb_the_others() -> None:
    problem = random_batch(4, 10, fixed=False)
    alone = solve_batch_ipm(problem, IPMOptions())
    bad_r = problem.r.copy()
    bad_r[4] = -1.0  # x0^2 + x1^2 = -1: no solution
    bad = CircleBatch(problem.a, problem.b, bad_r, problem.hi[:, 1])
    res = solve_batch_ipm(bad, IPMOptions())
    assert res.status[4] is not SolverStatus.OPTIMAL
    assert res.restoration_needed[4] or res.status[4] is SolverStatus.LOCALLY_INFEASIBLE
    others = np.arange(10) != 4
    np.testing.assert_allclose(res.x[others], alone.x[others], rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(res.iterations[others], alone.iterations[others])
    # without the restoration phase the block ends with a failure status of its own
    res2 = solve_batch_ipm(bad, IPMOptions(restoration=False))
    assert res2.status[4] in (SolverStatus.LOCALLY_INFEASIBLE, SolverStatus.NUMERICAL_FAILURE)
    assert not res2.restoration_needed.any()


@settings(max_examples=15, deadline=None)
@given(st.permutations(list(range(8))), st.booleans())
def test_permuting_the_blocks_permutes_the_results(perm: list[int], basis: bool) -> None:
    problem = random_batch(5, 8, basis=basis)
    res = solve_batch_ipm(problem, IPMOptions())
    p = np.array(perm)
    fix = np.where(problem.lo[:, 1] == problem.hi[:, 1], problem.lo[:, 1], np.nan)
    shuffled = CircleBatch(
        problem.a[p], problem.b[p], problem.r[p], problem.hi[p, 1], fix[p], basis
    )
    res_p = solve_batch_ipm(shuffled, IPMOptions())
    # blocks do not see each other: the same runs, to round-off (batched BLAS kernels may sum
    # in another order for another stack)
    np.testing.assert_allclose(res_p.x, res.x[p], rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(res_p.iterations, res.iterations[p])
    assert [res.status[i] for i in p] == list(res_p.status)


def kkt_matrix(w: np.ndarray, j: np.ndarray, diag: np.ndarray) -> np.ndarray:
    return np.block([[w + np.diag(diag), j.T], [j, np.zeros((j.shape[0], j.shape[0]))]])


def test_both_linear_algebra_paths_solve_and_count_inertia() -> None:
    """On random KKT systems of the CircleBatch pattern: both paths solve K x = r as a dense
    solve does (1e-9 relative: refinement on the -1e-9 regularised factor, and the exact
    null-space solve), and both say 'right inertia' exactly when K has 3 positive and 2
    negative eigenvalues (the random cases stay away from singular ones: |eigenvalues| >= 1e-3)."""
    rng = np.random.default_rng(7)
    k = 60
    w = rng.normal(0.0, 1.0, (k, H_ROWS.size))
    w[:, 3] = w[:, 2]  # symmetric off-diagonal pair
    jd = rng.normal(0.0, 1.0, (k, J_ROWS.size))
    jd[:, 0] = np.abs(jd[:, 0]) + 0.5  # J_B = [[J00, 0], [J10, 1]] nonsingular
    jd[:, 4] = 1.0
    sig = rng.uniform(0.0, 2.0, (k, N))
    free = np.ones((k, N), dtype=bool)
    rhs = rng.normal(0.0, 1.0, (k, N + M))
    pos = np.arange(k)
    sparse = BlockKKT(N, M, (H_ROWS, H_COLS), (J_ROWS, J_COLS), 1e-9, 3)
    dense = NullSpaceKKT(N, M, (H_ROWS, H_COLS), (J_ROWS, J_COLS), np.array([0, 2]))
    dw = np.zeros(k)
    results = []
    ldl = BatchLDL(N, M, (H_ROWS, H_COLS), (J_ROWS, J_COLS), 1e-9, 3)
    for lin in (sparse, ldl, dense):
        lin.begin(w, sig, jd, free)
        _, right = lin.factorise_with(dw, pos)
        results.append((right, lin.solve(rhs, pos)))
    for b in range(k):
        wm = np.zeros((N, N))
        np.add.at(wm, (H_ROWS, H_COLS), w[b])
        jm = np.zeros((M, N))
        np.add.at(jm, (J_ROWS, J_COLS), jd[b])
        kk = kkt_matrix(wm, jm, sig[b])
        ev = np.linalg.eigvalsh(kk)
        if np.min(np.abs(ev)) < 1e-3:
            continue
        expect = int(np.sum(ev > 0)) == N
        x_ref = np.linalg.solve(kk, rhs[b])
        for right, sol in results:
            assert bool(right[b]) is expect
            if expect:
                np.testing.assert_allclose(
                    sol[b], x_ref, rtol=1e-9, atol=1e-9 * np.abs(x_ref).max()
                )


def test_the_null_space_path_sums_repeated_jacobian_entries_and_drops_non_finite_blocks() -> None:
    """J's entries go straight into J_B and J_N (NullSpaceKKT.begin): a pattern that gives an
    entry in two parts, in the basis (0, 0) and outside it (1, 1), solves as the pattern with
    their sums does, bit for bit (the parts are summed in their order either way); a block with
    a non-finite entry fails its inertia test alone, the others' solutions unchanged."""
    rng = np.random.default_rng(11)
    k = 20
    w = rng.normal(0.0, 1.0, (k, H_ROWS.size))
    w[:, 3] = w[:, 2]
    jd = rng.normal(0.0, 1.0, (k, J_ROWS.size))
    jd[:, 0] = np.abs(jd[:, 0]) + 0.5
    jd[:, 4] = 1.0
    sig = rng.uniform(0.5, 2.0, (k, N))
    free = np.ones((k, N), dtype=bool)
    rhs = rng.normal(0.0, 1.0, (k, N + M))
    pos, basis = np.arange(k), np.array([0, 2])
    part = rng.uniform(0.2, 0.8, (k, 2))
    first = jd.copy()  # entries 0 = (0, 0) and 3 = (1, 1) in two parts, the second at the end
    first[:, [0, 3]] *= part
    extra = jd[:, [0, 3]] * (1.0 - part)
    split = np.column_stack([first, extra])
    merged = first.copy()
    merged[:, [0, 3]] += extra
    rows2, cols2 = np.r_[J_ROWS, 0, 1], np.r_[J_COLS, 0, 1]
    a = NullSpaceKKT(N, M, (H_ROWS, H_COLS), (rows2, cols2), basis)
    b = NullSpaceKKT(N, M, (H_ROWS, H_COLS), (J_ROWS, J_COLS), basis)
    out = []
    for lin, vals in ((a, split), (b, merged)):
        lin.begin(w, sig, vals, free)
        _, right = lin.factorise_with(np.zeros(k), pos)
        out.append((right, lin.solve(rhs, pos)))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    bad = 4
    merged[bad, 1] = np.nan
    b.begin(w, sig, merged, free)
    ok, right = b.factorise_with(np.zeros(k), pos)
    assert not ok[bad] and not right[bad]
    others = np.flatnonzero(out[1][0] & (pos != bad))
    assert others.size > 0 and right[others].all()
    np.testing.assert_array_equal(b.solve(rhs, pos)[others], out[1][1][others])


def test_a_block_whose_reduced_hessian_will_not_invert_fails_alone(monkeypatch) -> None:
    """A block that passes the null-space path's eigenvalue test but whose R does not invert
    (positive to round-off only) fails its inertia test alone: the others keep their factor.
    Before, the LinAlgError of the stacked inverse ended the whole batch (a simulated hour of
    the paper park: one such block out of 3599 sent every dispatch to the serial path)."""
    rng = np.random.default_rng(3)
    k = 8
    w = rng.normal(0.0, 1.0, (k, H_ROWS.size))
    w[:, 3] = w[:, 2]
    w[:, [0, 1, 4]] = np.abs(w[:, [0, 1, 4]]) + 5.0  # a positive reduced Hessian everywhere
    jd = rng.normal(0.0, 1.0, (k, J_ROWS.size))
    jd[:, 0] = np.abs(jd[:, 0]) + 0.5
    jd[:, 4] = 1.0
    sig = rng.uniform(0.5, 2.0, (k, N))
    free = np.ones((k, N), dtype=bool)
    pos = np.arange(k)
    dense = NullSpaceKKT(N, M, (H_ROWS, H_COLS), (J_ROWS, J_COLS), np.array([0, 2]))
    dense.begin(w, sig, jd, free)
    _, right_ref = dense.factorise_with(np.zeros(k), pos)
    assert right_ref.all()
    bad = 5
    marker = dense._r0[bad].copy()
    inv = np.linalg.inv

    def flaky(a: np.ndarray) -> np.ndarray:  # numpy's inverse, singular at block `bad`
        stack = a.reshape(-1, *a.shape[-2:])
        if any(np.array_equal(b, marker) for b in stack):
            raise np.linalg.LinAlgError("Singular matrix")
        return inv(a)

    monkeypatch.setattr(np.linalg, "inv", flaky)
    dense.begin(w, sig, jd, free)
    ok, right = dense.factorise_with(np.zeros(k), pos)
    assert ok.all()
    assert right.tolist() == [j != bad for j in range(k)]


def test_a_warm_start_is_the_serial_interior_point_warm_start() -> None:
    # the warm points: the optima of neighbouring problems (a, b moved by 0.05)
    problem = random_batch(6, 30)
    near = CircleBatch(
        problem.a + 0.05,
        problem.b - 0.05,
        problem.r,
        problem.hi[:, 1],
        np.where(problem.lo[:, 1] == problem.hi[:, 1], problem.lo[:, 1], np.nan),
    )
    opt = IPMOptions(warm_active_set=False)  # the serial method's interior point warm start
    prev = solve_batch_ipm(near, opt)
    warm = WarmStart(x=prev.x, lam_eq=prev.lam_eq, z_lower=prev.z_lower, z_upper=prev.z_upper)
    res = solve_batch_ipm(problem, opt, warm)
    cold = solve_batch_ipm(problem, opt)
    compared = 0
    for k in range(problem.batch_size):
        if prev.status[k] is not SolverStatus.OPTIMAL or res.restoration_needed[k]:
            continue
        ws = WarmStart(
            x=prev.x[k], lam_eq=prev.lam_eq[k], z_lower=prev.z_lower[k], z_upper=prev.z_upper[k]
        )
        ser = solve_without_fixed(solve_ipm, problem.serial(k), opt, warm_start=ws)
        if ser.warm_start != "used":  # the serial method restarted cold; the batch does not
            assert res.status[k] is not SolverStatus.OPTIMAL or ser.status is SolverStatus.OPTIMAL
            continue
        compared += 1
        assert res.status[k] is SolverStatus.OPTIMAL
        # the same start, rules and stopping test: measured, the same iterations and points
        # within 3.3e-16 on every compared block; the bounds leave the cold comparison's room
        # for round-off (points within 1e-7 at tol 1e-10 on O(1) variables, iterations +-2)
        np.testing.assert_allclose(res.x[k], ser.x, atol=1e-7)
        assert abs(int(res.iterations[k]) - ser.iterations) <= 2
        if cold.status[k] is SolverStatus.OPTIMAL:  # the same optimum as the cold start
            np.testing.assert_allclose(res.x[k], cold.x[k], atol=1e-7)
    assert compared >= 20


def test_a_warm_start_at_the_optimum_stops_at_once() -> None:
    problem = random_batch(7, 20)
    opt = IPMOptions()
    cold = solve_batch_ipm(problem, opt)
    ok = np.array([s is SolverStatus.OPTIMAL for s in cold.status])
    warm = WarmStart(x=cold.x, lam_eq=cold.lam_eq, z_lower=cold.z_lower, z_upper=cold.z_upper)
    res = solve_batch_ipm(problem, opt, warm)
    assert ok.sum() >= 15
    assert all(res.status[k] is SolverStatus.OPTIMAL for k in np.flatnonzero(ok))
    # centred at 1e-3 of a KKT error of ~1e-10: at most a Newton step or two from the stop
    assert int(np.max(res.iterations[ok])) <= 2 < int(np.min(cold.iterations[ok]))
    np.testing.assert_allclose(res.x[ok], cold.x[ok], atol=1e-8)


def test_the_nonconvex_rule_is_the_serial_one() -> None:
    problem = random_batch(8, 40)
    opt = IPMOptions(nonconvex_monotone=True)
    res = solve_batch_ipm(problem, opt)
    plain = solve_batch_ipm(problem, IPMOptions())
    compared = changed = 0
    for k in range(problem.batch_size):
        ser = serial_solve(problem, k, opt)
        if res.restoration_needed[k]:
            assert ser.restoration_iterations > 0
            continue
        compared += 1
        changed += int(res.iterations[k] != plain.iterations[k])
        assert res.status[k] is ser.status
        if ser.status is SolverStatus.OPTIMAL:
            # measured: the serial iterations on every block, points within 3.7e-15; the
            # bounds are the cold comparison's (tol 1e-10 on O(1) variables, round-off apart)
            np.testing.assert_allclose(res.x[k], ser.x, atol=1e-7)
            assert abs(int(res.iterations[k]) - ser.iterations) <= 2
    assert compared >= 30
    # the rule acts (the circle is nonconvex): measured, 12 of the 40 blocks' iteration counts
    assert changed >= 6

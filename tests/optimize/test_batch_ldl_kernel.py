"""BatchLDL's compiled kernel (windcli/optimize/ipm/_batch_ldl.c) against its numpy path.

The kernel is an optional extension: where it is built, a sweep must give the same rows as
where it is not, so every comparison here is exact (``np.array_equal``, and for floats the bits
themselves, zero's sign included): no tolerance. The kernel's comparisons are skipped where the
extension was not built (the install goes on without it, setup.py); the numpy path is run in
every case (the kernel monkeypatched away).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import subprocess
import sys
from collections.abc import Iterator

import numpy as np
import pytest
from batch_steps import random_steps

import windcli.optimize.ipm.linalg as linalg
from windcli import api
from windcli.dispatch.batch import BatchDispatchProblem
from windcli.dispatch.problem import PreparedPark, Weights
from windcli.dispatch.solvers import SolveOptions, get_solver
from windcli.network.generate import generate_park_doc
from windcli.network.park import load_park, park_from_dict
from windcli.optimize.ipm.batched import solve_batch_ipm
from windcli.optimize.ipm.linalg import BatchLDL, ldl_path
from windcli.resource.availability import turbine_power_curve_mw

KERNEL = linalg._kernel
needs_kernel = pytest.mark.skipif(KERNEL is None, reason="the optional extension is not built")
#: BatchLDL's three ways: the kernel's one-block plan over the blocks (plan_factorise_cols,
#: plan_solve_cols: what runs where the kernel is built), its general entry points (factorise,
#: refined_solve_cols, ...: linalg._PLAN_BLOCKS_MAX 0) and numpy (the kernel away)
PATHS = ("plan", "general", "numpy")


@contextlib.contextmanager
def ldl_path_as(path: str) -> Iterator[None]:
    """BatchLDL on ``path`` (one of PATHS) inside the block."""
    old = linalg._PLAN_BLOCKS_MAX
    linalg._kernel = None if path == "numpy" else KERNEL
    linalg._PLAN_BLOCKS_MAX = 0 if path == "general" else old
    try:
        yield
    finally:
        linalg._kernel, linalg._PLAN_BLOCKS_MAX = KERNEL, old


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal arrays, floats equal in every bit (so -0.0 differs from 0.0 and NaN equals NaN)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind == "f":
        return np.array_equal(np.ascontiguousarray(a).view(np.int64), b.view(np.int64))
    return np.array_equal(a, b)


@pytest.fixture(scope="module")
def gen40() -> PreparedPark:
    return PreparedPark(park_from_dict(generate_park_doc(4, 10, preset="paper")))


@pytest.fixture(scope="module")
def paper() -> PreparedPark:
    return PreparedPark(load_park(None))


def both_paths(prepared: PreparedPark, k: int, dense_threshold: int | None) -> list:
    requests, avail = random_steps(prepared.park, k, seed=5)
    opts = get_solver("ipm").ipm_options(SolveOptions())  # type: ignore[attr-defined]
    if dense_threshold is not None:
        opts = dataclasses.replace(opts, dense_threshold=dense_threshold)
    out = []
    for path in PATHS:
        with ldl_path_as(path):
            bp = BatchDispatchProblem.from_steps(prepared, Weights.case("b"), requests, avail)
            out.append(solve_batch_ipm(bp, opts))
    return out


@needs_kernel
@pytest.mark.parametrize(
    ("park", "dense_threshold"),
    # the paper park's blocks (68 rows) take the null-space path by default: BatchLDL forced
    [("gen40", None), ("paper", 0)],
)
def test_batched_ipm_is_the_numpy_paths_bit_for_bit(park: str, dense_threshold, request) -> None:
    """Every result of a batch (points, multipliers, residuals, iterations, statuses) from
    the kernel and from numpy: the same bits (no tolerance: sweep rows must not depend on
    whether the extension was built)."""
    prepared = request.getfixturevalue(park)
    *kernel_paths, ref = both_paths(prepared, 24, dense_threshold)
    for c in kernel_paths:
        assert c.factorisations == ref.factorisations > 0
        for f in dataclasses.fields(c):
            if f.name == "solve_time_s":
                continue
            a, b = getattr(c, f.name), getattr(ref, f.name)
            if isinstance(a, np.ndarray):
                assert same_bits(a, b), f.name
            else:
                assert a == b, f.name


def series(park, n: int) -> dict[str, np.ndarray]:
    """n steps of winds around 9.5 m/s, requests at 90 % of the available power (every fifth
    at 110 %), Q at 0.2 P."""
    rng = np.random.default_rng(2)
    wind = np.round(np.clip(9.5 + rng.normal(0.0, 1.0, (n, park.n_turbine)), 3.5, 24.0), 3)
    po = np.array([turbine_power_curve_mw(park, w)[0].sum() for w in wind])
    p = np.round(np.where(np.arange(n) % 5 == 4, 1.1, 0.9) * po, 4)
    cols = {"time": 600.0 * np.arange(n), "p_request_mw": p, "q_request_mvar": np.round(0.2 * p, 4)}
    for i, name in enumerate(park.turbine_names):
        cols[f"wind_ms:{name}"] = wind[:, i]
    return cols


@needs_kernel
def test_sweep_rows_do_not_depend_on_the_kernel(gen40: PreparedPark) -> None:
    """A 40-turbine sweep (BatchLDL's blocks) with and without the kernel: the same rows,
    every column, bit for bit."""
    park = gen40.park
    data = series(park, 30)
    frames = []
    for path in PATHS:
        with ldl_path_as(path):
            frames.append(api.sweep(data, park, case="b", tol=1e-10).to_frame())
    *kernel_paths, ref = frames
    for c in kernel_paths:
        assert list(c.columns) == list(ref.columns)
        for col in c.columns:
            assert same_bits(c[col].to_numpy(), ref[col].to_numpy()), col


def test_fallback_without_the_kernel_solves(monkeypatch) -> None:
    """With the kernel away, BatchLDL runs numpy and says so; its solves are K^-1 b (1e-9
    relative: refinement on the -1e-9 regularised factor, as in test_batch_ipm)."""
    monkeypatch.setattr(linalg, "_kernel", None)
    assert ldl_path() == "numpy"
    _, x, ref, path = random_kkt_solve()
    assert path == "numpy"
    np.testing.assert_allclose(x, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


@needs_kernel
def test_kernel_solves_and_matches_the_fallback() -> None:
    assert ldl_path() == "c"
    right_c, x_c, ref, path = random_kkt_solve()
    assert path == "c"
    with ldl_path_as("general"):
        right_g, x_g, _, _ = random_kkt_solve()
    with ldl_path_as("numpy"):
        right_n, x_n, _, _ = random_kkt_solve()
    np.testing.assert_allclose(x_c, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert same_bits(right_c, right_n) and same_bits(right_g, right_n)
    assert same_bits(x_c, x_n) and same_bits(x_g, x_n)


def random_kkt_solve():
    """A random KKT system of a banded pattern (n 30, m 12), 20 blocks, solved by BatchLDL,
    some blocks refactorised alone; with a dense solve of each block for reference."""
    rng = np.random.default_rng(3)
    n, m, k = 30, 12, 20
    wr, wc = np.nonzero(np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= 2)
    jr = np.repeat(np.arange(m), 4)
    jc = (np.arange(m)[:, None] * 2 + np.arange(4)[None, :]).ravel() % n
    w = rng.normal(0.0, 0.3, (k, wr.size))
    w = 0.5 * (w + w[:, np.lexsort((wr, wc))])  # W symmetric
    jd = rng.normal(0.0, 1.0, (k, jr.size))
    sig = rng.uniform(1.0, 3.0, (k, n))
    free = np.ones((k, n), dtype=bool)
    ldl = BatchLDL(n, m, (wr, wc), (jr, jc), 1e-9, 3)
    ldl.begin(w, sig, jd, free)
    right, _ = ldl.factorise_with(np.zeros(k), np.arange(k))
    sub = np.array([3, 7, 11])
    ldl.factorise_with(np.full(sub.size, 0.5), sub)
    rhs = rng.normal(0.0, 1.0, (k, n + m))
    x = ldl.solve(rhs, np.arange(k))
    ref = np.empty_like(rhs)
    for b in range(k):
        wm = np.zeros((n, n))
        np.add.at(wm, (wr, wc), w[b])
        jm = np.zeros((m, n))
        np.add.at(jm, (jr, jc), jd[b])
        dw = 0.5 if b in sub else 0.0
        kk = np.block([[wm + np.diag(sig[b] + dw), jm.T], [jm, np.zeros((m, m))]])
        ref[b] = np.linalg.solve(kk, rhs[b])
    return right, x, ref, ldl.path


@needs_kernel
@pytest.mark.parametrize("kcols", [1, 7])
@pytest.mark.parametrize("zeros", [False, True], ids=["values", "signed-zeros"])
@pytest.mark.parametrize("width", [0, 1, 2, 5, 8])
def test_level_sums_are_numpys(width: int, zeros: bool, kcols: int) -> None:
    """One factorisation level with groups of 1 to 300 terms (beyond numpy's 8-accumulator
    and 128-term blocks of its pairwise sum) or padded to ``width``: the kernel's update of s
    is that of the numpy expression, bit for bit (random magnitudes over 12 decades, so that
    any other order of the sums rounds differently; or most entries +0.0 and -0.0, so that
    where a sum starts shows in the sign of a zero); one block (numpy then reduces along a
    contiguous axis) and seven."""
    rng = np.random.default_rng(width)
    sizes = np.array([1, 2, 3, 7, 8, 9, 15, 16, 17, 64, 127, 128, 129, 130, 255, 300])
    if width:
        sizes = np.minimum(sizes, width)
    n_rows = 2000
    s = rng.normal(0.0, 1.0, (n_rows, kcols)) * 10.0 ** rng.uniform(-6, 6, (n_rows, kcols))
    if zeros:
        zero = rng.random((n_rows, kcols)) < 0.8
        s[zero] = np.where(rng.random(int(zero.sum())) < 0.5, 0.0, -0.0)
    uniq = np.arange(sizes.size) + 1500
    n_terms = int(sizes.sum()) if width == 0 else sizes.size * width
    pp, q, kk = (rng.integers(0, 1400, n_terms) for _ in range(3))
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    ls = np.arange(1600, 1640)
    lj = rng.integers(0, 1400, ls.size)
    ref = s.copy()
    t = ref[pp] * ref[q] * ref[kk]
    ng = uniq.size
    if width == 0:
        ref[uniq] -= np.add.reduceat(t, starts, axis=0)
    elif width == 1:
        ref[uniq] -= t
    else:
        ref[uniq] -= t[:ng] + t[ng:].reshape(ng, width - 1, kcols).sum(axis=1)
    with np.errstate(all="ignore"):  # zeros divide: +-inf and NaN, compared bit for bit too
        ref[ls] /= ref[lj]
    meta = np.array([[0, n_terms, 0, ng, width, 0, ls.size]], dtype=np.int64)
    got = s.copy()
    KERNEL.factorise(got, meta, pp, q, kk, starts, uniq, ls, lj, kcols)
    assert same_bits(got, ref)


@needs_kernel
def test_kernel_refuses_bad_input() -> None:
    """Out-of-range indices and wrong dtypes raise instead of reading past an array."""
    s = np.zeros((4, 2))
    meta = np.array([[0, 1, 0, 1, 1, 0, 0]], dtype=np.int64)
    one, bad, empty = np.array([1]), np.array([9]), np.zeros(0, dtype=np.int64)
    with pytest.raises(IndexError):
        KERNEL.factorise(s, meta, bad, one, one, np.array([0]), one, empty, empty, 2)
    with pytest.raises(TypeError):
        KERNEL.factorise(s, meta, one.astype(np.int32), one, one, one, one, empty, empty, 2)
    with pytest.raises(TypeError):
        KERNEL.factorise(s[:, :1], meta, one, one, one, one, one, empty, empty, 1)
    # a CSR row pointer that decreases or does not end at the entries' count
    ix, d, x = np.array([0, 1]), np.ones(2), np.ones((2, 3))
    for ip in (np.array([0, 2, 1]), np.array([0, 1, 1]), np.array([1, 1, 2])):
        with pytest.raises(ValueError, match="csr_matvecs: bad indptr"):
            KERNEL.csr_matvecs(ip, ix, d, x, np.zeros((2, 3)), 3)
        with pytest.raises(ValueError, match="kkt_residual: bad indptr"):
            KERNEL.kkt_residual(
                ip,
                ix,
                d,
                np.array([0, 1]),
                np.array([0, 1]),
                np.ones((2, 3)),
                x,
                np.zeros((2, 3)),
                0.0,
                3,
            )


def test_environment_selects_the_numpy_path() -> None:
    """WINDCLI_LDL=numpy: a process runs the numpy path even where the kernel is built (what
    benchmarks/bench_sweep.py's fallback runs use)."""
    code = "from windcli.optimize.ipm.linalg import ldl_path; print(ldl_path())"
    env = {**os.environ, "WINDCLI_LDL": "numpy"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "numpy"


# ---- the one-block plan (serial_plan, serial_factorise, serial_solve): the serial method's path


def kkt_of(prepared: PreparedPark, seed: int):
    """W and J of the dispatch problem of ``prepared`` at its initial point with random
    multipliers, and random positive bound terms: a KKT system of the serial sparse path."""
    from windcli.dispatch.problem import DispatchProblem, Request
    from windcli.resource.availability import resolve_availability

    park = prepared.park
    av = resolve_availability(park)
    problem = DispatchProblem(
        park, Request(0.8, 0.1), Weights.case("b"), av.p_max_mw, av.p_min_mw, prepared=prepared
    )
    rng = np.random.default_rng(seed)
    x = problem.initial_point()
    w = problem.lagrangian_hessian(x, 1.0, rng.normal(0.0, 1.0, problem.m_eq), np.zeros(0))
    jac = problem.eq_jacobian(x)
    sigma = 10.0 ** rng.uniform(-8, 4, problem.n)
    return problem.n, problem.m_eq, w, jac, sigma, rng


def general_block(ldl: BatchLDL, w_values, sigma, jd, delta_w, rhs, free=None):
    """The same block by BatchLDL's general path (the kernel's general entry points:
    linalg._PLAN_BLOCKS_MAX 0): begin, factorise_with and solve of two copies of it (each
    block's numbers do not depend on the others'), the first one's inertia and solution."""
    with ldl_path_as("general"):
        pos = np.arange(2)
        free = np.ones(sigma.size, bool) if free is None else free
        ldl.begin(*(np.stack([a, a]) for a in (w_values, sigma, jd, free)))
        ok, _ = ldl.factorise_with(np.full(2, delta_w), pos)
        d = ldl._dr[:, 0]
        inertia = (bool(ok[0]), int(np.count_nonzero(d > 0)), int(np.count_nonzero(d < 0)))
        return inertia, ldl.solve(np.stack([rhs, rhs]), pos)[0]


@needs_kernel
@pytest.mark.parametrize("park", ["gen40", "paper"])
def test_one_block_plan_is_the_general_path_bit_for_bit(park: str, request) -> None:
    """factorise_block and solve_block (one kernel call each) against the general path with one
    block: the same inertia and the same solution bits, for the dispatch's KKT matrices (groups
    of every width, wider than the padding too) with and without delta_w, where the
    factorisation has the wrong inertia, for right-hand sides with signed zeros, and where a
    pivot is zero (a NaN in the right-hand side: the refinement's test stops at once)."""
    n, m, w, jac, sigma, rng = kkt_of(request.getfixturevalue(park), 11)
    rows = np.repeat(np.arange(n), np.diff(w.indptr))
    jr = np.repeat(np.arange(m), np.diff(jac.indptr))
    ldl = BatchLDL(n, m, (rows, w.indices), (jr, jac.indices), 1e-9, 3)
    assert max(lv[4] for lv in ldl._levels) <= 8  # padded levels, and
    assert any(lv[4] == 0 for lv in ldl._levels) or park == "paper"  # wider ones (40 turbines)
    pos = np.arange(w.nnz, dtype=np.int64)
    for delta_w, scale in ((0.0, 1.0), (1e-4, 1.0), (0.0, -1.0), (3.0, 1e-3)):
        rhs = rng.normal(0.0, 1.0, n + m) * 10.0 ** rng.uniform(-6, 6, n + m)
        rhs[::7] = 0.0
        rhs[3::11] = -0.0
        sig = sigma * scale
        got = ldl.factorise_block(w.data, pos, sig, jac.data, delta_w)
        x = ldl.solve_block(rhs)
        want, ref = general_block(ldl, w.data.copy(), sig, jac.data, delta_w, rhs)
        assert got == want
        assert same_bits(x, ref)
    bad = rhs.copy()
    bad[5] = np.nan
    got = ldl.factorise_block(w.data, pos, sigma, jac.data, 0.0)
    assert same_bits(ldl.solve_block(bad), general_block(ldl, w.data, sigma, jac.data, 0.0, bad)[1])


@needs_kernel
@pytest.mark.parametrize("k", [1, 3])
def test_a_batch_takes_the_plan_with_the_general_paths_bits(gen40, k: int) -> None:
    """An iteration of k blocks (begin, factorise_with of all and of some, solve of all and of
    some: a batch's tail, a polish) runs the one-block plan over the blocks, fixed variables
    (identity rows) included: the same inertia and solution bits as the general path, with and
    without delta_w."""
    n, m, w, jac, sigma, rng = kkt_of(gen40, 12)
    rows = np.repeat(np.arange(n), np.diff(w.indptr))
    jr = np.repeat(np.arange(m), np.diff(jac.indptr))
    ldl = BatchLDL(n, m, (rows, w.indices), (jr, jac.indices), 1e-9, 3)
    free = np.ones((k, n), dtype=bool)
    free[-1, [2 * n // 3, 2 * n // 3 + 1]] = False  # a stopped turbine's P and Q, say
    ws = w.data * rng.uniform(0.5, 1.5, (k, 1))
    sig = sigma * rng.uniform(0.5, 1.5, (k, n))
    jd = np.repeat(jac.data[None, :], k, axis=0)
    some = np.arange(k)[::2]
    for delta_w in (0.0, 1e-4):
        rhs = rng.normal(0.0, 1.0, (k, n + m))
        got = []
        for path in ("plan", "general"):
            with ldl_path_as(path):
                ldl.begin(ws, sig, jd, free)
                ok, right = ldl.factorise_with(np.full(k, delta_w), np.arange(k))
                assert ldl._cols_factor == (path == "plan")
                x_all = ldl.solve(rhs, np.arange(k))
                ok2, right2 = ldl.factorise_with(np.full(some.size, 3.0), some)  # a correction
                x_some = ldl.solve(rhs[some], some)
                got.append((ok, right, x_all, ok2, right2, x_some))
        for a, b in zip(*got, strict=True):
            assert same_bits(a, b)
        want, ref = general_block(ldl, ws[0], sig[0], jd[0], delta_w, rhs[0], free[0])
        assert bool(got[0][0][0]) == want[0] and same_bits(got[0][2][0], ref)


@needs_kernel
def test_serial_ipm_does_not_depend_on_the_kernel(gen40: PreparedPark) -> None:
    """The serial method's sparse path (LDLKKTSystem: the one-block plan) with the kernel and on
    numpy: every field of the result, the same bits."""
    from windcli.dispatch.problem import DispatchProblem, Request
    from windcli.optimize.ipm.serial import solve_ipm
    from windcli.resource.availability import resolve_availability

    park = gen40.park
    av = resolve_availability(park, available_mw=[0.5])
    problem = DispatchProblem(
        park, Request(14.0, -3.0), Weights.case("b"), av.p_max_mw, av.p_min_mw, prepared=gen40
    )
    opts = get_solver("ipm").ipm_options(SolveOptions(), problem.n + problem.m_eq)  # type: ignore[attr-defined]
    assert problem.n + problem.m_eq > opts.dense_threshold  # the sparse path
    out = []
    for kernel in (KERNEL, None):
        linalg._kernel = kernel
        try:
            out.append(solve_ipm(problem, opts))
        finally:
            linalg._kernel = KERNEL
    c, ref = out
    assert c.iterations == ref.iterations > 0
    assert c.history == ref.history
    for name in ("x", "lam_eq", "z_lower", "z_upper"):
        assert same_bits(getattr(c, name), getattr(ref, name)), name


@needs_kernel
def test_serial_plan_refuses_bad_input() -> None:
    """The plan's index arrays are checked once, when it is made: an index out of range, a
    wrong dtype or a wrong count raises; a factorisation or solve with buffers of the wrong
    size raises instead of writing past them."""
    rng = np.random.default_rng(0)
    n, m = 6, 2
    wr, wc = np.nonzero(np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= 1)
    jr, jc = np.repeat(np.arange(m), 2), np.array([0, 1, 2, 3])
    ldl = BatchLDL(n, m, (wr, wc), (jr, jc), 1e-9, 3)
    made, sizes = linalg._one_block_plan(ldl)
    args = list(made)
    plan = KERNEL.serial_plan(*args)
    with pytest.raises(TypeError):
        KERNEL.serial_plan(*args[:-1])
    bad = list(args)
    bad[5 + 1] = args[6].copy()
    bad[6][0] = 10**6  # an initial sum reading past the triplets
    with pytest.raises(IndexError):
        KERNEL.serial_plan(*bad)
    bad = list(args)
    bad[5 + 5] = args[10].astype(np.int32)
    with pytest.raises(TypeError):
        KERNEL.serial_plan(*bad)
    w = rng.normal(0.0, 1.0, wr.size)
    pos = np.arange(wr.size, dtype=np.int64)
    short = np.zeros(3)
    bufs = [np.empty(k) for k in sizes]  # vt, s, lf, lb, dr, kv
    with pytest.raises(ValueError):
        KERNEL.serial_factorise(plan, w, pos, short, np.ones(4), *bufs, 0.0, 1e-9)
    with pytest.raises(IndexError):
        KERNEL.serial_factorise(plan, w, pos + 100, np.ones(n), np.ones(4), *bufs, 0.0, 1e-9)
    ok = KERNEL.serial_factorise(plan, w, pos, np.ones(n), np.ones(4), *bufs, 0.0, 1e-9)
    assert len(ok) == 3
    _, _, lf, lb, dr, kv = bufs
    with pytest.raises(ValueError):
        KERNEL.serial_solve(plan, np.ones(n + m), short, lf, lb, dr, kv, 1e-9, 3)
    with pytest.raises(ValueError, match="PyCapsule"):  # not a plan
        KERNEL.serial_solve(object(), np.ones(n + m), np.empty(n + m), lf, lb, dr, kv, 1e-9, 3)


@needs_kernel
def test_a_kernel_without_the_plan_takes_the_general_path(monkeypatch, gen40) -> None:
    """A kernel built before the one-block plan (no serial_plan: an install not rebuilt) leaves
    factorise_block and solve_block on the general path, with the same bits."""
    n, m, w, jac, sigma, rng = kkt_of(gen40, 13)
    rows = np.repeat(np.arange(n), np.diff(w.indptr))
    jr = np.repeat(np.arange(m), np.diff(jac.indptr))
    pos = np.arange(w.nnz, dtype=np.int64)
    rhs = rng.normal(0.0, 1.0, n + m)
    out = []
    old = {k: getattr(KERNEL, k) for k in ("factorise", "solve", "kkt_residual", "csr_matvecs")}
    for kernel in (KERNEL, type("Old", (), old)):
        monkeypatch.setattr(linalg, "_kernel", kernel)
        ldl = BatchLDL(n, m, (rows, w.indices), (jr, jac.indices), 1e-9, 3)
        got = ldl.factorise_block(w.data, pos, sigma, jac.data, 1e-4)
        out.append((got, ldl.solve_block(rhs), ldl._plan()))
    (g1, x1, p1), (g2, x2, p2) = out
    assert p1 is not None and p2 is None
    assert g1 == g2
    assert same_bits(x1, x2)


def _banded_system(
    rng: np.random.Generator, n: int, m: int, k: int, per_row: int
) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """``k`` blocks of a banded KKT system (W of bandwidth 2, J with ``per_row`` entries a row;
    Sigma and the right-hand sides over many decades): ((wr, wc, jr, jc, w, jd, sig), rhs)."""
    wr, wc = np.nonzero(np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= 2)
    jr = np.repeat(np.arange(m), per_row)
    jc = (np.arange(m)[:, None] * 2 + np.arange(per_row)[None, :]).ravel() % n
    w = rng.normal(0.0, 0.3, (k, wr.size))
    w = 0.5 * (w + w[:, np.lexsort((wr, wc))])
    jd = rng.normal(0.0, 1.0, (k, jr.size))
    sig = 10.0 ** rng.uniform(-6, 3, (k, n))
    rhs = rng.normal(0.0, 1.0, (k, n + m)) * 10.0 ** rng.uniform(-6, 6, (k, n + m))
    return (wr, wc, jr, jc, w, jd, sig), rhs


def _factorised(n: int, m: int, k: int, system: tuple[np.ndarray, ...]) -> BatchLDL:
    """:func:`_banded_system`'s blocks factorised (no regularisation), on the kernel
    ``linalg._kernel`` says."""
    wr, wc, jr, jc, w, jd, sig = system
    ldl = BatchLDL(n, m, (wr, wc), (jr, jc), 1e-9, 3)
    ldl.begin(w, sig, jd, np.ones((k, n), dtype=bool))
    ldl.factorise_with(np.zeros(k), np.arange(k))
    return ldl


@needs_kernel
def test_refined_solves_of_mixed_blocks_are_numpys() -> None:
    """BatchLDL.solve in one kernel call (refined_solve_cols) against the numpy path, bit for bit,
    on blocks that stop refining at different steps: a zero right-hand side (no step needed), a
    NaN in one (its test never passes: it stops at once), signed zeros, magnitudes over twelve
    decades; all blocks and a subset of positions."""
    n, m, k = 30, 12, 9
    system, rhs = _banded_system(np.random.default_rng(4), n, m, k, per_row=4)
    rhs[1] = 0.0
    rhs[2, 5] = np.nan
    rhs[3, ::3] = -0.0
    got = []
    for path in PATHS:
        with ldl_path_as(path):
            ldl = _factorised(n, m, k, system)
            sub = np.array([0, 2, 3, 7])
            got.append((ldl.solve(rhs, np.arange(k)), ldl.solve(rhs[sub], sub)))
    (a_all, a_sub), *others = got
    for b_all, b_sub in others:
        assert same_bits(a_all, b_all)
        assert same_bits(a_sub, b_sub)
    assert np.all(np.isnan(a_all[2]))  # the NaN block
    assert not np.any(np.isnan(a_all[[0, 1, 3]]))


@needs_kernel
def test_refined_solves_are_each_blocks_own() -> None:
    """Every block's refined solution the same bits solved with all the others, with a subset
    (the kernel gathers the factor's columns itself, _batch_ldl.c refined_solve_cols), alone,
    and by the numpy path: a block refines while its own residual asks for it."""
    n, m, k = 24, 10, 40
    system, rhs = _banded_system(np.random.default_rng(11), n, m, k, per_row=3)
    rhs[17] = 0.0  # no step needed
    rhs[33, ::4] = -0.0
    sub = np.array([1, 15, 16, 17, 30, 33, 39])
    got = []
    for path in PATHS:
        with ldl_path_as(path):
            ldl = _factorised(n, m, k, system)
            alone = np.concatenate([ldl.solve(rhs[[b]], np.array([b])) for b in range(k)])
            got.append((ldl.solve(rhs, np.arange(k)), ldl.solve(rhs[sub], sub), alone))
    (a_all, a_sub, a_alone), *others = got
    assert same_bits(a_all, a_alone) and same_bits(a_all[sub], a_sub)
    for b_all, b_sub, b_alone in others:
        assert same_bits(a_all, b_all) and same_bits(a_sub, b_sub) and same_bits(a_alone, b_alone)
    assert np.all(a_all[17] == 0.0)


@needs_kernel
def test_plan_over_blocks_refuses_bad_input(gen40) -> None:
    """plan_factorise_cols and plan_solve_cols check their buffers' sizes and the factor's rows
    they are given (an error, not a write out of bounds)."""
    n, m, w, jac, sigma, _ = kkt_of(gen40, 14)
    rows = np.repeat(np.arange(n), np.diff(w.indptr))
    jr = np.repeat(np.arange(m), np.diff(jac.indptr))
    ldl = BatchLDL(n, m, (rows, w.indices), (jr, jac.indices), 1e-9, 3)
    plan, sizes = ldl._plan()
    k, kf = 2, 3
    lf, lb, dr, kv = (np.empty((kf, s)) for s in sizes[2:])
    vt, s = np.empty(sizes[0]), np.empty(sizes[1])
    wk, sk, jk = (np.repeat(a[None, :], k, axis=0) for a in (w.data, sigma, jac.data))
    inertia = np.empty((k, 3), dtype=np.int64)
    cols = np.array([0, 2], dtype=np.int64)
    args = [plan, wk, sk, jk, cols, vt, s, lf, lb, dr, kv, inertia, 1e-9, k, kf]
    KERNEL.plan_factorise_cols(*args)
    assert np.all(inertia[:, 0] == 1) and np.all(inertia[:, 1] + inertia[:, 2] == n + m)
    with pytest.raises(IndexError, match="cols"):
        KERNEL.plan_factorise_cols(*args[:4], np.array([0, 3]), *args[5:])
    with pytest.raises(ValueError, match="sigma"):
        KERNEL.plan_factorise_cols(*args[:2], sk[:1], *args[3:])
    with pytest.raises(ValueError, match="bad k"):
        KERNEL.plan_factorise_cols(*args[:-2], k, k - 1)
    rhs, out = np.ones((k, n + m)), np.empty((k, n + m))
    KERNEL.plan_solve_cols(plan, rhs, lf, lb, dr, kv, cols, out, 1e-9, 3, k, kf)
    with pytest.raises(IndexError, match="cols"):
        KERNEL.plan_solve_cols(plan, rhs, lf, lb, dr, kv, cols + 1, out, 1e-9, 3, k, kf)
    with pytest.raises(ValueError, match="out"):
        KERNEL.plan_solve_cols(plan, rhs, lf, lb, dr, kv, cols, out[:1], 1e-9, 3, k, kf)
    with pytest.raises(ValueError, match="PyCapsule"):  # not a plan
        KERNEL.plan_solve_cols(object(), rhs, lf, lb, dr, kv, cols, out, 1e-9, 3, k, kf)


@needs_kernel
def test_a_kernel_without_the_plan_over_blocks_takes_the_general_path(monkeypatch) -> None:
    """A kernel built before plan_factorise_cols (an install not rebuilt) leaves a batch's
    factorisations and solves on the general entry points, with the same bits."""
    n, m, k = 30, 12, 6
    system, rhs = _banded_system(np.random.default_rng(8), n, m, k, per_row=4)
    names = ("factorise", "solve", "kkt_residual", "csr_matvecs", "refined_solve_cols")
    old = {a: getattr(KERNEL, a) for a in (*names, "serial_plan", "serial_factorise")}
    got = []
    for kernel in (KERNEL, type("Old", (), {a: staticmethod(f) for a, f in old.items()})):
        monkeypatch.setattr(linalg, "_kernel", kernel)
        ldl = _factorised(n, m, k, system)
        got.append((ldl._cols_factor, ldl.solve(rhs, np.arange(k))))
    (plan_used, x_plan), (old_used, x_old) = got
    assert plan_used and not old_used
    assert same_bits(x_plan, x_old)

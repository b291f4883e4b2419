"""Sequential convex programming (SCP) for the generic NLP, a cross-check of our IPM.

At each iterate x the equalities are linearised and the objective keeps its own (separable,
convex) quadratic model; a trust region bounds the step and an elastic l1 relaxation of the
linearised equalities keeps every subproblem feasible:

    min_d,t+,t-   1/2 d^T H_f d + g^T d + rho sum(t+ + t-)
    s.t.          c + J d = t+ - t-,   t+, t- >= 0
                  max(lo - x, -Delta) <= d <= min(hi - x, Delta)

(all in the scaled units of :mod:`windcli.optimize.scaling`). A step is accepted when the l1
merit function phi = f + rho ||c||_1 decreases by at least 10 % of what the model predicts; the
trust region shrinks (x 0.25) on poor agreement and grows (x 2) on good agreement at its edge
[NW06, Alg. 4.1 and sec. 18.5 (Sl1QP)].

Two ways to solve the same QP subproblem:

* ``"cvxpy"``: a cvxpy problem built once with Parameters (DPP) and re-solved with Clarabel each
  iteration; the sparse Jacobian enters as a parameter vector of its non-zeros, J d =
  S_row (j_values * (S_col d)), so the canonicalisation is done once;
* any qpsolvers backend (``"qpsolvers:osqp"``, ``"qpsolvers:clarabel"``, ...), fed the matrices.

Requirements on the problem: no general inequalities (bounds only) and an objective whose
Hessian is diagonal and non-negative (true for eq. (1)); anything else raises ValueError.

Reference: [NW06] J. Nocedal, S. J. Wright, Numerical Optimization, 2nd ed., 2006.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from windcli.core.status import SolverStatus
from windcli.core.types import FloatArray
from windcli.optimize.kkt import KKTReport, active_tol_for, check_kkt
from windcli.optimize.nlp import NonlinearProgram
from windcli.optimize.scaling import compute_scaling

#: relative size of a merit-function change that is round-off (a few hundred ulps)
ROUNDOFF = 1e-13
#: a polished point may raise the objective by this much (relative): restoring feasibility
#: from ||c|| <= tol costs ~|lam| tol, while another KKT point differs by far more
POLISH_RISE = 1e-8


@dataclass(frozen=True)
class SCPOptions:
    """Tuning of :func:`solve_scp`.

    ``tol``, ``max_iter`` and ``time_limit_s`` are the solver-neutral options: SCP stops as
    ``optimal`` only when the shared KKT check (:func:`windcli.optimize.kkt.check_kkt`, the
    measure every result is verified with) is at most ``tol``; ``max_iter`` QP iterations or
    ``time_limit_s`` seconds end it with ``iteration_limit``.
    """

    backend: str = "cvxpy"  #: "cvxpy" (Clarabel, parameterised) or "qpsolvers:NAME"
    tol: float = 1e-10  #: KKT tolerance (relative, scaled; the IPM's default and measure)
    max_iter: int = 200  #: QP iterations (a rejected step's second-order correction included)
    time_limit_s: float = float("inf")  #: wall-time limit (checked between subproblems)
    delta_init: float = 0.1  #: initial trust region radius (scaled variables)
    delta_min: float = 1e-12  #: below this radius the method has stalled
    delta_max: float = 1.0
    rho: float = 10.0  #: initial l1 penalty of the elastic relaxation (scaled), raised as needed
    eta: float = 0.1  #: accept a step when actual / predicted decrease >= eta
    qp_tol: float = 1e-11  #: tolerance passed to the QP solver
    snap_tol: float = 1e-9  #: a variable this close to a bound (relative) is put on it
    polish_below: float = 1e-5  #: try the Newton polish (:func:`_polish`) below this KKT measure
    polish_steps: int = 6  #: Newton (and active-set) steps of one polish
    #: the equalities' curvature in the QP model (:func:`_model_hessian`): "off" (eq. (1)'s
    #: Hessian alone), "on", or "auto": off until SCP crawls (``crawl_after`` accepted steps
    #: in a row, each lowering the objective by less than ``crawl_rel`` relative, at a trust
    #: region that does not grow), then on; and a stall with one model is retried once with
    #: the other before it is reported
    curvature: str = "auto"
    crawl_after: int = 8
    crawl_rel: float = 1e-3

    def validate(self) -> None:
        """Refuse options that cannot be honoured (ValueError naming the option)."""
        if not (np.isfinite(self.tol) and self.tol > 0):
            raise ValueError(f"SCPOptions.tol = {self.tol!r}: expected a positive tolerance")
        if self.tol < 1e-14:
            raise ValueError(
                f"SCPOptions.tol = {self.tol!r}: below 1e-14 the KKT measure is round-off; "
                "expected at least 1e-14"
            )
        if int(self.max_iter) != self.max_iter or self.max_iter < 0:
            raise ValueError(
                f"SCPOptions.max_iter = {self.max_iter!r}: expected a whole number >= 0"
            )
        if self.curvature not in ("off", "on", "auto"):
            raise ValueError(
                f"SCPOptions.curvature = {self.curvature!r}: expected 'off', 'on' or 'auto'"
            )
        if not self.time_limit_s > 0:
            raise ValueError(
                f"SCPOptions.time_limit_s = {self.time_limit_s!r}: expected a positive time"
            )


@dataclass(frozen=True)
class SCPIteration:
    iteration: int
    objective: float  #: unscaled
    infeasibility: float  #: ||c||_inf, unscaled
    delta: float
    ratio: float
    accepted: bool
    qp_time_s: float


@dataclass(frozen=True)
class SCPResult:
    status: SolverStatus
    message: str
    x: FloatArray
    objective: float
    lam_eq: FloatArray  #: multipliers of the equalities (sign convention of optimize.nlp)
    iterations: int
    qp_solves: int
    qp_time_s: float  #: total time in the QP solver (including cvxpy's parameter update)
    solve_time_s: float
    build_time_s: float
    history: tuple[SCPIteration, ...]
    backend: str
    kkt: KKTReport | None = None  #: the shared KKT check at x (None: x not feasible to tol)

    @property
    def success(self) -> bool:
        return self.status.success


@dataclass(frozen=True)
class QPData:
    """One subproblem as matrices (scaled units): variables z = [d, t+, t-]."""

    h_diag: FloatArray
    g: FloatArray
    jac: sp.csr_matrix
    c: FloatArray
    d_lo: FloatArray
    d_hi: FloatArray
    rho: float

    def matrices(self) -> dict[str, Any]:
        n, m = self.g.size, self.c.size
        p_mat = sp.block_diag([sp.diags_array(self.h_diag), sp.csc_matrix((2 * m, 2 * m))])
        q = np.concatenate([self.g, np.full(2 * m, self.rho)])
        eye = sp.identity(m, format="csr")
        a_mat = sp.hstack([self.jac, -eye, eye], format="csc")
        lb = np.concatenate([self.d_lo, np.zeros(2 * m)])
        ub = np.concatenate([self.d_hi, np.full(2 * m, np.inf)])
        return {
            "P": sp.csc_matrix(p_mat),
            "q": q,
            "A": a_mat,
            "b": -self.c,
            "lb": lb,
            "ub": ub,
            "n": n,
            "m": m,
        }


@dataclass(frozen=True)
class QPSolution:
    ok: bool
    status: str
    d: FloatArray
    t_plus: FloatArray
    t_minus: FloatArray
    lam: FloatArray  #: multiplier of c + J d - t+ + t- = 0, convention of optimize.nlp


class CvxpyQP:
    """The subproblem as a DPP-parameterised cvxpy problem, canonicalised once."""

    def __init__(self, jac: sp.csr_matrix, qp_tol: float) -> None:
        import cvxpy as cp

        m, n = jac.shape
        coo = jac.tocoo()
        nnz = coo.nnz
        self.rows, self.cols = coo.row.copy(), coo.col.copy()
        self._key = (jac.indptr.copy(), jac.indices.copy())
        s_col = sp.csr_matrix((np.ones(nnz), (np.arange(nnz), coo.col)), shape=(nnz, n))
        s_row = sp.csr_matrix((np.ones(nnz), (coo.row, np.arange(nnz))), shape=(m, nnz))
        self.d = cp.Variable(n)
        self.tp = cp.Variable(m, nonneg=True)
        self.tm = cp.Variable(m, nonneg=True)
        self.jv = cp.Parameter(nnz)
        self.h = cp.Parameter(n, nonneg=True)
        self.g = cp.Parameter(n)
        self.c = cp.Parameter(m)
        self.lo = cp.Parameter(n)
        self.hi = cp.Parameter(n)
        self.rho = cp.Parameter(nonneg=True)
        jd = s_row @ cp.multiply(self.jv, s_col @ self.d)
        self.eq = jd - self.tp + self.tm == -self.c
        objective = (
            0.5 * cp.sum(cp.multiply(self.h, cp.square(self.d)))
            + self.g @ self.d
            + self.rho * cp.sum(self.tp + self.tm)
        )
        self.problem = cp.Problem(
            cp.Minimize(objective), [self.eq, self.d >= self.lo, self.d <= self.hi]
        )
        assert self.problem.is_dpp()
        self.qp_tol = qp_tol
        self._cp = cp

    def matches(self, jac: sp.csr_matrix) -> bool:
        return np.array_equal(self._key[0], jac.indptr) and np.array_equal(
            self._key[1], jac.indices
        )

    def solve(self, qp: QPData) -> QPSolution:
        cp = self._cp
        self.jv.value = sp.csr_matrix(qp.jac).tocoo().data
        self.h.value, self.g.value, self.c.value = qp.h_diag, qp.g, qp.c
        self.lo.value, self.hi.value, self.rho.value = qp.d_lo, qp.d_hi, qp.rho
        tol = self.qp_tol
        try:
            with warnings.catch_warnings():  # "may be inaccurate": the status says it
                warnings.simplefilter("ignore")
                self.problem.solve(
                    solver=cp.CLARABEL,
                    tol_gap_abs=tol,
                    tol_gap_rel=tol,
                    tol_feas=tol,
                    max_iter=200,
                )
        except cp.error.SolverError as exc:
            return _failed(qp, f"Clarabel: {exc}")
        ok = self.problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
        if not ok or self.d.value is None:
            return _failed(qp, str(self.problem.status))
        # cvxpy's dual of (J d - t+ + t- == -c) enters its Lagrangian as + y^T (lhs - rhs): the
        # same convention as ours (checked against our IPM's multipliers in the tests)
        return QPSolution(
            ok=True,
            status=str(self.problem.status),
            d=np.asarray(self.d.value, dtype=float),
            t_plus=np.asarray(self.tp.value, dtype=float),
            t_minus=np.asarray(self.tm.value, dtype=float),
            lam=np.asarray(self.eq.dual_value, dtype=float),
        )


class QpsolversQP:
    """The subproblem through qpsolvers (matrix form) with one named backend."""

    def __init__(self, solver: str, qp_tol: float) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ModuleNotFoundError(
                f"qpsolvers backend {solver!r} is not installed "
                f"(available: {', '.join(sorted(qpsolvers.available_solvers))})"
            )
        self.solver = solver
        self.qp_tol = qp_tol
        self._qps = qpsolvers

    def solve(self, qp: QPData) -> QPSolution:
        mats = qp.matrices()
        problem = self._qps.Problem(
            mats["P"], mats["q"], None, None, mats["A"], mats["b"], mats["lb"], mats["ub"]
        )
        kwargs = _solver_tolerances(self.solver, self.qp_tol)
        try:
            with warnings.catch_warnings(), _quiet_stdout():  # banners and "inaccurate" notes
                warnings.simplefilter("ignore")
                sol = self._qps.solve_problem(problem, solver=self.solver, verbose=False, **kwargs)
        except Exception as exc:  # a backend's own error: report it, do not crash compare
            return _failed(qp, f"{self.solver}: {exc}")
        if not sol.found or sol.x is None:
            return _failed(qp, f"{self.solver}: no solution")
        n, m = mats["n"], mats["m"]
        z = np.asarray(sol.x, dtype=float)
        # qpsolvers' y multiplies (A z - b) in L = 1/2 z'Pz + q'z + y'(Az - b) + ...: same as ours
        y = np.zeros(m) if sol.y is None else np.asarray(sol.y, dtype=float)
        return QPSolution(True, "optimal", z[:n], z[n : n + m], z[n + m :], y)


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence a backend that prints to the C-level stdout (HiGHS' banner) during one call."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real file descriptor (pytest capture)
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _solver_tolerances(solver: str, tol: float) -> dict[str, Any]:
    """Each backend's own names for 'solve accurately'."""
    table: dict[str, dict[str, Any]] = {
        # OSQP is first order: it rarely reaches 1e-11; cap its work so a failure is quick
        "osqp": {"eps_abs": tol, "eps_rel": tol, "max_iter": 20000, "polish": True},
        "clarabel": {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol},
        "piqp": {"eps_abs": tol, "eps_rel": tol, "max_iter": 500},
        "proxqp": {"eps_abs": tol, "eps_rel": 0.0, "max_iter": 10000},
        "highs": {"output_flag": False},
        "daqp": {},
        "quadprog": {},
        "scs": {"eps_abs": tol, "eps_rel": tol, "max_iters": 20000},
    }
    return table.get(solver, {})


def _failed(qp: QPData, status: str) -> QPSolution:
    n, m = qp.g.size, qp.c.size
    return QPSolution(False, status, np.zeros(n), np.zeros(m), np.zeros(m), np.zeros(m))


def make_qp_solver(backend: str, jac: sp.csr_matrix, qp_tol: float) -> Any:
    if backend == "cvxpy":
        return CvxpyQP(jac, qp_tol)
    if backend.startswith("qpsolvers:"):
        return QpsolversQP(backend.split(":", 1)[1], qp_tol)
    raise ValueError(f"unknown SCP backend {backend!r}; expected 'cvxpy' or 'qpsolvers:NAME'")


def objective_hessian_diagonal(
    problem: NonlinearProgram, x: FloatArray, obj_scale: float
) -> FloatArray:
    """The objective's Hessian, which SCP needs diagonal and non-negative."""
    h = sp.csr_matrix(
        problem.lagrangian_hessian(x, obj_scale, np.zeros(problem.m_eq), np.zeros(problem.m_ineq))
    )
    diag = h.diagonal()
    off = h - sp.diags_array(diag)
    if sp.csr_matrix(off).count_nonzero() or np.any(diag < 0):
        raise ValueError("SCP needs an objective with a diagonal, non-negative Hessian")
    return np.asarray(diag, dtype=float)


@dataclass(frozen=True)
class _Context:
    """What every step of :func:`solve_scp` reads: the problem, its bounds, the scaling of the
    QPs (objective ``sf``, equality rows ``cs``) and of the stopping test."""

    problem: NonlinearProgram
    opt: SCPOptions
    lo: FloatArray
    hi: FloatArray
    sf: float
    cs: FloatArray
    #: the stopping test is the shared KKT checker with its own default scaling (at the
    #: problem's initial point), i.e. the very measure a caller verifies the result with
    check_scaling: Any
    t_start: float

    def evaluate(self, x: FloatArray) -> tuple[float, FloatArray]:
        """The scaled objective and equalities at ``x``."""
        return self.sf * self.problem.objective(x), self.cs * self.problem.eq_constraints(x)

    def jacobian(self, x: FloatArray) -> sp.csr_matrix:
        """The scaled equality Jacobian at ``x``."""
        return sp.csr_matrix(sp.diags_array(self.cs) @ self.problem.eq_jacobian(x))

    def kkt_at(self, x: FloatArray, c: FloatArray) -> KKTReport | None:
        """The checker's report at x, or None when x is not feasible to the tolerance (the
        cheap part of the measure, tested first)."""
        xnorm = 1.0 + float(np.max(np.abs(x))) if x.size else 1.0
        if c.size and float(np.max(np.abs(c / self.cs))) / xnorm > self.opt.tol:
            return None
        return check_kkt(
            self.problem, x, scaling=self.check_scaling, active_tol=active_tol_for(self.opt.tol)
        )

    def infeasibility(self, c: FloatArray) -> float:
        """||c||_inf in the problem's own units."""
        return float(np.max(np.abs(c / self.cs))) if c.size else 0.0


@dataclass
class _State:
    """The iterate of :func:`solve_scp` and its counters (changed by the steps in place)."""

    x: FloatArray
    f: float
    c: FloatArray
    jac: sp.csr_matrix
    h_diag: FloatArray
    qp_solver: Any
    delta: float
    rho: float
    lam: FloatArray  #: scaled, from the last QP
    history: list[SCPIteration]
    qp_time: float = 0.0
    qp_solves: int = 0
    it: int = 0
    report: KKTReport | None = None
    x_changed: bool = True
    curvature: bool = False  #: the QP model has the equalities' curvature (:func:`_model_hessian`)
    switches: int = 0  #: how often "auto" switched the model
    crawl: int = 0  #: accepted steps in a row that lowered the objective by < crawl_rel
    x_start: FloatArray | None = None  #: the starting point (a crawl restarts from it)

    def solve_qp(self, qp: QPData) -> QPSolution:
        t0 = time.perf_counter()
        sol: QPSolution = self.qp_solver.solve(qp)
        self.qp_time += time.perf_counter() - t0
        self.qp_solves += 1
        return sol


#: why the loop of :func:`solve_scp` ends: a status and its message
_Stop = tuple[SolverStatus, str]


def solve_scp(
    problem: NonlinearProgram,
    options: SCPOptions | None = None,
    x0: FloatArray | None = None,
    callback: Callable[[SCPIteration], None] | None = None,
) -> SCPResult:
    """Solve ``problem`` by sequential convex programming (see the module docstring).

    Each iteration: test the new iterate (the shared KKT check, after a Newton polish near
    it), the limits, then solve the QP subproblem, stop if its step is zero, try the step
    (with a second-order correction if the merit test rejects it), take it and update the
    penalty and the trust region.
    """
    opt = options or SCPOptions()
    opt.validate()
    if problem.m_ineq:
        raise ValueError("SCP handles bounds and equalities only")
    t_start = time.perf_counter()
    lo = np.asarray(problem.x_lower, dtype=float)
    hi = np.asarray(problem.x_upper, dtype=float)
    x = np.clip(np.array(problem.initial_point() if x0 is None else x0, dtype=float), lo, hi)
    scaling = compute_scaling(problem, x)
    check_scaling = scaling if x0 is None else compute_scaling(problem, problem.initial_point())
    ctx = _Context(problem, opt, lo, hi, scaling.objective, scaling.eq, check_scaling, t_start)
    f, c = ctx.evaluate(x)
    jac = ctx.jacobian(x)
    t_build = time.perf_counter()
    try:
        qp_solver = make_qp_solver(opt.backend, jac, opt.qp_tol)
    except ModuleNotFoundError as exc:
        return _result(
            SolverStatus.NOT_INSTALLED,
            str(exc),
            problem,
            x,
            np.zeros(problem.m_eq),
            0,
            0,
            0.0,
            t_start,
            0.0,
            [],
            opt.backend,
        )
    build_time = time.perf_counter() - t_build
    h_diag = objective_hessian_diagonal(problem, x, ctx.sf)
    st = _State(
        x, f, c, jac, h_diag, qp_solver, opt.delta_init, opt.rho, np.zeros(problem.m_eq), []
    )
    st.curvature = opt.curvature == "on"
    st.x_start = x.copy()
    while True:
        stop = _test_iterate(ctx, st) or _limits(ctx, st) or _iterate(ctx, st, callback)
        if stop is not None and stop[0] is SolverStatus.STALLED and _switch_model(ctx, st):
            continue  # "auto": the other model from the same point
        if stop is not None:
            break
    if st.switches:
        model = "with" if st.curvature else "without"
        stop = (stop[0], f"{stop[1]} (QP model {model} the equalities' curvature at the end)")
    status, message = stop
    if status is SolverStatus.OPTIMAL and st.report is not None:
        lam_u = st.report.lam_eq  # the checker's multipliers, unscaled, at the converged point
    else:
        lam_u = ctx.cs * st.lam / ctx.sf  # the last QP's, back to unscaled units
    return _result(
        status,
        message,
        problem,
        st.x,
        lam_u,
        st.it,
        st.qp_solves,
        st.qp_time,
        t_start,
        build_time,
        st.history,
        opt.backend,
        st.report,
    )


def _test_iterate(ctx: _Context, st: _State) -> _Stop | None:
    """The shared KKT check at a new iterate, after a Newton polish (:func:`_polish`) near it;
    ``optimal`` when it is met."""
    if not st.x_changed:
        return None
    opt = ctx.opt
    st.report = ctx.kkt_at(st.x, st.c)
    st.x_changed = False
    if (
        st.report is not None
        and not st.report.satisfied(opt.tol)
        and st.report.worst <= opt.polish_below
    ):
        polished = _polish(
            ctx.problem, st.x, st.report, ctx.lo, ctx.hi, ctx.kkt_at, opt.polish_steps
        )
        if polished is not None:
            f_pol, c_pol = ctx.evaluate(polished[0])
            # Newton on the KKT conditions does not tell a minimum from a saddle: keep
            # the polished point only where it does not raise the objective (x and it
            # are both feasible to tol), i.e. the minimum SCP was converging to
            if f_pol <= st.f + POLISH_RISE * abs(st.f):
                st.x, st.report = polished
                st.f, st.c = f_pol, c_pol
    if st.report is not None and st.report.satisfied(opt.tol):
        return (
            SolverStatus.OPTIMAL,
            f"Converged: the shared KKT check gives {st.report.worst:.1e} <= tol = {opt.tol:g}.",
        )
    return None


def _limits(ctx: _Context, st: _State) -> _Stop | None:
    """The iteration and time limits (``iteration_limit``)."""
    opt = ctx.opt
    if st.it >= opt.max_iter:
        return (
            SolverStatus.ITERATION_LIMIT,
            f"The iteration limit of {opt.max_iter} was reached ({_kkt_text(st.report)}).",
        )
    if time.perf_counter() - ctx.t_start > opt.time_limit_s:
        return (
            SolverStatus.ITERATION_LIMIT,
            f"The time limit of {opt.time_limit_s:g} s was reached ({_kkt_text(st.report)}).",
        )
    return None


def _iterate(
    ctx: _Context, st: _State, callback: Callable[[SCPIteration], None] | None
) -> _Stop | None:
    """One SCP iteration: the QP subproblem, its step tried, taken or refused, the trust
    region updated, the iteration recorded."""
    opt, x, c = ctx.opt, st.x, st.c
    st.it += 1
    g = ctx.sf * ctx.problem.gradient(x)
    # each QP's objective is scaled to ||g||_inf = 1 (kappa): its solution is unchanged, but
    # the QP solver's absolute tolerances then resolve the small objective near the optimum
    kappa = float(np.clip(1.0 / max(float(np.max(np.abs(g))), 1e-300), 1e-3, 1e6))
    qp = QPData(
        kappa * st.h_diag,
        kappa * g,
        st.jac,
        c,
        np.maximum(ctx.lo - x, -st.delta),
        np.minimum(ctx.hi - x, st.delta),
        kappa * st.rho,
    )
    t0 = time.perf_counter()
    if isinstance(st.qp_solver, CvxpyQP) and not st.qp_solver.matches(st.jac):
        st.qp_solver = CvxpyQP(st.jac, opt.qp_tol)  # the Jacobian's pattern changed: rebuild
        st.qp_time += time.perf_counter() - t0  # counted as QP time
    sol = st.solve_qp(qp)
    if not sol.ok:
        return (
            SolverStatus.NUMERICAL_FAILURE,
            f"A QP subproblem failed ({sol.status}; {_kkt_text(st.report)}).",
        )
    d = sol.d
    model = 0.5 * float(st.h_diag @ d**2) + float(g @ d)
    t_norm = float(np.sum(sol.t_plus + sol.t_minus))
    c_norm = float(np.sum(np.abs(c)))
    pred = -model + st.rho * (c_norm - t_norm)
    phi = st.f + st.rho * c_norm
    step = float(np.max(np.abs(d))) if d.size else 0.0
    if step <= 1e-15 * (1.0 + float(np.max(np.abs(x)))) or pred < -1e-12 * max(1.0, abs(phi)):
        st.lam = sol.lam / kappa
        return _zero_step(ctx, st, pred, phi)
    x_try, f_try, c_try, ratio, accepted, sol = _try_step(ctx, st, qp, sol, pred, phi)
    f_prev = st.f
    if accepted:
        st.x, st.f, st.c = x_try, f_try, c_try
        st.x_changed = True
        st.lam = sol.lam / kappa
        # exact-penalty condition rho > ||lam||_inf (scaled) [NW06, Thm. 17.3]
        st.rho = max(st.rho, 2.0 * float(np.max(np.abs(st.lam))) if st.lam.size else st.rho)
        st.jac = ctx.jacobian(st.x)
        grew = ratio > 0.75 and step >= 0.99 * st.delta
        if grew:
            st.delta = min(2.0 * st.delta, opt.delta_max)
        slow = abs(f_prev - st.f) < opt.crawl_rel * max(abs(f_prev), 1e-300) and not grew
        st.crawl = st.crawl + 1 if slow else 0
        if st.crawl >= opt.crawl_after and opt.curvature == "auto" and not st.curvature:
            _restart_with_curvature(ctx, st)
        st.h_diag = _model_hessian(ctx, st.x, st.lam, st.curvature)
    if ratio < 0.25:
        st.delta = 0.25 * min(st.delta, step)
    rec = SCPIteration(
        st.it,
        st.f / ctx.sf,
        ctx.infeasibility(st.c),
        st.delta,
        float(ratio),
        bool(accepted),
        time.perf_counter() - t0,
    )
    st.history.append(rec)
    if callback is not None:
        callback(rec)
    if st.delta < opt.delta_min:
        st.report = ctx.kkt_at(st.x, st.c) if st.x_changed else st.report
        if st.report is not None and st.report.satisfied(opt.tol):
            return None  # the last accepted step converged: the test at the top says so
        return (
            SolverStatus.STALLED,
            f"The trust region fell below {opt.delta_min:g} before the shared KKT check was "
            f"met ({_kkt_text(st.report)}, tol = {opt.tol:g}): the method stalled.",
        )
    return None


def _model_hessian(ctx: _Context, x: FloatArray, lam: FloatArray, curvature: bool) -> FloatArray:
    """The QP model's diagonal Hessian (scaled units): eq. (1)'s own, plus, with
    ``curvature``, the positive part of the diagonal of the equalities' curvature
    sum lam_i cs_i grad^2 c_i at the last QP's multipliers ``lam`` (scaled): a convex stand-in
    for the Lagrangian's Hessian (any positive semidefinite model Hessian keeps Sl1QP globally
    convergent [NW06, sec. 18.5]). Where eq. (1) rewards losses (a park over its request) the
    optimum is set by the power flow's curvature, which a model without it sees only through
    the trust region (measured: a crawl of 1e-4 per iteration at a radius of 1e-4)."""
    h = objective_hessian_diagonal(ctx.problem, x, ctx.sf)
    if not curvature or not lam.size or not np.any(lam):
        return h
    w = ctx.problem.lagrangian_hessian(x, 0.0, ctx.cs * lam, np.zeros(ctx.problem.m_ineq))
    extra = np.maximum(np.asarray(sp.csr_matrix(w).diagonal(), dtype=float), 0.0)
    return np.asarray(h + np.where(np.isfinite(extra), extra, 0.0), dtype=float)


def _restart_with_curvature(ctx: _Context, st: _State) -> None:
    """A linear crawl (``crawl_after`` accepted steps in a row, each lowering the objective by
    less than ``crawl_rel``, the trust region held small by the model's missing curvature):
    start again from the starting point with the curvature in the model. Measured on the ROWP,
    400 MW / -150 MVAr, 8 MW per turbine, case b: without it SCP lowered eq. (1) by ~1e-4 per
    iteration at a radius of 1e-4 and met its 200-iteration limit; from the crawl's point the
    model with curvature made no progress either (its steps raised the l1 merit), while from
    the start it converges in 14 iterations."""
    assert st.x_start is not None
    st.curvature, st.switches, st.crawl = True, st.switches + 1, 0
    st.x = st.x_start.copy()
    st.f, st.c = ctx.evaluate(st.x)
    st.jac = ctx.jacobian(st.x)
    st.delta, st.rho = ctx.opt.delta_init, ctx.opt.rho
    st.lam = np.zeros_like(st.lam)
    st.x_changed = True


def _switch_model(ctx: _Context, st: _State) -> bool:
    """Under ``curvature="auto"``, a stall with one QP model is retried once with the other
    from the same point (trust region reset); False when there is nothing left to try."""
    if ctx.opt.curvature != "auto" or st.switches >= 2:
        return False
    st.curvature = not st.curvature
    st.switches += 1
    st.crawl = 0
    st.delta = ctx.opt.delta_init
    st.h_diag = _model_hessian(ctx, st.x, st.lam, st.curvature)
    return True


def _zero_step(ctx: _Context, st: _State, pred: float = 0.0, phi: float = 0.0) -> _Stop:
    """The QP's step is zero (or predicts an increase of the merit function): x is a stationary
    point of the QP model, and the KKT check did not pass: say so, never "optimal", with the
    figures that say why (the residuals, the predicted change against the merit function)."""
    feas = ctx.infeasibility(st.c)
    if feas > max(1e-8, ctx.opt.tol):
        return (
            SolverStatus.LOCALLY_INFEASIBLE,
            f"The linearised constraints cannot be met near this point (||c||_inf = {feas:.1e}).",
        )
    rep = st.report
    parts = (
        ""
        if rep is None
        else f"feasibility {rep.feasibility:.1e}, stationarity {rep.stationarity:.1e}, "
        f"complementarity {rep.complementarity:.1e}; "
    )
    why = (
        f"the QP's predicted decrease of the l1 merit function is {pred:.1e} against its value "
        f"{phi:.3e} (penalty {st.rho:.1e}), i.e. below what the QP solver resolves: SCP's "
        "convex model cannot reach the tolerance here"
        if pred < 0
        else "its step is zero"
    )
    return (
        SolverStatus.STALLED,
        "The method stalled: its model predicts no further decrease, but the "
        f"shared KKT check is not met ({_kkt_text(st.report)}, tol = {ctx.opt.tol:g}; "
        f"{parts}{why}).",
    )


def _try_step(
    ctx: _Context, st: _State, qp: QPData, sol: QPSolution, pred: float, phi: float
) -> tuple[FloatArray, float, FloatArray, float, bool, QPSolution]:
    """The trial point x + d and the merit test (actual / predicted decrease of phi >= eta),
    with a second-order correction when the test rejects it; the trial point, its objective
    and equalities, the ratio, whether it is accepted and the QP solution that gave it."""
    opt, x, d, rho = ctx.opt, st.x, sol.d, st.rho
    # below this the merit function's change is round-off and the ratio means nothing
    roundoff = ROUNDOFF * max(1.0, abs(phi))
    x_try = _snap(np.clip(x + d, ctx.lo, ctx.hi), ctx.lo, ctx.hi, opt.snap_tol)
    f_try, c_try = ctx.evaluate(x_try)
    ared = phi - (f_try + rho * float(np.sum(np.abs(c_try))))
    ratio = ared / pred if pred > 0 else 0.0
    accepted = ratio >= opt.eta
    if not accepted and pred <= roundoff and ared >= -roundoff:
        # predicted and actual change both at round-off level (near the optimum of a small
        # objective): the merit test cannot judge the step; take it, the KKT check at the
        # next iterate judges the point [cf. WB06, sec. 3.9: round-off-level changes]
        accepted, ratio = True, 1.0
    if not accepted:
        # second-order correction [NW06, sec. 18.5 / 15.6]: re-solve with the constraints
        # linearised through c(x + d), which removes the curvature error of the step that
        # the merit function punished (the Maratos effect near the solution)
        qp2 = QPData(qp.h_diag, qp.g, st.jac, c_try - st.jac @ d, qp.d_lo, qp.d_hi, qp.rho)
        sol2 = st.solve_qp(qp2)
        if sol2.ok:
            x_soc = _snap(np.clip(x + sol2.d, ctx.lo, ctx.hi), ctx.lo, ctx.hi, opt.snap_tol)
            f_soc, c_soc = ctx.evaluate(x_soc)
            ared2 = phi - (f_soc + rho * float(np.sum(np.abs(c_soc))))
            if ared2 / pred >= opt.eta:
                return x_soc, f_soc, c_soc, ared2 / pred, True, sol2
    return x_try, f_try, c_try, ratio, accepted, sol


def _kkt_text(report: KKTReport | None) -> str:
    if report is None:
        return "KKT check not reached: the point is not feasible to the tolerance"
    return f"shared KKT check {report.worst:.1e}"


def _polish(
    problem: NonlinearProgram,
    x: FloatArray,
    report: KKTReport,
    lo: FloatArray,
    hi: FloatArray,
    kkt_at: Callable[[FloatArray, FloatArray], KKTReport | None],
    steps: int,
) -> tuple[FloatArray, KKTReport] | None:
    """Newton's method on the KKT conditions with the active bounds of ``report`` held fixed
    (an EQP phase [NW06, sec. 18.2]; cf. OSQP's solution polishing).

    SCP's model has no constraint curvature, so it converges linearly and, near the optimum,
    its merit test drowns in the QP solver's tolerance. With the active set it has found, a
    few Newton steps on [W J_F^T; J_F 0] (W the Lagrangian's Hessian, the multipliers of the
    shared checker) converge quadratically. A polished point is kept only if it stays within
    the bounds and its shared KKT measure is smaller; else None.
    """
    at_lo = report.z_lower > 0
    at_hi = report.z_upper > 0
    x = x.copy()
    best: tuple[FloatArray, KKTReport] | None = None
    best_worst = report.worst
    lam = report.lam_eq
    m = problem.m_eq
    for _ in range(steps):
        x[at_lo], x[at_hi] = lo[at_lo], hi[at_hi]
        free = np.flatnonzero(~(at_lo | at_hi))
        g = problem.gradient(x)
        jac = sp.csc_matrix(problem.eq_jacobian(x))[:, free]
        w = sp.csc_matrix(problem.lagrangian_hessian(x, 1.0, lam, np.zeros(problem.m_ineq)))
        w = w[free][:, free]
        k = sp.bmat([[w, jac.T], [jac, None]], format="csc")
        rhs = -np.concatenate([g[free] + jac.T @ lam, problem.eq_constraints(x)])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                step = spla.splu(k).solve(rhs)
        except RuntimeError:  # singular KKT matrix: no Newton step
            return best
        if not np.all(np.isfinite(step)):
            return best
        x_new = x.copy()
        x_new[free] += step[: free.size]
        lam = lam + step[free.size : free.size + m]
        below, above = x_new < lo, x_new > hi
        if below.any() or above.any():
            # a bound the step crosses joins the active set (an active-set step), and the
            # Newton step is taken again from x with it held
            at_lo |= below
            at_hi |= above
            continue
        x = x_new
        rep = kkt_at(x, problem.eq_constraints(x))
        if rep is None or rep.worst >= best_worst:
            if best is not None:
                return best
            continue
        best, best_worst = (x.copy(), rep), rep.worst
    return best


def _snap(x: FloatArray, lo: FloatArray, hi: FloatArray, tol: float) -> FloatArray:
    """Variables within ``tol`` (relative to max(1, |bound|)) of a bound put on it.

    The QP solver (an interior point method: Clarabel, PIQP) leaves a variable whose bound is
    active a few 1e-10 inside it; the KKT check then sees slack * z there. SCP's iterate is a
    primal point of its own choosing, so it takes the bound the QP meant.
    """
    with np.errstate(invalid="ignore"):
        near_l = np.isfinite(lo) & (x - lo <= tol * np.maximum(1.0, np.abs(lo)))
        near_u = np.isfinite(hi) & (hi - x <= tol * np.maximum(1.0, np.abs(hi)))
    out = np.where(near_l, lo, x)
    return np.where(near_u & ~near_l, hi, out)


def _result(
    status: SolverStatus,
    message: str,
    problem: NonlinearProgram,
    x: FloatArray,
    lam: FloatArray,
    it: int,
    qp_solves: int,
    qp_time: float,
    t_start: float,
    build_time: float,
    history: list[SCPIteration],
    backend: str,
    kkt: KKTReport | None = None,
) -> SCPResult:
    from windcli.core.status import TERMINATION_MESSAGES

    return SCPResult(
        status=status,
        message=message or TERMINATION_MESSAGES[status],
        x=x,
        objective=problem.objective(x),
        lam_eq=lam,
        iterations=it,
        qp_solves=qp_solves,
        qp_time_s=qp_time,
        solve_time_s=time.perf_counter() - t_start,
        build_time_s=build_time,
        history=tuple(history),
        backend=backend,
        kkt=kkt,
    )

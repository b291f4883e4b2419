"""Our primal-dual predictor-corrector interior point method for sparse nonlinear programs.

The paper solves its dispatch with "a predictor-corrector primal-dual interior point algorithm"
[10]; this is our implementation, for the generic problem of :mod:`windcli.optimize.nlp`.

Method (references at the end):

* Slacks s > 0 turn h(x) <= 0 into h(x) + s = 0; bounds on x are kept strictly interior.
* Each iteration linearises the perturbed KKT conditions and eliminates the bound and slack
  duals, leaving the symmetric quasi-definite augmented system [Wu94, TQ98]

      [ W + Sigma + dw I     J^T   ] [dx  ]     [ -r_d' ]
      [ J                  -dc I   ] [dlam]  =  [ -c    ]

  with Sigma = Z_l/(X-L) + Z_u/(U-X) + J_h^T (N/S) J_h. It is factorised once per iteration by
  SuperLU (scipy.sparse.linalg.splu) with diagonal pivots on a fill-reducing symmetric ordering
  computed at the first iteration and reused after ("symbolic reuse"). With diagonal pivots the
  factor is L D L^T, so the signs of U's diagonal give the inertia; dc > 0 (tiny) makes the matrix
  quasi-definite so that any symmetric ordering is admissible [Van95], and iterative refinement on
  the unregularised system removes the error dc introduces.
* Inertia correction [WB06, sec. 3.1]: when the factor does not have n positive and m negative
  pivots (W indefinite on the null space of J), dw is raised until it does.
* Mehrotra predictor-corrector [Meh92, TQ98]: an affine step (sigma = 0) gives mu_aff; the
  centring parameter is sigma = (mu_aff/mu)^3, safeguarded; the corrector adds the second-order
  term dX_aff dZ_aff to the complementarity right-hand side. Both solves use one factorisation.
* Fraction-to-boundary rule with separate primal and dual step lengths, tau = max(0.99, 1 - mu).
* Globalisation: a filter line search on (||c||_1, f) with the switching condition and the
  Armijo rule on the barrier function [WB06, sec. 2.3], one second-order correction when the full
  step is rejected (Maratos effect), round-off-level changes counted as no change.
* Safeguards for nonconvex regions: a failed line search first repeats the iteration with a
  stronger primal regularisation, then switches from predictor-corrector to monotone
  (Fiacco-McCormick) barrier updates [WB06, sec. 2.1]; the barrier target has a floor at
  1e-5 * tol (relative) and the bound duals are kept within [mu/(1e10 s), 1e10 mu/s].
* Restoration phase [WB06, sec. 3.3] (module restoration): when the line search fails after
  those safeguards, or the infeasibility stalls while the multipliers diverge, the method
  minimises the scaled infeasibility (least squares, Gauss-Newton) over the bounds, and either
  resumes where the main filter accepts the point or reports ``locally_infeasible`` at a point of
  least infeasibility.
* Warm start from a previous primal-dual solution (:class:`WarmStart`): first an active-set
  phase (module active_set: Newton's method on the KKT conditions with the bounds the warm
  start says are active held fixed, kept only if it passes this method's stopping test), else
  the point moved onto the central path at a barrier parameter set by its KKT error for the new
  problem, with an automatic cold restart when it fails.
* Small KKT systems (``dense_threshold``) are factorised dense (LAPACK Bunch-Kaufman), larger
  ones sparse (SuperLU) (module kkt_system). The parts of an iteration are modules of their
  own: kkt_system (the augmented system, the inertia correction), state (the iterate, its
  measures, the Newton direction, the step bounds), mehrotra (the barrier target), filter (the
  line search); their rules (sigma, the mu updates, tau, the filter's tests, the
  regularisation sequence, the stall test) are in rules, shared with the batched method
  (module batched); the options and results in interface. ``_solve`` is a short loop of named
  steps over the run's state ``_Run``.
* Automatic scaling [WB06, sec. 3.8]: the objective by 1/||grad f(x0)||_inf and each constraint
  row by 1/||grad c_i(x0)||_inf (both within [1e-6, 1e6]); all tests and reports are unscaled
  back where stated. A problem may declare variable scales d (its ``variable_scale``, IPOPT's
  user scaling): the method then runs in x~ = d x (:func:`_solve_scaled`), its stopping test
  and its answer in x.
* Stopping (relative, after MATPOWER MIPS [ZM]): feasibility ||c||_inf/(1 + ||x||_inf), stationarity
  ||grad L||_inf / (1 + ||(lam, nu, z)||_inf), complementarity sum(slack*z)/(1 + ||x||_inf), all in
  scaled units, below ``tol`` (1e-10 by default).

References
----------
[Meh92] S. Mehrotra, "On the implementation of a primal-dual interior point method", SIAM J.
        Optim. 2(4), 1992.
[Wu94]  Y.-C. Wu, A. S. Debs, R. E. Marsten, "A direct nonlinear predictor-corrector primal-dual
        interior point algorithm for optimal power flows", IEEE Trans. Power Syst. 9(2), 1994.
[TQ98]  G. L. Torres, V. H. Quintana, "An interior-point method for nonlinear optimal power flow
        using voltage rectangular coordinates", IEEE Trans. Power Syst. 13(4), 1998.
[Van95] R. J. Vanderbei, "Symmetric quasidefinite matrices", SIAM J. Optim. 5(1), 1995.
[WB06]  A. Waechter, L. T. Biegler, "On the implementation of an interior-point filter line-search
        algorithm for large-scale nonlinear programming", Math. Program. 106, 2006.
[NW06]  J. Nocedal, S. J. Wright, Numerical Optimization, 2nd ed., Springer, 2006.
[ZM]    R. D. Zimmerman, H. Wang, "MATPOWER Interior Point Solver (MIPS) User's Manual".
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.pattern import with_data
from windcli.core.status import TERMINATION_MESSAGES, SolverStatus
from windcli.core.types import FloatArray, IntArray
from windcli.optimize.ipm.filter import (
    Filter,
    LineSearchResult,
    filter_line_search,
    infeasibility,
    reference_point,
)
from windcli.optimize.ipm.interface import DEFAULT_OPTIONS, IPMOptions, IPMResult, WarmStart
from windcli.optimize.ipm.kkt_system import (
    DenseKKTSystem,
    Factorisable,
    KKTSystem,
    as_csr,
    correct_inertia,
)
from windcli.optimize.ipm.mehrotra import Target, affine_rhs, mehrotra_target, monotone_target
from windcli.optimize.ipm.restoration import FeasibilityProblem
from windcli.optimize.ipm.rules import (
    barrier_floor,
    barrier_stationarity,
    boosted,
    boundary_fraction,
    converged,
    dual_safeguard,
    enters_monotone,
    filter_reset_due,
    infeasibility_limits,
    lowered_delta_c,
    mean_complementarity,
    monotone_restart,
    monotone_start,
    relaxed_boost,
    stalled,
    step_misses_linearisation,
    warm_barrier,
    warm_bound_dual,
    warm_dual,
    warm_slack,
)
from windcli.optimize.ipm.serial_ldl import LDLKKTSystem, sparse_path
from windcli.optimize.ipm.state import (
    Direction,
    Frame,
    Iterate,
    Measures,
    max_steps,
    measures,
    newton_direction,
    nnz_rows,
    relaxed_bounds,
    rmatvec,
)
from windcli.optimize.nlp import NonlinearProgram
from windcli.optimize.records import IterationRecord, Residuals
from windcli.optimize.scaling import (
    Scaling,
    VariableScaled,
    declared_scale,
    interior_point,
    scaling_at,
)


def solve_ipm(
    problem: NonlinearProgram,
    options: IPMOptions | None = None,
    x0: FloatArray | None = None,
    callback: Callable[[IterationRecord], None] | None = None,
    warm_start: WarmStart | None = None,
) -> IPMResult:
    """Solve ``problem`` with the primal-dual predictor-corrector interior point method.

    Parameters
    ----------
    problem : NonlinearProgram
        Functions and sparse derivatives of the NLP.
    options : IPMOptions, optional
    x0 : array, optional
        Starting point (``problem.initial_point()`` by default); pushed into the bounds' interior.
        With ``warm_start`` it is only where the scaling is computed (as a cold start would).
    callback : callable, optional
        Called with each :class:`IterationRecord`.
    warm_start : WarmStart, optional
        A previous primal-dual solution (of a neighbouring problem) to start from, with the
        safeguards of docs/ipm.md. Without general inequalities, and unless
        ``warm_active_set`` is off, an active-set phase (module active_set) is tried first
        (``result.warm_start`` says ``"active_set"`` when it is accepted). When the interior
        point warm start does not converge within ``warm_max_iter`` iterations, the method
        restarts cold (``result.warm_start`` says ``"restarted"``).

    Returns
    -------
    IPMResult
    """
    opt = options or DEFAULT_OPTIONS
    d = declared_scale(problem)
    if d is not None:
        return _solve_scaled(VariableScaled(problem, d), opt, x0, callback, warm_start)
    res = _solve_ipm(problem, opt, x0, callback, warm_start)
    if not opt.polish:
        return res
    from windcli.optimize.ipm.polish import polish_result

    return polish_result(problem, res, opt)


def _solve_scaled(
    scaled: VariableScaled,
    opt: IPMOptions,
    x0: FloatArray | None,
    callback: Callable[[IterationRecord], None] | None,
    warm_start: WarmStart | None,
) -> IPMResult:
    """:func:`solve_ipm` on a problem that declares variable scales (docs/ipm.md, "Variable
    scaling" [WB06, sec. 3.8]): the method (the start and its bound push, z_init, delta_w, the
    warm start's phases, the restoration) on the problem in x~ = d x, with its stopping test
    in the problem's variables (state.measures); the point and the bound multipliers mapped
    back (x = x~ / d, z = d z~; the rows' multipliers are the problem's), then the polish in
    the problem's variables (its active-bound test z > slack is not invariant to d)."""
    d = scaled.d
    if warm_start is not None:
        warm_start = replace(
            warm_start,
            x=scaled.scaled(warm_start.x),
            z_lower=np.asarray(warm_start.z_lower, dtype=float) / d,
            z_upper=np.asarray(warm_start.z_upper, dtype=float) / d,
        )
    xs0 = None if x0 is None else scaled.scaled(x0)
    res = _solve_ipm(scaled, opt, xs0, callback, warm_start)
    res = replace(res, x=scaled.unscaled(res.x), z_lower=d * res.z_lower, z_upper=d * res.z_upper)
    if not opt.polish:
        return res
    from windcli.optimize.ipm.polish import polish_result

    return polish_result(scaled.problem, res, opt)


def _solve_ipm(
    problem: NonlinearProgram,
    opt: IPMOptions,
    x0: FloatArray | None,
    callback: Callable[[IterationRecord], None] | None,
    warm_start: WarmStart | None,
) -> IPMResult:
    """:func:`solve_ipm` before the polish: the cold solve, or the warm start's phases."""
    if warm_start is None:
        return _solve(problem, opt, x0, callback)
    t0 = time.perf_counter()
    spent = 0  # Newton steps of an active-set phase that was not accepted
    if opt.warm_active_set and problem.m_ineq == 0:
        from windcli.optimize.ipm.active_set import solve_active_set

        phase = solve_active_set(problem, opt, x0, warm_start, callback)
        if phase.result is not None:
            return phase.result
        spent = phase.iterations
        if opt.warm_active_set_fallback == "cold":
            cold = _solve(problem, opt, x0, callback)
            return replace(
                cold,
                warm_start="restarted",
                warm_iterations_discarded=spent,
                solve_time_s=time.perf_counter() - t0,
            )
    warm_opt = replace(opt, max_iter=min(opt.max_iter, opt.warm_max_iter))
    res = _solve(problem, warm_opt, x0, callback, warm=warm_start)
    if res.status is SolverStatus.OPTIMAL:
        if not spent:
            return replace(res, warm_start="used")
        return replace(
            res,
            warm_start="used",
            warm_iterations_discarded=spent,
            solve_time_s=time.perf_counter() - t0,
        )
    cold = _solve(problem, opt, x0, callback)
    return replace(
        cold,
        warm_start="restarted",
        warm_iterations_discarded=spent + res.iterations,
        solve_time_s=time.perf_counter() - t0,
    )


@functools.lru_cache(maxsize=16)
def _empty_csr(rows: int, cols: int) -> sp.csr_matrix:
    """An all-zero CSR matrix, shared (read only: nothing writes to it; a scipy construction
    is ~40 us, twice per solve before)."""
    return sp.csr_matrix((rows, cols))


_NO_H = np.zeros(0)  # h without inequalities, and the fields not yet set (never written to)


def _solve(
    problem: NonlinearProgram,
    opt: IPMOptions,
    x0: FloatArray | None,
    callback: Callable[[IterationRecord], None] | None,
    warm: WarmStart | None = None,
    stop: Callable[[FloatArray], bool] | None = None,
    phase: str = "main",
) -> IPMResult:
    """One run of the method. ``stop(x)``, called after each iteration, ends the run (the
    restoration phase's return test); a run with ``stop`` has no restoration of its own.

    The loop of named steps over the run's state (:class:`_Run`): measure the point and test
    for a stop; form and factorise the KKT matrix with the inertia correction; the barrier
    target and the Newton direction; the step bounds and the filter line search; on a failed
    search the safeguards (stronger regularisation, monotone mode, restoration), else the step.
    """
    run = _start(problem, opt, x0, callback, warm, stop, phase)
    while True:
        st, me = _measure(run)
        if _stop_test(run, me):
            break
        run.it += 1
        wt, sig = _kkt_matrix(run, st)
        redo = (run.delta_w_last, run.mu_bar)  # what this iteration's direction may change
        inertia = correct_inertia(
            run.kkt,
            wt,
            run.jc,
            sig,
            run.delta_w_boost,
            run.delta_w_last,
            opt.delta_w_init,
            opt.delta_w_max,
        )
        if not inertia.ok:
            run.status = SolverStatus.NUMERICAL_FAILURE
            run.message = "The KKT matrix could not be made to have the right inertia."
            break
        if inertia.corrected:
            run.delta_w_last = inertia.delta_w
        # floor: mu is not driven far below what the stopping test needs (mu at 1e-26 makes
        # Sigma = Z/S explode and the last steps fail) [WB06, mu_min]
        mu_min = barrier_floor(me.xnorm, run.fr.n_comp, opt.mu_min_factor, opt.tol)
        if opt.nonconvex_monotone and enters_monotone(run.monotone, inertia.corrected):
            # a nonconvex region: the monotone mode from here, at the current mu (rules.py)
            run.monotone = True
            run.mu_bar = monotone_start(me.mu, mu_min)
            run.filter_.clear()
        tgt = _barrier_target(run, st, me, mu_min)
        d = newton_direction(run.fr, st, run.kkt, me.rd, tgt.r_l, tgt.r_u, tgt.r_s, tgt.r_bounded)
        if opt.lower_delta_c and run.fr.m and _lower_delta_c(run, st, d, me, inertia.delta_w):
            # the step was the dual regularisation's: this iteration again, on the new system
            run.it -= 1
            run.delta_w_last, run.mu_bar = redo
            continue
        tau = boundary_fraction(me.mu, opt.tau_min)
        ap_max, ad_max = max_steps(run.fr, st, d, tau)
        ls, theta0 = _line_search(run, st, d, max(tgt.target, 0.0), tau, ap_max)
        stalled, can_restore = _stall_test(run, me.feas, theta0)
        if not ls.accepted or stalled:
            if _recover(run, me, inertia.delta_w, mu_min, theta0, stalled, can_restore):
                continue
            break
        _take_step(run, st, d, ls, ad_max, theta0)
        _record(run, me, tgt.sigma, ls, ad_max, inertia.delta_w)
        if _stop_after_step(run, me.feas, ls.alpha):
            break
    return _finish(run, st, me)


@dataclass(slots=True)
class _Run:
    """The state of one run of :func:`_solve`: what is fixed for the run (the problem, its
    relaxed bounds and scaling, the KKT solver) and what the iterations change (the scaled
    primal-dual point with its functions and derivatives, and the safeguards' state)."""

    problem: NonlinearProgram
    opt: IPMOptions
    callback: Callable[[IterationRecord], None] | None
    stop: Callable[[FloatArray], bool] | None
    phase: str
    t_start: float
    lo: FloatArray  #: relaxed bounds [WB06, sec. 3.5]
    hi: FloatArray
    obj_scale: float
    c_scale: FloatArray
    h_scale: FloatArray
    fr: Frame
    kkt: KKTSystem | DenseKKTSystem | LDLKKTSystem
    # the point (scaled); sl, su are state, updated with the steps rather than recomputed as
    # x - lo, so that they stay positive in floating point far below the resolution of x
    x: FloatArray
    s: FloatArray
    sl: FloatArray
    su: FloatArray
    lam: FloatArray
    nu: FloatArray
    zl: FloatArray
    zu: FloatArray
    f: float
    c: FloatArray
    h: FloatArray
    g: FloatArray
    jc: sp.csr_matrix = field(default_factory=lambda: _empty_csr(0, 0))
    jh: sp.csr_matrix = field(default_factory=lambda: _empty_csr(0, 0))
    wt: sp.csr_matrix = field(default_factory=lambda: _empty_csr(0, 0))  #: W + J_h^T N/S J_h
    # the safeguards
    history: list[IterationRecord] = field(default_factory=list)
    filter_: Filter = field(default_factory=Filter)
    delta_w_last: float = 0.0
    delta_w_boost: float = 0.0  #: extra primal regularisation after a failed line search
    boosts: int = 0
    #: predictor-corrector until its safeguard switches to monotone mode (or monotone from the
    #: start: the restoration phase)
    monotone: bool = False
    mu_bar: float = 0.0  #: < 0: set from the first iterate's mu
    theta_max: float | None = None
    theta_min: float = 0.0
    theta_log: list[float] = field(default_factory=list)  #: theta per iteration (stall test)
    small_steps: int = 0
    restorations: int = 0
    #: the times delta_c was lowered (_lower_delta_c), the factorisations of the systems
    #: left behind
    delta_c_lowered: int = 0
    factorisations: int = 0
    filter_rejections: int = 0  #: successive iterations whose full step the filter rejected
    filter_resets: int = 0
    resto_iterations: int = 0
    infeasible_point: IPMResult | None = None
    status: SolverStatus = SolverStatus.ITERATION_LIMIT
    message: str = ""
    it: int = 0
    # what the last step computed for the next iteration (see _take_step)
    joined: tuple[FloatArray, ...] | None = None
    logs_at: tuple[FloatArray, float] | None = None
    theta_at: tuple[FloatArray, float] | None = None
    eq_rows: list[FloatArray | None] = field(default_factory=lambda: [None, None])

    def evaluate(self, x: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        """Scaled f, c and h at x."""
        problem = self.problem
        f = self.obj_scale * problem.objective(x)
        c = self.c_scale * problem.eq_constraints(x)
        h = self.h_scale * problem.ineq_constraints(x) if self.fr.p else _NO_H
        return f, c, h

    def scale_eq(self, a: sp.spmatrix) -> sp.csr_matrix:
        """_scale_rows(a, c_scale), with c_scale gathered per stored entry once per pattern."""
        a = as_csr(a)
        eq_rows = self.eq_rows
        if eq_rows[0] is not a.indptr:
            eq_rows[0], eq_rows[1] = a.indptr, self.c_scale[nnz_rows(a)]
        scale = eq_rows[1]
        assert scale is not None
        return with_data(a, a.data * scale)

    def derivatives(self, x: FloatArray) -> tuple[FloatArray, sp.csr_matrix, sp.csr_matrix]:
        """Scaled gradient and Jacobians at x."""
        problem = self.problem
        g = self.obj_scale * problem.gradient(x)
        jc = self.scale_eq(problem.eq_jacobian(x))
        jh = (
            _scale_rows(problem.ineq_jacobian(x), self.h_scale)
            if self.fr.p
            else _empty_csr(0, self.fr.n)
        )
        return g, jc, jh

    def iterate(self) -> Iterate:
        return Iterate(
            self.x,
            self.s,
            self.sl,
            self.su,
            self.lam,
            self.nu,
            self.zl,
            self.zu,
            self.f,
            self.c,
            self.h,
            self.g,
            self.jc,
            self.jh,
        )


def _start(
    problem: NonlinearProgram,
    opt: IPMOptions,
    x0: FloatArray | None,
    callback: Callable[[IterationRecord], None] | None,
    warm: WarmStart | None,
    stop: Callable[[FloatArray], bool] | None,
    phase: str,
) -> _Run:
    """The run's state at its first point: interior [WB06, (3.6)-(3.7)], scaled by the
    derivatives at the cold start, with the warm start's duals and its move onto the central
    path where one is given."""
    t_start = time.perf_counter()
    n, m, p = problem.n, problem.m_eq, problem.m_ineq
    lo = np.asarray(problem.x_lower, dtype=float)
    hi = np.asarray(problem.x_upper, dtype=float)
    lo, hi = relaxed_bounds(lo, hi, opt.bound_relax)
    il = np.flatnonzero(np.isfinite(lo))
    iu = np.flatnonzero(np.isfinite(hi))
    x_cold = interior_point(
        problem,
        problem.initial_point() if x0 is None else x0,
        opt.bound_push,
        opt.bound_frac,
    )
    # a warm start is scaled as the cold start would be, so that both stop at the same test
    g_cold: FloatArray | None = None
    jac_cold: sp.spmatrix | None = None
    if opt.scale:
        scaling, g_cold, jac_cold = scaling_at(problem, x_cold)
    else:
        scaling = Scaling.identity(m, p)
    if warm is None:
        x = x_cold
    else:
        x = interior_point(problem, warm.x, opt.warm_bound_push, opt.warm_bound_push)
    kkt = _kkt_system(n, m, opt, opt.delta_c)
    # a problem in scaled variables is measured in its own (state.measures)
    fr = Frame(n, m, p, il, iu, problem.d if isinstance(problem, VariableScaled) else None)
    run = _Run(
        problem,
        opt,
        callback,
        stop,
        phase,
        t_start,
        lo,
        hi,
        scaling.objective,
        scaling.eq,
        scaling.ineq,
        fr,
        kkt,
        x,
        *(_NO_H,) * 7,
        0.0,
        _NO_H,
        _NO_H,
        _NO_H,
    )  # fmt: skip  (s, sl, su, lam, nu, zl, zu; f, c, h, g: set below)
    run.monotone = opt.monotone
    run.mu_bar = -1.0 if opt.monotone else 0.0
    run.wt = _empty_csr(n, n)
    run.f, run.c, run.h = run.evaluate(x)
    push_s = opt.bound_push if warm is None else opt.warm_bound_push
    run.s = np.maximum(-run.h, push_s) if p else np.zeros(0)  # slack for h(x) + s = 0
    run.sl = x[il] - lo[il]
    run.su = hi[iu] - x[iu]
    run.lam = np.zeros(m)
    run.nu = np.full(p, opt.z_init)
    run.zl = np.full(il.size, opt.z_init)
    run.zu = np.full(iu.size, opt.z_init)
    if warm is not None:
        run.lam, run.zl, run.zu, run.nu = _warm_duals(warm, opt, scaling, il, iu, run.s.size)
    if x is x_cold and g_cold is not None and jac_cold is not None:
        # the scaling's own gradient and Jacobian at this very point (the same numbers as
        # derivatives(x) would compute again)
        run.g = run.obj_scale * g_cold
        run.jc = run.scale_eq(jac_cold)
        run.jh = _scale_rows(problem.ineq_jacobian(x), run.h_scale) if p else _empty_csr(0, n)
    else:
        run.g, run.jc, run.jh = run.derivatives(x)
    if warm is not None and fr.n_comp:
        _warm_to_central_path(run)
    return run


def _kkt_system(
    n: int, m: int, opt: IPMOptions, delta_c: float
) -> KKTSystem | DenseKKTSystem | LDLKKTSystem:
    """The augmented system with dual regularisation ``delta_c``: dense (LAPACK) below
    dense_threshold rows, sparse above (our L D L^T of the batched driver, or SuperLU:
    IPMOptions.sparse_kkt)."""
    if n + m <= opt.dense_threshold:
        return DenseKKTSystem(n, m, delta_c, opt.refine_steps)
    if sparse_path(opt.sparse_kkt) == "ldl":
        return LDLKKTSystem(n, m, delta_c, opt.refine_steps)
    return KKTSystem(n, m, delta_c, opt.refine_steps)


def _warm_to_central_path(run: _Run) -> None:
    """Move the warm start onto the central path at the barrier parameter its KKT error for
    this problem asks for (docs/ipm.md, "Warm start")."""
    opt, fr, lo, hi = run.opt, run.fr, run.lo, run.hi
    il, iu, p = fr.il, fr.iu, fr.p
    lam, nu, zl, zu, sl, su, x = run.lam, run.nu, run.zl, run.zu, run.sl, run.su, run.x
    rd0 = run.g + rmatvec(run.jc, lam) + (rmatvec(run.jh, nu) if p else 0.0)
    rd0[il] -= zl
    rd0[iu] += zu
    dn0 = max([float(np.max(np.abs(a))) for a in (lam, nu, zl, zu) if a.size] or [0.0])
    xn0 = float(np.max(np.abs(x))) if fr.n else 0.0
    err0 = max(
        float(np.max(np.abs(run.c), initial=0.0)) / (1.0 + xn0),
        float(np.max(np.abs(rd0), initial=0.0)) / (1.0 + dn0),
    )
    mu_w = warm_barrier(err0, opt.warm_mu_factor)
    if mu_w <= 0.0:
        return
    width = hi - lo
    cap_l = np.minimum(opt.bound_push * np.maximum(1.0, np.abs(lo[il])), opt.bound_frac * width[il])
    cap_u = np.minimum(opt.bound_push * np.maximum(1.0, np.abs(hi[iu])), opt.bound_frac * width[iu])
    sl_new = warm_slack(sl, zl, cap_l, mu_w)
    su_new = warm_slack(su, zu, cap_u, mu_w)
    x = x.copy()
    x[il] += sl_new - sl
    x[iu] -= su_new - su
    run.x = x
    run.sl, run.su = x[il] - lo[il], hi[iu] - x[iu]
    run.zl = warm_dual(zl, run.sl, mu_w)
    run.zu = warm_dual(zu, run.su, mu_w)
    if p:
        run.nu = warm_dual(nu, run.s, mu_w)
    run.f, run.c, run.h = run.evaluate(x)
    run.g, run.jc, run.jh = run.derivatives(x)


def _measure(run: _Run) -> tuple[Iterate, Measures]:
    """The point and its measures (nothing changes x, s or the duals before the step)."""
    st = run.iterate()
    joined = run.joined
    if (
        joined is not None
        and joined[0] is run.sl
        and joined[1] is run.su
        and joined[2] is run.zl
        and joined[3] is run.zu
    ):  # the last step made [sl, su] and [zl, zu] as one array each
        st.__dict__["_primal_slacks"], st.__dict__["_duals"] = joined[4], joined[5]
        logs_at = run.logs_at
        if logs_at is not None and logs_at[0] is joined[4]:
            st.__dict__["_logs"] = logs_at[1]  # the barrier's sum of logs here
    return st, measures(run.fr, st)


def _stop_test(run: _Run, me: Measures) -> bool:
    """Non-finite measures, the relative stopping test [ZM], or the iteration limit."""
    opt = run.opt
    if not (math.isfinite(me.feas) and math.isfinite(me.stat) and math.isfinite(me.comp)):
        run.status = SolverStatus.NUMERICAL_FAILURE
        run.message = "Non-finite residuals."
        return True
    if converged(me.feas, me.stat, me.comp, opt.tol):
        run.status = SolverStatus.OPTIMAL
        return True
    if run.it >= opt.max_iter:
        run.status = SolverStatus.ITERATION_LIMIT
        return True
    return False


def _kkt_matrix(run: _Run, st: Iterate) -> tuple[sp.csr_matrix, FloatArray]:
    """W (+ J_h^T (N/S) J_h) and Sigma = Z_l/(X-L) + Z_u/(U-X) of the augmented system."""
    fr, p = run.fr, run.fr.p
    w = run.problem.lagrangian_hessian(
        st.x, run.obj_scale, run.c_scale * st.lam, run.h_scale * st.nu if p else st.nu
    )
    # [zl/sl, zu/su] by one division of the concatenations, summed into x's order by one
    # bincount (il, iu hold each index once, so each entry is 0 + zl/sl + zu/su: the same as
    # setting zl/sl and adding zu/su, as 0 + v is v for the v > 0 here)
    n_b = fr.il.size + fr.iu.size
    sig = np.bincount(
        fr.bounded, weights=st.duals[:n_b] / st.primal_slacks[:n_b], minlength=fr.n
    ).astype(float, copy=False)
    wt = as_csr(w)
    if p:
        wt = sp.csr_matrix(wt + st.jh.T @ sp.diags_array(st.nu / st.s) @ st.jh)
    run.wt = wt
    return wt, sig


def _barrier_target(run: _Run, st: Iterate, me: Measures, mu_min: float) -> Target:
    """Mehrotra's predictor-corrector target [Meh92] or, in the safeguard mode, the monotone
    (Fiacco-McCormick) one [WB06, sec. 2.1] (module mehrotra)."""
    fr, opt = run.fr, run.opt
    if not run.monotone:
        # the predictor (affine scaling); [sl zl, su zu] as one array: affine_rhs's parts are
        # views of one product
        products = affine_rhs(st)
        nb = fr.il.size + fr.iu.size
        affine = newton_direction(
            fr, st, run.kkt, me.rd, *products, r_bounded=st.__dict__["_xz"][:nb]
        )
        return mehrotra_target(
            fr,
            st,
            affine,
            me.mu,
            me.feas,
            me.comp,
            opt.tol,
            opt.sigma_min,
            opt.sigma_max,
            mu_min,
            products,
        )
    stat = me.stat
    if opt.nonconvex_monotone:
        # the barrier error's stationarity scaled by the mean multiplier [WB06, (5)], not the
        # largest (rules.barrier_stationarity)
        stat = barrier_stationarity(
            me.rd_max, float(np.abs(st.lam).sum() + st.duals.sum()), fr.m + fr.n_comp
        )
    tgt, run.mu_bar, decreased = monotone_target(fr, st, me.mu, run.mu_bar, me.feas, stat, mu_min)
    if decreased:
        run.filter_.clear()
    return tgt


def _lower_delta_c(run: _Run, st: Iterate, d: Direction, me: Measures, delta_w: float) -> bool:
    """Where the refined step of an iteration with an inertia correction misses its own
    linearisation (rules.step_misses_linearisation) on a problem with general inequalities
    while mu is above ``lower_delta_c_mu``, a new augmented system with delta_c lowered
    (rules.lowered_delta_c) for this iteration again and the rest of the run (True).

    Why while mu is large (1e-4: the first iterations, before the end game): there a miss is
    the problem's scaling (the rating rows' j, docs/ipm.md "Rating rows with the machine
    capability"); late misses come with large delta_w or nearly parallel active rows, where
    delta_c's regularisation is wanted (lowered there, the paper park's machine dispatch at
    8.5 m/s, case a, went from optimal to the iteration limit: lowered at iteration 18, mu
    3.6e-9, delta_w 8.8). Why general inequalities only: the batched driver (batched.py) has
    none and keeps delta_c fixed, so every problem it solves keeps its serial twin (lowered,
    the rated box chart's least P_d parted by 7.8e-5 MW, tests/capability/
    test_capability_ratings.py). A run that never gets past the test has the iterations of a
    fixed delta_c bit for bit (the recorded histories miss by at most 7e-10 of c)."""
    opt = run.opt
    if not (run.fr.p and me.mu > opt.lower_delta_c_mu and me.feas > opt.tol and delta_w > 0.0):
        return False
    kkt = run.kkt
    c_l1 = float(np.abs(st.c).sum())
    miss_l1 = float(np.abs(st.c + st.jc @ d.dx).sum())
    if not step_misses_linearisation(miss_l1, c_l1, me.feas, opt.tol, delta_w):
        return False
    delta_c = lowered_delta_c(kkt.delta_c, opt.delta_c_min)
    if not delta_c < kkt.delta_c:  # at its floor already
        return False
    run.factorisations += kkt.factorisations
    run.kkt = _kkt_system(run.fr.n, run.fr.m, opt, delta_c)
    run.delta_c_lowered += 1
    return True


def _line_search(
    run: _Run, st: Iterate, d: Direction, mu_t: float, tau: float, ap_max: float
) -> tuple[LineSearchResult, float]:
    """The filter line search [WB06, sec. 2.3] (module filter), and theta at the point."""
    # theta of this point: the line search computed it when it accepted the point
    theta_at = run.theta_at
    theta0 = theta_at[1] if theta_at is not None and theta_at[0] is st.c else None
    if theta0 is None:
        theta0 = infeasibility(run.fr.p, st.c, st.h, st.s)
    if run.theta_max is None:
        run.theta_max, run.theta_min = infeasibility_limits(theta0)
    ref = reference_point(run.fr, st, d, mu_t, run.theta_min, run.theta_max, theta0)
    opt = run.opt
    if filter_reset_due(run.filter_rejections, run.filter_resets):
        run.filter_.clear()  # the filter reset heuristic (rules.filter_reset_due)
        run.filter_resets += 1
        run.filter_rejections = 0
    ls = filter_line_search(
        run.fr,
        st,
        d,
        ref,
        run.filter_,
        ap_max,
        tau,
        mu_t,
        run.evaluate,
        run.kkt,
        opt.armijo_eta,
        opt.backtrack,
        opt.max_backtracks,
    )
    run.filter_rejections = run.filter_rejections + 1 if ls.full_step_filtered else 0
    return ls, theta0


def _stall_test(run: _Run, feas: float, theta0: float) -> tuple[bool, bool]:
    """(stalled, can restore). Stalled: the infeasibility has not dropped by 10 % over
    stall_window iterations while far above the tolerance, and the multipliers diverge
    (scaled, > 1e3: the signature of constraints that cannot be met; feasible problems have
    O(1) scaled multipliers): restoration now, without the other safeguards, which cost
    iterations and do not help there."""
    opt, theta_log, restorations = run.opt, run.theta_log, run.restorations
    theta_log.append(theta0)
    can_restore = (
        opt.restoration
        and run.stop is None
        and restorations < opt.max_restorations
        and feas > opt.tol
    )
    window = opt.stall_window
    stall = stalled(
        can_restore,
        len(theta_log),
        window,
        feas,
        opt.stall_feasibility if not restorations else opt.stall_feasibility_repeat,
        theta0,
        theta_log[-1 - window] if len(theta_log) > window else theta0,
    ) and (
        restorations > 0  # a restoration ran already: the stall alone is enough
        or max(
            float(np.max(np.abs(run.lam), initial=0.0)),
            float(np.max(run.zl, initial=0.0)),
            float(np.max(run.zu, initial=0.0)),
            float(np.max(run.nu, initial=0.0)),
        )
        > opt.stall_multiplier
    )
    return stall, can_restore


def _recover(
    run: _Run,
    me: Measures,
    delta_w: float,
    mu_min: float,
    theta0: float,
    stalled: bool,
    can_restore: bool,
) -> bool:
    """The safeguards after a failed line search (or a stall), in order: repeat the iteration
    with a stronger regularisation (delta_w_boost, which shortens and turns the step towards
    steepest descent where the reduced Hessian is nearly singular), switch to monotone mode,
    restore feasibility. True: go on iterating; False: the run stops (status set)."""
    opt = run.opt
    if not stalled and run.boosts < opt.max_boosts:
        run.boosts += 1
        run.delta_w_boost = boosted(delta_w, run.delta_w_boost, opt.delta_w_init)
        return True
    if not stalled and not run.monotone:
        # Safeguard: the predictor-corrector's aggressive mu (complementarity far ahead of
        # feasibility and stationarity, typically in a nonconvex region) left no acceptable
        # step. Continue from this point in monotone mode with mu_bar at the size of the
        # remaining KKT error.
        run.monotone = True
        run.mu_bar = monotone_restart(me.mu, me.feas, me.stat, mu_min)
        run.filter_.clear()
        run.boosts = 0
        run.delta_w_boost = 0.0
        return True
    if can_restore:
        return _restoration_phase(run, me.mu, mu_min, theta0)
    run.status = SolverStatus.NUMERICAL_FAILURE
    run.message = "The line search could not find an acceptable step."
    if me.feas > opt.tol and _infeasibility_stationary(run.jc, run.c):
        run.status = SolverStatus.LOCALLY_INFEASIBLE
        run.message = ""
    return False


def _restoration_phase(run: _Run, mu: float, mu_min: float, theta0: float) -> bool:
    """Minimise the infeasibility from here [WB06, sec. 3.3]; resume the main method at the
    restored point (True) or stop there with the phase's verdict (False)."""
    opt, fr = run.opt, run.fr
    n, p, il, iu = fr.n, fr.p, fr.il, fr.iu
    run.restorations += 1
    run.filter_.augment(theta0, run.f)
    resto = _restore(
        run.problem,
        opt,
        run.x,
        run.c_scale,
        run.h_scale,
        theta0,
        opt.restoration_kappa if run.restorations == 1 else opt.restoration_kappa_repeat,
        list(run.filter_.entries),
        run.theta_max,
        run.evaluate,
        run.it,
        run.callback,
    )
    res = resto.result
    run.history.extend(res.history)
    run.it += res.iterations
    run.resto_iterations += res.iterations
    x_r = res.x[:n]
    if resto.returned or resto.feasible:
        # resume the main method at the restored point [WB06, sec. 3.3]
        run.x = x = x_r
        run.f, run.c, run.h = run.evaluate(x)
        run.sl = sl = x[il] - run.lo[il]
        run.su = su = run.hi[iu] - x[iu]
        if p:
            run.s = np.maximum(-run.h, max(mu, opt.warm_bound_push))
        # bound duals from the feasibility problem, kept within the safeguard band around
        # its final complementarity (not reset to z_init: a jump of mu to ~1 would make the
        # next steps tiny)
        mu_f = max(res.stats.get("mu", mu), mu_min)
        k_s = opt.kappa_sigma
        run.zl = dual_safeguard(res.z_lower[:n][il], sl, mu_f, k_s)
        run.zu = dual_safeguard(res.z_upper[:n][iu], su, mu_f, k_s)
        run.nu = np.full(p, opt.z_init)
        run.g, run.jc, run.jh = run.derivatives(x)
        run.lam = _least_squares_multipliers(run.kkt, run.wt, run.jc, run.g, run.zl, run.zu, il, iu)
        if not resto.returned:
            run.filter_.clear()
        run.theta_log.clear()
        run.boosts = 0
        run.delta_w_boost = 0.0
        return True
    run.x, run.sl, run.su = x_r, x_r[il] - run.lo[il], run.hi[iu] - x_r[iu]
    run.f, run.c, run.h = run.evaluate(x_r)
    run.infeasible_point = res
    run.status, run.message = _restoration_verdict(run, resto)
    return False


def _restoration_verdict(run: _Run, resto: _Restoration) -> tuple[SolverStatus, str]:
    """Status and message of a run that stops where a restoration phase ended."""
    res = resto.result
    if res.status is SolverStatus.OPTIMAL:
        status = SolverStatus.LOCALLY_INFEASIBLE
        return status, (
            f"{TERMINATION_MESSAGES[status]} (restoration phase: least scaled l1 "
            f"infeasibility {resto.l1:.3g} after {res.iterations} iterations)"
        )
    if res.status is SolverStatus.ITERATION_LIMIT:
        status = SolverStatus.ITERATION_LIMIT
        return status, (
            f"{TERMINATION_MESSAGES[status]} ({run.opt.max_iter} iterations, the last "
            f"{res.iterations} in the restoration phase)"
        )
    if _infeasibility_stationary(run.jc, run.c):
        status = SolverStatus.LOCALLY_INFEASIBLE
        return status, (
            f"{TERMINATION_MESSAGES[status]} (restoration phase: {res.status.value}, l1 "
            f"infeasibility {resto.l1:.3g})"
        )
    return SolverStatus.NUMERICAL_FAILURE, (
        "The line search could not find an acceptable step and the restoration phase did not "
        f"converge ({res.status.value}: {res.message})."
    )


def _take_step(
    run: _Run, st: Iterate, d: Direction, ls: LineSearchResult, alpha_d: float, theta0: float
) -> None:
    """Move to the accepted point: the primal step of the line search, the duals by the
    dual step bound, then the bound duals kept near the primal ones [WB06, (16)]."""
    opt, fr = run.opt, run.fr
    p, il = fr.p, fr.il
    run.delta_w_boost = relaxed_boost(run.delta_w_boost)
    run.boosts = 0
    if not ls.f_type:  # h-type step: remember where we were [WB06, (22)]
        run.filter_.augment(theta0, st.f)
    assert ls.x is not None and ls.s is not None
    run.x, run.s, run.f, run.c, run.h = ls.x, ls.s, ls.f, ls.c, ls.h
    s = run.s
    # the bound slacks and duals as the concatenations [sl, su] and [zl, zu] (sl, su, zl and
    # zu are views of them): [sl + dx[il], su - dx[iu]] is [sl, su] + dx[bounded] *
    # bound_sign exactly, and each operation below is elementwise, so the same numbers group
    # by group as before, in fewer calls
    n_b = il.size + fr.iu.size
    if ls.slacks is not None:  # the line search formed them so, for its barrier value
        sb = ls.slacks
    else:
        sb = st.primal_slacks[:n_b] + ls.step_x[fr.bounded] * fr.bound_sign
    run.sl, run.su = sb[: il.size], sb[il.size :]
    run.lam = st.lam + ls.alpha * d.dlam  # equality multipliers move with the primal step
    zb = st.duals[:n_b] + alpha_d * d.duals[:n_b]
    run.zl, run.zu = zb[: il.size], zb[il.size :]
    if p:
        run.nu = st.nu + alpha_d * d.dnu
    # keep the primal-dual Hessian close to the primal one [WB06, (16)], around the
    # complementarity actually reached (not the predictor-corrector target, which can be
    # 1e-40 in the last iterations and would wipe out the bound multipliers)
    gap_new = run.sl @ run.zl + run.su @ run.zu + (s @ run.nu if p else 0.0)
    mu_new = mean_complementarity(float(gap_new), fr.n_comp)
    if mu_new > 0:
        zb = dual_safeguard(zb, sb, mu_new, opt.kappa_sigma)
        run.zl, run.zu = zb[: il.size], zb[il.size :]
        if p:
            run.nu = dual_safeguard(run.nu, s, mu_new, opt.kappa_sigma)
    # the next Iterate's concatenations are these (no inequalities: s, nu are empty)
    run.joined = None if p else (run.sl, run.su, run.zl, run.zu, sb, zb)
    run.logs_at = (sb, ls.logs) if ls.slacks is not None else None  # sum of log(sb)
    run.theta_at = (run.c, ls.theta)  # the accepted point's theta, for the next iteration
    run.g, run.jc, run.jh = run.derivatives(run.x)


def _record(
    run: _Run, me: Measures, sigma: float, ls: LineSearchResult, alpha_d: float, delta_w: float
) -> None:
    """The iteration's row of the history, handed to the callback."""
    m = run.fr.m
    rec = IterationRecord(
        iteration=run.it,
        objective=run.f / run.obj_scale,
        primal_infeasibility=float(np.abs(run.c / run.c_scale).max()) if m else 0.0,
        dual_infeasibility=me.rd_max,  # float(np.abs(rd).max()), rd of this iteration
        complementarity=me.mu,
        sigma=sigma,
        alpha_primal=ls.alpha,
        alpha_dual=alpha_d,
        delta_w=delta_w,
        backtracks=ls.backtracks,
        phase=run.phase,
    )
    run.history.append(rec)
    if run.callback is not None:
        run.callback(rec)


def _stop_after_step(run: _Run, feas: float, alpha_p: float) -> bool:
    """The caller's test at the new point, and five steps in a row below 1e-10."""
    if run.stop is not None and run.stop(run.x):
        run.status = SolverStatus.OPTIMAL
        run.message = "stopped by the caller's test"
        return True
    run.small_steps = run.small_steps + 1 if alpha_p < 1e-10 else 0
    if run.small_steps < 5:
        return False
    if feas > run.opt.tol and _infeasibility_stationary(run.jc, run.c):
        run.status = SolverStatus.LOCALLY_INFEASIBLE
    else:
        run.status = SolverStatus.NUMERICAL_FAILURE
        run.message = "The step length stayed below 1e-10 for five iterations."
    return True


def _finish(run: _Run, st: Iterate, me: Measures) -> IPMResult:
    """The result, unscaled to the problem's units."""
    fields = ("x", "s", "lam", "nu", "zl", "zu", "sl", "su", "c", "h", "g", "jc", "jh")
    if st.f != run.f or any(getattr(st, k) is not getattr(run, k) for k in fields):
        # the point moved since the measures at the top of the last iteration
        me = measures(run.fr, run.iterate())
    status, message, opt = run.status, run.message, run.opt
    if status is SolverStatus.ITERATION_LIMIT and not message:
        message = f"{TERMINATION_MESSAGES[status]} ({opt.max_iter} iterations)"
    message = message or TERMINATION_MESSAGES[status]
    n, m, p, il, iu = run.fr.n, run.fr.m, run.fr.p, run.fr.il, run.fr.iu
    obj_scale, c_scale, h_scale = run.obj_scale, run.c_scale, run.h_scale
    sl, su, s, c, h = run.sl, run.su, run.s, run.c, run.h
    lam_u = c_scale * run.lam / obj_scale
    nu_u = h_scale * run.nu / obj_scale
    zl_full = np.zeros(n)
    zu_full = np.zeros(n)
    zl_full[il] = run.zl / obj_scale
    zu_full[iu] = run.zu / obj_scale
    rd_u = me.rd / obj_scale
    if run.fr.var_scale is not None:  # grad L in the problem's variables (state.measures)
        rd_u = run.fr.var_scale * rd_u
    # array methods, not np.max/np.sum's dispatch layer (the same reductions)
    comp_abs = max(
        [float(a.max()) for a in (sl * zl_full[il], su * zu_full[iu], s * nu_u) if a.size] or [0.0]
    )
    primal_abs = max(
        float(np.abs(c / c_scale).max()) if m else 0.0,
        float(np.maximum(h / h_scale, 0.0).max()) if p else 0.0,
    )
    l1 = float(np.abs(c).sum() + (np.maximum(h, 0.0).sum() if p else 0.0))
    residuals = Residuals(
        feasibility=me.feas,
        stationarity=me.stat,
        complementarity=me.comp,
        primal_abs=primal_abs,
        dual_abs=float(np.abs(rd_u).max()) if n else 0.0,
        complementarity_abs=comp_abs,
    )
    infeasible_point = run.infeasible_point
    if infeasible_point is not None:
        # the feasibility problem's multipliers: lam per unit of c_i, z per unit of x, both in
        # units of the scaled l1 infeasibility (docs/ipm.md); the violation is the main
        # problem's; stationarity and complementarity are those of the feasibility problem
        # whose solution x is (the main duals mean nothing there)
        lam_u = c.copy()
        zl_full = infeasible_point.z_lower[:n].copy()
        zu_full = infeasible_point.z_upper[:n].copy()
        rr = infeasible_point.residuals
        residuals = replace(
            residuals,
            stationarity=rr.stationarity,
            complementarity=rr.complementarity,
            dual_abs=rr.dual_abs,
            complementarity_abs=rr.complementarity_abs,
        )
    return IPMResult(
        status=status,
        message=message,
        x=run.x,
        objective=run.f / obj_scale,
        lam_eq=lam_u,
        lam_ineq=nu_u,
        z_lower=zl_full,
        z_upper=zu_full,
        iterations=run.it,
        residuals=residuals,
        history=tuple(run.history),
        solve_time_s=time.perf_counter() - run.t_start,
        objective_scale=obj_scale,
        stats={
            "factorisations": float(run.factorisations + run.kkt.factorisations),
            "restorations": float(run.restorations),
            "mu": float(me.mu),
            "delta_c": float(run.kkt.delta_c),
        },
        restoration_iterations=run.resto_iterations,
        infeasibility_l1=l1,
        eq_scale=c_scale,
    )


def _scale_rows(a: sp.spmatrix, scale: FloatArray) -> sp.csr_matrix:
    """diag(scale) @ a, keeping a's pattern (explicit zeros included; index arrays shared with
    ``a``, not validated again: windcli.core.pattern.with_data)."""
    a = as_csr(a)
    return with_data(a, a.data * scale[nnz_rows(a)])


def _infeasibility_stationary(jc: sp.csr_matrix, c: FloatArray) -> bool:
    """True when x is (nearly) a stationary point of ||c||^2 with c != 0: J^T c ~ 0."""
    cn = float(np.linalg.norm(c))
    if cn == 0.0:
        return False
    return float(np.linalg.norm(jc.T @ c)) <= 1e-6 * cn


def _warm_duals(
    warm: WarmStart, opt: IPMOptions, scaling: Scaling, il: IntArray, iu: IntArray, p: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Scaled duals (lam, z_l, z_u, nu) of a warm start, safeguarded (bounds at ``il`` and
    ``iu``, ``p`` inequalities).

    * multipliers scaled as the run scales the problem (lam~ = lam s_f / d_c, z~ = z s_f);
    * bound duals floored at ``warm_mult_push`` (strictly interior).
    """
    sf, dc, dh = scaling.objective, scaling.eq, scaling.ineq
    lam = np.asarray(warm.lam_eq, dtype=float) * sf / dc
    zl = warm_bound_dual(np.asarray(warm.z_lower, dtype=float)[il], sf, opt.warm_mult_push)
    zu = warm_bound_dual(np.asarray(warm.z_upper, dtype=float)[iu], sf, opt.warm_mult_push)
    if p:
        nu0 = warm.lam_ineq if warm.lam_ineq is not None else np.full(p, opt.z_init / sf)
        nu = np.maximum(np.asarray(nu0, dtype=float) * sf / dh, opt.warm_mult_push)
    else:
        nu = np.zeros(0)
    return lam, zl, zu, nu


@dataclass(frozen=True)
class _Restoration:
    """Outcome of a restoration phase."""

    result: IPMResult  #: the run on the feasibility problem
    returned: bool  #: ended at a point the main method's filter accepts
    feasible: bool  #: converged to a point that meets the main constraints
    l1: float  #: scaled l1 infeasibility of the main problem at the final x


def _restore(
    problem: NonlinearProgram,
    opt: IPMOptions,
    x: FloatArray,
    c_scale: FloatArray,
    h_scale: FloatArray,
    theta_r: float,
    kappa: float,
    filter_entries: list[tuple[float, float]],
    theta_max: float | None,
    evaluate: Callable[[FloatArray], tuple[float, FloatArray, FloatArray]],
    it: int,
    callback: Callable[[IterationRecord], None] | None,
) -> _Restoration:
    """Minimise the scaled infeasibility from ``x`` (module restoration) [WB06, sec. 3.3].

    A cold run of the method on the feasibility problem from x_R = x, left as soon as a point is
    acceptable to the main filter (augmented with x_R) with theta <= kappa theta_R.
    """
    n = problem.n
    feas_problem = FeasibilityProblem(problem, c_scale, h_scale, x)
    limit = np.inf if theta_max is None else theta_max
    fired = [False]

    def back_to_main(z: FloatArray) -> bool:
        f_, c_, h_ = evaluate(z)
        theta = float(np.sum(np.abs(c_)) + np.sum(np.maximum(h_, 0.0)))
        if not np.isfinite(theta) or theta > limit:
            return False
        if theta > kappa * theta_r:
            return False
        if any(theta >= th_j and f_ >= f_j for th_j, f_j in filter_entries):
            return False
        fired[0] = True
        return True

    def offset(rec: IterationRecord) -> None:
        if callback is not None:
            callback(replace(rec, iteration=it + rec.iteration))

    # the restoration shares the run's iteration budget: max_iter bounds main + restoration
    ropt = replace(opt, tol=max(opt.tol, opt.restoration_tol), max_iter=max(1, opt.max_iter - it))
    res = _solve(feas_problem, ropt, x, offset, stop=back_to_main, phase="restoration")
    res = replace(res, history=tuple(replace(r, iteration=it + r.iteration) for r in res.history))
    xr = res.x[:n]
    _, c_x, h_x = evaluate(xr)
    l1 = float(np.sum(np.abs(c_x)) + np.sum(np.maximum(h_x, 0.0)))
    viol = max(float(np.max(np.abs(c_x), initial=0.0)), float(np.max(h_x, initial=0.0)))
    feasible = (
        not fired[0]
        and res.status is SolverStatus.OPTIMAL
        and (
            viol / (1.0 + float(np.max(np.abs(xr), initial=0.0))) <= opt.tol
            or l1 <= opt.restoration_feasible_l1
        )
    )
    return _Restoration(res, fired[0], feasible, l1)


def _least_squares_multipliers(
    kkt: Factorisable,
    w: sp.csr_matrix,
    jac: sp.csr_matrix,
    g: FloatArray,
    zl: FloatArray,
    zu: FloatArray,
    il: npt.NDArray[np.int64],
    iu: npt.NDArray[np.int64],
) -> FloatArray:
    """lam minimising ||g - z_l + z_u + J^T lam||_2, from [[I, J^T], [J, 0]] (IPOPT's
    least-squares multiplier estimate); zero when it is large (> 1e3) or the system singular."""
    n, m = jac.shape[1], jac.shape[0]
    w0 = as_csr(w).copy()
    w0.data[:] = 0.0
    ok, _, _ = kkt.factorise(w0, jac, np.ones(n), 0.0)
    if not ok or m == 0:
        return np.zeros(m)
    r = g.copy()
    r[il] -= zl
    r[iu] += zu
    lam = kkt.solve(np.concatenate([-r, np.zeros(m)]))[n:]
    if not np.all(np.isfinite(lam)) or float(np.max(np.abs(lam))) > 1e3:
        return np.zeros(m)
    return np.asarray(lam)


__all__ = ["solve_ipm"]

"""A batched primal-dual interior point method: B independent NLPs of identical structure at once.

    for every block b:   min f_b(x_b)  s.t.  c_b(x_b) = 0,  l_b <= x_b <= u_b

with the same n, m and the same sparsity of the Jacobian and of the Lagrangian Hessian in every
block (a sweep's steps: one park, different requests and availabilities). The method is the
serial one of :mod:`windcli.optimize.ipm.serial` (docs/ipm.md): interior initial point and gradient
scaling per block, Mehrotra predictor-corrector, fraction-to-the-boundary, inertia correction
[WB06, Alg. IC], the filter line search with one second-order correction [WB06, sec. 2.3-2.4],
the retry with a stronger regularisation and the monotone safeguard mode, the relative stopping
test [ZM]. Everything is per block (barrier target, step lengths, delta_w, filter, acceptance,
convergence, status) and vectorised with numpy over the blocks: the iteration has no Python
loop over blocks. Blocks that stop (converged, iteration limit, failure) leave the active set;
the others go on.

Linear algebra (docs/ipm.md, "Batched solves", has the measured choice): small blocks (n + m
<= ``dense_threshold``, with ``basis_columns`` given by the problem) by the null-space method,
dense and batched (:class:`NullSpaceKKT`: the inertia test is the reduced Hessian's
definiteness); larger ones by our own L D L^T in one fill-reducing order, vectorised over the
blocks level by level of the elimination tree (:class:`BatchLDL`; inertia from D per block).
:class:`BlockKKT` (SuperLU on the block-diagonal matrix of all blocks, pivots mapped back to
their blocks) is kept for comparison. All of them are in module linalg.

The rules (Mehrotra's centring, the mu updates, tau, the inertia-correction sequence, the
filter's tests, the stall test) are module rules', the serial method's own; where the two
methods differ, and why, is said there. ``solve_batch_ipm`` is a short loop of named steps over
the run's state ``_BatchRun``.

What is not batched: the restoration phase [WB06, sec. 3.3], and of the warm start the
active-set phase and the cold restart (the interior point warm start is, per block: docs/ipm.md
"Warm start"). A block that would enter restoration (line search failed after the safeguards,
or the stall test) stops with ``restoration_needed`` set, for the caller to solve it with the
serial method. Inequalities h(x) <= 0 are not supported (the dispatch problem has none).

Fixed variables (l_b = u_b, e.g. a stopped turbine's P and Q in some steps only) are handled per
block inside the method: the variable keeps its value, has no barrier term, its row and column
of the KKT matrix are the identity's, and it is left out of every norm, as the serial adapter
(windcli/optimize/fixed.py) takes it out of the problem. Its bound multipliers at the end are
those stationarity gives it, split by sign as there.

References: those of :mod:`windcli.optimize.ipm.serial` ([Meh92], [WB06], [ZM], [Van95]).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from windcli.core.status import TERMINATION_MESSAGES, SolverStatus
from windcli.core.types import BoolArray, FloatArray, IntArray
from windcli.optimize.ipm.interface import (
    BatchIPMResult,
    BatchNonlinearProgram,
    IPMOptions,
    WarmStart,
)
from windcli.optimize.ipm.linalg import (
    PerPathKKT,
    scatter,
)
from windcli.optimize.ipm.rules import (
    barrier_floor,
    barrier_stationarity,
    boosted,
    boundary_fraction,
    converged,
    correction_growth,
    dual_safeguard,
    enters_monotone,
    filter_corner,
    filter_reset_due,
    first_correction,
    infeasibility_limits,
    kkt_measures,
    mean_complementarity,
    mehrotra_centring,
    monotone_decrease,
    monotone_restart,
    monotone_start,
    relaxed_boost,
    round_off,
    stalled,
    sufficient_progress,
    switching,
    warm_barrier,
    warm_bound_dual,
    warm_dual,
    warm_slack,
)
from windcli.optimize.ipm.state import relaxed_bounds
from windcli.optimize.scaling import SCALE_MAX, SCALE_MIN

#: backtracks evaluated together after a rejected full step (one problem evaluation for all)
LS_TRIALS = 4

__all__ = ["solve_batch_ipm"]

RESTORATION_MESSAGE = (
    "The line search could not find an acceptable step; the restoration phase is not batched "
    "(solve this block with the serial method)."
)


# ---------------------------------------------------------------------------- small helpers
def _rowmax(a: FloatArray, mask: BoolArray) -> FloatArray:
    """max over the masked entries of each row (0 where none)."""
    return np.asarray(np.max(np.where(mask, a, 0.0), axis=1, initial=0.0), dtype=float)


def _ftb(v: FloatArray, dv: FloatArray, mask: BoolArray, tau: FloatArray) -> FloatArray:
    """Per row: the largest alpha in (0, 1] with v + alpha dv >= (1 - tau) v on the masked
    entries (fraction to the boundary; v > 0 there)."""
    neg = mask & (dv < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(neg, -tau[:, None] * v / np.where(neg, dv, -1.0), np.inf)
    return np.asarray(np.minimum(1.0, np.min(ratio, axis=1, initial=np.inf)), dtype=float)


class _BatchFilter:
    """One filter of (theta, f) corners per block [WB06, (21)-(22)], padded with +inf."""

    def __init__(self, n_blocks: int) -> None:
        self.theta = np.full((n_blocks, 8), np.inf)
        self.f = np.full((n_blocks, 8), np.inf)
        self.count = np.zeros(n_blocks, dtype=np.int64)

    def allows(self, blocks: IntArray, theta: FloatArray, f: FloatArray) -> BoolArray:
        th, ff = self.theta[blocks], self.f[blocks]
        return ~np.any((theta[:, None] >= th) & (f[:, None] >= ff), axis=1)

    def augment(self, blocks: IntArray, theta: FloatArray, f: FloatArray) -> None:
        if blocks.size == 0:
            return
        need = int(np.max(self.count[blocks])) + 1
        if need > self.theta.shape[1]:
            grow = max(need, 2 * self.theta.shape[1]) - self.theta.shape[1]
            pad = np.full((self.theta.shape[0], grow), np.inf)
            self.theta = np.hstack([self.theta, pad])
            self.f = np.hstack([self.f, pad.copy()])
        pos = self.count[blocks]
        self.theta[blocks, pos], self.f[blocks, pos] = filter_corner(theta, f)
        self.count[blocks] += 1

    def clear(self, blocks: IntArray) -> None:
        self.theta[blocks] = np.inf
        self.f[blocks] = np.inf
        self.count[blocks] = 0


# ---------------------------------------------------------------------------- iteration parts
@dataclass
class _Local:
    """The active blocks' arrays of one iteration (rows = positions among them); the line
    search's reference values are filled in once the direction is known."""

    hl: BoolArray  #: finite lower bound (free variables)
    hu: BoolArray
    fr: BoolArray  #: free variables
    sl: FloatArray  #: bound slacks (1 where there is no bound)
    su: FloatArray
    zl: FloatArray  #: bound duals (0 where there is no bound)
    zu: FloatArray
    c: FloatArray  #: scaled constraints
    f: FloatArray  #: scaled objective
    rd: FloatArray  #: gradient of the Lagrangian
    n: int
    idx: IntArray  #: the blocks
    pos: IntArray  #: their positions, 0..k-1
    x: FloatArray
    lam: FloatArray
    g: FloatArray  #: scaled gradient
    jd: FloatArray  #: scaled Jacobian data
    feas: FloatArray  #: the stopping test's measures
    stat: FloatArray
    comp: FloatArray
    mu: FloatArray  #: average complementarity
    xnorm: FloatArray
    nc: FloatArray  #: complementarity pairs
    mu_min: FloatArray  #: the barrier target's floor
    any_fixed: bool  #: some variable of the batch is fixed (else the free masks are all True)
    hlu: BoolArray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))  #: [hl, hu]
    slu: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))  #: [sl, su]
    zlu: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))  #: [zl, zu]

    def __post_init__(self) -> None:
        self.hlu = np.hstack([self.hl, self.hu])
        self.slu = np.hstack([self.sl, self.su])
        self.zlu = np.hstack([self.zl, self.zu])

    mu_t: FloatArray = field(default_factory=lambda: np.zeros(0))  #: barrier target
    theta0: FloatArray = field(default_factory=lambda: np.zeros(0))  #: ||c||_1
    th_max: FloatArray = field(default_factory=lambda: np.zeros(0))
    th_min: FloatArray = field(default_factory=lambda: np.zeros(0))
    slope: FloatArray = field(default_factory=lambda: np.zeros(0))  #: barrier slope along dx
    phi0: FloatArray = field(default_factory=lambda: np.zeros(0))  #: barrier function
    noise: FloatArray = field(default_factory=lambda: np.zeros(0))  #: round-off level of phi0


def _direction(
    loc: _Local,
    kkt: PerPathKKT,
    pos: IntArray,
    r_l: FloatArray,
    r_u: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Newton direction for complementarity right-hand sides r_* = X Z e - target (bound duals
    eliminated), as windcli/optimize/ipm/state.py's newton_direction, per block."""
    n, hl, hu, fr = loc.n, loc.hl, loc.hu, loc.fr
    rhs_x = -loc.rd - np.where(hl, r_l / loc.sl, 0.0) + np.where(hu, r_u / loc.su, 0.0)
    if loc.any_fixed:  # (no variable fixed: the masks are all True, the same arrays)
        rhs_x = np.where(fr, rhs_x, 0.0)
    sol = kkt.solve(np.hstack([rhs_x, -loc.c]), pos)
    dx, dlam = sol[:, :n], sol[:, n:]
    if loc.any_fixed:
        dx = np.where(fr, dx, 0.0)
    dzl = np.where(hl, -(r_l + loc.zl * dx) / loc.sl, 0.0)
    dzu = np.where(hu, (-r_u + loc.zu * dx) / loc.su, 0.0)
    return dx, dlam, dzl, dzu


def _steps(
    loc: _Local, dx: FloatArray, dzl: FloatArray, dzu: FloatArray, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(primal, dual) fraction-to-the-boundary step bounds per block."""
    # each over the lower and the upper bounds side by side (the minimum of the two halves':
    # the same numbers, in two calls instead of four)
    hlu = loc.hlu
    ap = _ftb(loc.slu, np.hstack([dx, -dx]), hlu, tau)
    ad = _ftb(loc.zlu, np.hstack([dzl, dzu]), hlu, tau)
    return ap, ad


def _barrier(
    loc: _Local, rows: IntArray | slice, f_: FloatArray, step: FloatArray | float
) -> FloatArray:
    """Barrier function at x + step for the blocks at ``rows`` (slacks from the step)."""
    hl, hu, mu_t = loc.hl[rows], loc.hu[rows], loc.mu_t[rows]
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.sum(
            np.where(hl, np.log(np.where(hl, loc.sl[rows] + step, 1.0)), 0.0)
            + np.where(hu, np.log(np.where(hu, loc.su[rows] - step, 1.0)), 0.0),
            axis=1,
        )
    val = np.where(np.isfinite(logs), f_ - mu_t * logs, np.inf)
    return np.asarray(np.where(mu_t > 0, val, f_))


def _acceptable(
    loc: _Local,
    filt: _BatchFilter,
    idx: IntArray,
    eta: float,
    rows: IntArray | slice,
    alpha: FloatArray,
    f_: FloatArray,
    th: FloatArray,
    ph: FloatArray,
) -> tuple[BoolArray, BoolArray]:
    """(accepted, f-type) of trial points of the blocks at ``rows`` [WB06, (18)-(20)], as
    windcli/optimize/ipm/filter.py's ``acceptable``, per block."""
    theta0, slope, noise = loc.theta0[rows], loc.slope[rows], loc.noise[rows]
    fine = np.isfinite(ph) & np.isfinite(th) & (th <= loc.th_max[rows])
    fine &= filt.allows(idx[rows], th, f_)
    with np.errstate(invalid="ignore"):
        ftype = switching(slope, theta0, loc.th_min[rows], alpha)
    ok = sufficient_progress(
        ftype, alpha, f_, th, ph, loc.f[rows], theta0, loc.phi0[rows], slope, noise, eta
    )
    return fine & ok, fine & ftype


# ---------------------------------------------------------------------------- the method
def solve_batch_ipm(
    problem: BatchNonlinearProgram,
    options: IPMOptions | None = None,
    warm_start: WarmStart | None = None,
) -> BatchIPMResult:
    """Solve every block of ``problem`` with the batched interior point method.

    Parameters
    ----------
    problem : BatchNonlinearProgram
    options : IPMOptions, optional
        The serial method's options; used: tol, max_iter (per block), bound_push, bound_frac,
        bound_relax, z_init, tau_min, sigma_min, sigma_max, mu_min_factor, max_boosts, delta_c,
        delta_w_init, delta_w_max, armijo_eta, backtrack, max_backtracks, refine_steps, scale,
        kappa_sigma, restoration (False: a block that would restore fails instead),
        stall_window, stall_feasibility, stall_multiplier, monotone, nonconvex_monotone (the
        serial method's rule, by the same rules); with a warm start
        warm_bound_push, warm_mult_push, warm_mu_factor, warm_max_iter. Ignored: the active-set
        phase's options, dense_threshold and restoration-phase tuning.
    warm_start : WarmStart, optional
        A primal-dual point per block (x and the bound duals (B, n), lam_eq (B, m); unscaled,
        as a BatchIPMResult gives them): the serial method's interior point warm start, per
        block (docs/ipm.md "Warm start", step 2: scaled as the cold start would be, pushed into
        the bounds, centred at mu_w). No active-set phase and no cold restart: a block that
        does not end optimal within ``warm_max_iter`` iterations ends with its status, for the
        caller to solve cold.

    Returns
    -------
    BatchIPMResult

    Notes
    -----
    The loop of named steps of the serial method, over the active blocks at once: measure and
    stop test, factorise with the inertia correction, the barrier target and the Newton
    direction, the step bounds and the filter line search, the safeguards, the step. The rules
    are module rules' (:mod:`windcli.optimize.ipm.rules`), shared with the serial method.
    """
    opt = options or IPMOptions()
    if warm_start is not None:
        opt = replace(opt, max_iter=min(opt.max_iter, opt.warm_max_iter))
    run = _BatchRun.start(problem, opt, warm_start)
    while True:
        a = _active_blocks(run)
        if a is None:
            break
        dw, inertia_failed = _factorise(run, a)
        r_l, r_u, target = _corrector_rhs(run, a)
        dx, dlam, dzl, dzu = _direction(a, run.kkt, a.pos, r_l, r_u)
        tau = boundary_fraction(a.mu, opt.tau_min)
        ap_max, ad_max = _steps(a, dx, dzl, dzu, tau)
        trial = _line_search(run, a, dx, tau, ap_max, target, inertia_failed)
        failed = _safeguards(run, a, trial, dw, inertia_failed)
        _take_steps(run, a, trial, failed, inertia_failed, dlam, dzl, dzu, ad_max)
    result = run.result()
    if opt.polish:
        from windcli.optimize.ipm.polish import polish_batch_result

        result = polish_batch_result(problem, result, opt)
    return result


@dataclass
class _BatchRun:
    """The state of one batched run: what is fixed (patterns, relaxed bounds, fixed variables,
    scaling, the KKT solvers) and what the iterations change, one row per block."""

    problem: BatchNonlinearProgram
    opt: IPMOptions
    t_start: float
    jr: IntArray  #: Jacobian pattern
    jc: IntArray
    hr: IntArray  #: Hessian pattern
    hc: IntArray
    lo: FloatArray  #: relaxed bounds (B, n)
    hi: FloatArray
    fixed: BoolArray  #: l = u (B, n)
    free: BoolArray
    has_l: BoolArray  #: a finite lower bound on a free variable
    has_u: BoolArray
    n_comp: FloatArray  #: complementarity pairs per block
    j_fixed: BoolArray  #: Jacobian entries in fixed columns (zeroed in the KKT)
    h_fixed: BoolArray
    any_fixed: bool  #: some block has a fixed variable (else fixed, j_fixed, h_fixed are all False)
    obj_scale: FloatArray
    c_scale: FloatArray
    c_scale_j: FloatArray  #: c_scale at each Jacobian entry's row (B, nnz), made once
    x: FloatArray
    kkt: PerPathKKT
    f: FloatArray = field(default_factory=lambda: np.zeros(0))
    c: FloatArray = field(default_factory=lambda: np.zeros(0))
    g: FloatArray = field(default_factory=lambda: np.zeros(0))
    jdata: FloatArray = field(default_factory=lambda: np.zeros(0))
    sl: FloatArray = field(default_factory=lambda: np.zeros(0))  #: 1 where there is no bound
    su: FloatArray = field(default_factory=lambda: np.zeros(0))
    lam: FloatArray = field(default_factory=lambda: np.zeros(0))
    zl: FloatArray = field(default_factory=lambda: np.zeros(0))  #: 0 where there is no bound
    zu: FloatArray = field(default_factory=lambda: np.zeros(0))
    filt: _BatchFilter = field(default_factory=lambda: _BatchFilter(0))
    #: the filter reset heuristic's counts (serial _Run.filter_rejections, filter_resets)
    filt_rejections: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    filt_resets: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    status: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    messages: list[str] = field(default_factory=list)
    restoration_needed: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    iterations: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    monotone: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    delta_w_boost: FloatArray = field(default_factory=lambda: np.zeros(0))
    delta_w_last: FloatArray = field(default_factory=lambda: np.zeros(0))
    boosts: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    mu_bar: FloatArray = field(default_factory=lambda: np.zeros(0))
    theta_max: FloatArray = field(default_factory=lambda: np.zeros(0))  #: NaN: not set yet
    theta_min: FloatArray = field(default_factory=lambda: np.zeros(0))
    small_steps: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    theta_log: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))  #: stall test
    n_log: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    active: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def n(self) -> int:
        return self.problem.n

    @property
    def m(self) -> int:
        return self.problem.m

    @classmethod
    def start(
        cls, problem: BatchNonlinearProgram, opt: IPMOptions, warm: WarmStart | None = None
    ) -> _BatchRun:
        """The run at its first point: interior initial point [WB06, (3.6)] of the free
        variables, fixed ones at their value; scaling from the derivatives there [WB06, sec.
        3.8], free columns only. With ``warm``: scaled as the cold start, started at the warm
        point (:meth:`warm_to_central_path`)."""
        t_start = time.perf_counter()
        n, m, nb = problem.n, problem.m, problem.batch_size
        jr, jc = (np.asarray(a, dtype=np.int64) for a in problem.jacobian_pattern)
        hr, hc = (np.asarray(a, dtype=np.int64) for a in problem.hessian_pattern)
        all_blocks = np.arange(nb)
        lo0 = np.asarray(problem.x_lower, dtype=float).reshape(nb, n)
        hi0 = np.asarray(problem.x_upper, dtype=float).reshape(nb, n)
        fixed = np.isfinite(lo0) & (lo0 == hi0)
        free = ~fixed
        lo, hi = relaxed_bounds(lo0, hi0, opt.bound_relax)  # [WB06, sec. 3.5]
        has_l = np.isfinite(lo) & free
        has_u = np.isfinite(hi) & free
        n_comp = (np.sum(has_l, axis=1) + np.sum(has_u, axis=1)).astype(float)
        j_fixed = fixed[:, jc]
        x = _interior_start(
            problem.initial_point(), opt.bound_push, opt.bound_frac, lo0, hi0, fixed
        )
        if opt.scale:
            g0 = problem.gradient(x, all_blocks)
            gmax = _rowmax(np.abs(g0), free)
            obj_scale = np.clip(1.0 / np.maximum(gmax, 1e-300), SCALE_MIN, SCALE_MAX)
            j0 = np.where(j_fixed, 0.0, np.abs(problem.eq_jacobian(x, all_blocks)))
            rmax = _row_max_batched(j0, jr, m)
            c_scale = np.clip(1.0 / np.maximum(rmax, 1e-300), SCALE_MIN, SCALE_MAX)
        else:
            obj_scale = np.ones(nb)
            c_scale = np.ones((nb, m))
        kkt = PerPathKKT(problem, fixed, opt)
        run = cls(
            problem, opt, t_start, jr, jc, hr, hc, lo, hi, fixed, free, has_l, has_u, n_comp,
            j_fixed, fixed[:, hr] | fixed[:, hc], bool(np.any(fixed)), obj_scale, c_scale,
            c_scale[:, jr], x, kkt,
        )  # fmt: skip
        run.f, run.c = run.evaluate(x, all_blocks)
        run.g, run.jdata = run.derivatives(x, all_blocks)
        run.sl = np.where(has_l, x - np.where(has_l, lo, 0.0), 1.0)  # 1 where there is no bound
        run.su = np.where(has_u, np.where(has_u, hi, 0.0) - x, 1.0)
        run.lam = np.zeros((nb, m))
        run.zl = np.where(has_l, opt.z_init, 0.0)
        run.zu = np.where(has_u, opt.z_init, 0.0)
        run.filt = _BatchFilter(nb)
        run.filt_rejections = np.zeros(nb, dtype=np.int64)
        run.filt_resets = np.zeros(nb, dtype=np.int64)
        run.status = np.full(nb, -1, dtype=np.int64)  # index into _STATUSES; -1: running
        run.messages = [""] * nb
        run.restoration_needed = np.zeros(nb, dtype=bool)
        run.iterations = np.zeros(nb, dtype=np.int64)
        run.monotone = np.full(nb, opt.monotone)
        run.delta_w_boost = np.zeros(nb)
        run.delta_w_last = np.zeros(nb)
        run.boosts = np.zeros(nb, dtype=np.int64)
        run.mu_bar = np.full(nb, -1.0 if opt.monotone else 0.0)
        run.theta_max = np.full(nb, np.nan)
        run.theta_min = np.zeros(nb)
        run.small_steps = np.zeros(nb, dtype=np.int64)
        run.theta_log = np.zeros((nb, opt.max_iter + 2))
        run.n_log = np.zeros(nb, dtype=np.int64)
        run.active = np.ones(nb, dtype=bool)
        if warm is not None:
            run.warm_to_central_path(warm, lo0, hi0)
        return run

    def warm_to_central_path(self, warm: WarmStart, lo0: FloatArray, hi0: FloatArray) -> None:
        """The serial method's interior point warm start, per block (serial
        ``_warm_to_central_path`` and ``_warm_duals``; the rules are module rules'): x pushed
        into the bounds by ``warm_bound_push``, the duals scaled and floored at
        ``warm_mult_push``, then every pair centred at mu_w, ``warm_mu_factor`` times the warm
        point's KKT error (the stopping test's feasibility and stationarity) for this problem."""
        opt, nb, n, m = self.opt, self.problem.batch_size, self.n, self.m
        blocks = np.arange(nb)
        push = opt.warm_bound_push
        x = _interior_start(np.asarray(warm.x, dtype=float), push, push, lo0, hi0, self.fixed)
        os_ = self.obj_scale[:, None]
        hl, hu = self.has_l, self.has_u
        self.lam = np.asarray(warm.lam_eq, dtype=float).reshape(nb, m) * os_ / self.c_scale
        zl = warm_bound_dual(np.asarray(warm.z_lower, dtype=float).reshape(nb, n), os_, push)
        zu = warm_bound_dual(np.asarray(warm.z_upper, dtype=float).reshape(nb, n), os_, push)
        zl, zu = np.where(hl, zl, 0.0), np.where(hu, zu, 0.0)
        self.x, self.zl, self.zu = x, zl, zu
        self.sl = np.where(hl, x - np.where(hl, self.lo, 0.0), 1.0)
        self.su = np.where(hu, np.where(hu, self.hi, 0.0) - x, 1.0)
        self.f, self.c = self.evaluate(x, blocks)
        self.g, self.jdata = self.derivatives(x, blocks)
        feas, stat = self.measures(blocks)[:2]
        mu_w = warm_barrier(np.maximum(feas, stat), opt.warm_mu_factor)[:, None]
        lo, hi = np.where(hl, self.lo, 0.0), np.where(hu, self.hi, 0.0)
        width = np.where(hl & hu, hi - lo, np.inf)
        cap_l = np.minimum(opt.bound_push * np.maximum(1.0, np.abs(lo)), opt.bound_frac * width)
        cap_u = np.minimum(opt.bound_push * np.maximum(1.0, np.abs(hi)), opt.bound_frac * width)
        with np.errstate(divide="ignore", invalid="ignore"):
            sl_new = np.where(hl, warm_slack(self.sl, zl, cap_l, mu_w), self.sl)
            su_new = np.where(hu, warm_slack(self.su, zu, cap_u, mu_w), self.su)
        x = x + (sl_new - self.sl) - (su_new - self.su)
        self.x = x
        self.sl = np.where(hl, x - lo, 1.0)
        self.su = np.where(hu, hi - x, 1.0)
        self.zl = np.where(hl, warm_dual(zl, self.sl, mu_w), 0.0)
        self.zu = np.where(hu, warm_dual(zu, self.su, mu_w), 0.0)
        self.f, self.c = self.evaluate(x, blocks)
        self.g, self.jdata = self.derivatives(x, blocks)

    def evaluate(self, xb: FloatArray, blocks: IntArray) -> tuple[FloatArray, FloatArray]:
        f_ = self.obj_scale[blocks] * self.problem.objective(xb, blocks)
        c_ = self.c_scale[blocks] * self.problem.eq_constraints(xb, blocks)
        return f_, c_

    def derivatives(self, xb: FloatArray, blocks: IntArray) -> tuple[FloatArray, FloatArray]:
        g_ = self.obj_scale[blocks][:, None] * self.problem.gradient(xb, blocks)
        jd = self.c_scale_j[blocks] * self.problem.eq_jacobian(xb, blocks)
        if self.any_fixed:  # (none fixed: the masks are all True, the same arrays)
            g_ = np.where(self.free[blocks], g_, 0.0)
            jd = np.where(self.j_fixed[blocks], 0.0, jd)
        return g_, jd

    def jt_times(self, jd: FloatArray, v: FloatArray) -> FloatArray:
        return scatter(jd * v[:, self.jr], self.jc, self.n)

    def gather(self, blocks: IntArray) -> dict[str, Any]:
        """The per-block arrays of _GATHERED at ``blocks`` (copies), for :meth:`measures` and
        an iteration's :class:`_Local` (gathered once for both)."""
        return {name: getattr(self, name)[blocks] for name in _GATHERED}

    def measures(
        self, blocks: IntArray, got: dict[str, Any] | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """(feas, stat, comp, rd, mu, xnorm) of the stopping test [ZM], as the serial
        method's ``measures``, per block (``got``: :meth:`gather` of ``blocks``, if made)."""
        got = self.gather(blocks) if got is None else got
        hl, hu, fr_ = got["has_l"], got["has_u"], got["free"]
        zl_, zu_, lam_ = got["zl"], got["zu"], got["lam"]
        rd = got["g"] + self.jt_times(got["jdata"], lam_) - zl_ + zu_
        if self.any_fixed:
            rd = np.where(fr_, rd, 0.0)
        gap = np.sum(np.where(hl, got["sl"] * zl_, 0.0) + np.where(hu, got["su"] * zu_, 0.0), 1)
        mu = mean_complementarity(gap, self.n_comp[blocks])
        xnorm = _rowmax(np.abs(got["x"]), fr_)
        dnorm = np.maximum(
            np.max(np.abs(lam_), axis=1, initial=0.0),
            np.maximum(np.max(zl_, axis=1, initial=0.0), np.max(zu_, axis=1, initial=0.0)),
        )
        feas, stat, comp = kkt_measures(
            np.max(np.abs(got["c"]), axis=1, initial=0.0),
            xnorm,
            np.max(np.abs(rd), axis=1, initial=0.0),
            dnorm,
            gap,
        )
        return feas, stat, comp, rd, mu, xnorm

    def finish(self, blocks: IntArray, st: SolverStatus, msg: str = "") -> None:
        """The blocks stop with status ``st``."""
        if blocks.size == 0:
            return
        self.status[blocks] = _STATUSES.index(st)
        for b in blocks.tolist():  # messages only (no arithmetic)
            self.messages[b] = msg
        self.active[blocks] = False

    def result(self) -> BatchIPMResult:
        """Final measures and unscaling."""
        opt, problem, x = self.opt, self.problem, self.x
        all_blocks = np.arange(problem.batch_size)
        feas, stat, comp, rd, _, _ = self.measures(all_blocks)
        sts = tuple(_STATUSES[i] for i in self.status)
        msgs = []
        for st_, msg in zip(sts, self.messages, strict=True):
            if st_ is SolverStatus.ITERATION_LIMIT and not msg:
                msg = f"{TERMINATION_MESSAGES[st_]} ({opt.max_iter} iterations)"
            msgs.append(msg or TERMINATION_MESSAGES[st_])
        os_ = self.obj_scale[:, None]
        lam_u = self.c_scale * self.lam / os_
        zl_u = np.where(self.has_l, self.zl, 0.0) / os_
        zu_u = np.where(self.has_u, self.zu, 0.0) / os_
        rd_u = rd / os_
        comp_abs = np.maximum(
            _rowmax(self.sl * zl_u, self.has_l), _rowmax(self.su * zu_u, self.has_u)
        )
        primal_abs = np.max(np.abs(self.c / self.c_scale), axis=1, initial=0.0)
        if np.any(self.fixed):
            # bound multipliers of the fixed variables from stationarity, split by sign (as
            # windcli/optimize/fixed.py does), on the unscaled, unmasked derivatives
            with np.errstate(all="ignore"):
                g_full = problem.gradient(x, all_blocks)
                j_full = problem.eq_jacobian(x, all_blocks)
                v = -(g_full + self.jt_times(j_full, lam_u))
            zl_u = np.where(self.fixed, np.maximum(-v, 0.0), zl_u)
            zu_u = np.where(self.fixed, np.maximum(v, 0.0), zu_u)
        return BatchIPMResult(
            status=sts,
            message=tuple(msgs),
            x=x,
            objective=self.f / self.obj_scale,
            lam_eq=lam_u,
            z_lower=zl_u,
            z_upper=zu_u,
            iterations=self.iterations,
            feasibility=feas,
            stationarity=stat,
            complementarity=comp,
            primal_abs=primal_abs,
            dual_abs=np.max(np.abs(rd_u), axis=1, initial=0.0),
            complementarity_abs=comp_abs,
            restoration_needed=self.restoration_needed,
            objective_scale=self.obj_scale,
            eq_scale=self.c_scale,
            solve_time_s=time.perf_counter() - self.t_start,
            factorisations=self.kkt.factorisations,
            polished=np.zeros(problem.batch_size, dtype=bool),
        )


def _interior_start(
    x0: FloatArray,
    push: float,
    frac: float,
    lo0: FloatArray,
    hi0: FloatArray,
    fixed: BoolArray,
) -> FloatArray:
    """The point ``x0`` (B, n) pushed into the bounds' interior [WB06, (3.6)] (free variables:
    kappa_1 = ``push``, kappa_2 = ``frac``), the fixed ones at their value."""
    nb, n = lo0.shape
    free = ~fixed
    x = np.array(x0, dtype=float).reshape(nb, n)
    width = np.where(np.isfinite(lo0) & np.isfinite(hi0), hi0 - lo0, np.inf)
    with np.errstate(invalid="ignore"):
        push_l = np.minimum(push * np.maximum(1.0, np.abs(lo0)), frac * width)
        push_u = np.minimum(push * np.maximum(1.0, np.abs(hi0)), frac * width)
    fl = np.isfinite(lo0) & free
    fu = np.isfinite(hi0) & free
    x = np.where(fl, np.maximum(x, lo0 + np.where(fl, push_l, 0.0)), x)
    x = np.where(fu, np.minimum(x, hi0 - np.where(fu, push_u, 0.0)), x)
    return np.where(fixed, lo0, x)


def _active_blocks(run: _BatchRun) -> _Local | None:
    """Measure the running blocks, stop those that are done (non-finite measures, converged,
    iteration limit) and return the others' arrays for this iteration (None: none is left)."""
    opt = run.opt
    idx = np.flatnonzero(run.active)
    if idx.size == 0:
        return None
    got = run.gather(idx)
    feas, stat, comp, rd, mu, xnorm = run.measures(idx, got)
    bad = ~(np.isfinite(feas) & np.isfinite(stat) & np.isfinite(comp))
    run.finish(idx[bad], SolverStatus.NUMERICAL_FAILURE, "Non-finite residuals.")
    conv = ~bad & converged(feas, stat, comp, opt.tol)
    run.finish(idx[conv], SolverStatus.OPTIMAL)
    lim = ~bad & ~conv & (run.iterations[idx] >= opt.max_iter)
    run.finish(idx[lim], SolverStatus.ITERATION_LIMIT)
    keep = ~(bad | conv | lim)
    if not np.all(keep):  # (all running on: the gathered arrays as they are)
        idx = idx[keep]
        feas, stat, comp, rd, mu, xnorm = (a[keep] for a in (feas, stat, comp, rd, mu, xnorm))
        got = {name: a[keep] for name, a in got.items()}
    if idx.size == 0:
        return None
    run.iterations[idx] += 1
    nc = run.n_comp[idx]
    return _Local(
        hl=got["has_l"],
        hu=got["has_u"],
        fr=got["free"],
        sl=got["sl"],
        su=got["su"],
        zl=got["zl"],
        zu=got["zu"],
        c=got["c"],
        f=got["f"],
        rd=rd,
        n=run.n,
        idx=idx,
        pos=np.arange(idx.size),
        x=got["x"],
        lam=got["lam"],
        g=got["g"],
        jd=got["jdata"],
        feas=feas,
        stat=stat,
        comp=comp,
        mu=mu,
        xnorm=xnorm,
        nc=nc,
        mu_min=barrier_floor(xnorm, nc, opt.mu_min_factor, opt.tol),
        any_fixed=run.any_fixed,
    )


def _factorise(run: _BatchRun, a: _Local) -> tuple[FloatArray, BoolArray]:
    """The KKT matrices factorised with the inertia correction [WB06, Alg. IC], per block:
    (delta_w of each block's factor, inertia failed)."""
    opt, idx, k = run.opt, a.idx, a.idx.size
    w = run.problem.lagrangian_hessian(a.x, idx, run.obj_scale[idx], run.c_scale[idx] * a.lam)
    sig = np.where(a.hl, a.zl / a.sl, 0.0) + np.where(a.hu, a.zu / a.su, 0.0)
    if run.any_fixed:  # (none fixed: the masks are all True, the same arrays)
        w = np.where(run.h_fixed[idx], 0.0, w)
        sig = np.where(a.fr, sig, 1.0)
    run.kkt.begin(w, sig, a.jd, a.fr, idx)
    dw = run.delta_w_boost[idx].copy()
    _, right = run.kkt.factorise_with(dw, a.pos)
    corrected = np.zeros(k, dtype=bool)
    wrong = np.flatnonzero(~right)
    if wrong.size:
        corrected[wrong] = True
        last = run.delta_w_last[idx][wrong]
        dw[wrong] = first_correction(dw[wrong], last, opt.delta_w_init)
        grow = correction_growth(last)
        while wrong.size:
            _, right_w = run.kkt.factorise_with(dw[wrong], wrong)
            still = ~right_w
            dw[wrong[still]] *= grow[still]
            over = dw[wrong] > opt.delta_w_max
            keep_w = still & ~over
            wrong, grow = wrong[keep_w], grow[keep_w]
    inertia_failed = dw > opt.delta_w_max
    run.delta_w_last[idx] = np.where(corrected & ~inertia_failed, dw, run.delta_w_last[idx])
    if opt.nonconvex_monotone:
        # a nonconvex region: the monotone mode from here, at the current mu (rules.py)
        enter = np.flatnonzero(enters_monotone(run.monotone[idx], corrected) & ~inertia_failed)
        if enter.size:
            run.monotone[idx[enter]] = True
            run.mu_bar[idx[enter]] = monotone_start(a.mu[enter], a.mu_min[enter])
            run.filt.clear(idx[enter])
    return dw, inertia_failed


def _corrector_rhs(run: _BatchRun, a: _Local) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(r_l, r_u, target): the barrier target of Mehrotra's predictor-corrector [Meh92] or of
    the monotone mode [WB06, sec. 2.1], and the complementarity right-hand sides it gives."""
    opt, hl, hu, sl, su, zl, zu = run.opt, a.hl, a.hu, a.sl, a.su, a.zl, a.zu
    mono, mu, mu_min = run.monotone[a.idx], a.mu, a.mu_min
    # predictor (affine scaling, sigma = 0) for the predictor-corrector blocks
    dx_a, _, dzl_a, dzu_a = _direction(
        a, run.kkt, a.pos, np.where(hl, sl * zl, 0.0), np.where(hu, su * zu, 0.0)
    )
    a_p, a_d = _steps(a, dx_a, dzl_a, dzu_a, np.ones(a.idx.size))
    mu_aff = np.sum(
        np.where(hl, (sl + a_p[:, None] * dx_a) * (zl + a_d[:, None] * dzl_a), 0.0)
        + np.where(hu, (su - a_p[:, None] * dx_a) * (zu + a_d[:, None] * dzu_a), 0.0),
        axis=1,
    ) / np.maximum(a.nc, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        _, target_pc = mehrotra_centring(
            mu_aff, mu, a.feas, a.comp, a.nc, opt.tol, opt.sigma_min, opt.sigma_max, mu_min
        )
    target = np.where(mono, _monotone_target(run, a), target_pc)
    so = np.where(mono, 0.0, 1.0)[:, None]  # second-order term only for predictor-corrector
    r_l = np.where(hl, sl * zl + so * dx_a * dzl_a - target[:, None], 0.0)
    r_u = np.where(hu, su * zu - so * dx_a * dzu_a - target[:, None], 0.0)
    return r_l, r_u, target


def _monotone_target(run: _BatchRun, a: _Local) -> FloatArray:
    """mu_bar of the blocks in monotone (Fiacco-McCormick) mode, decreased while its barrier
    problem is solved to 10 mu_bar [WB06, (7)] (the filter of a block whose mu_bar decreased
    is cleared)."""
    idx, mono, mu_min = a.idx, run.monotone[a.idx], a.mu_min
    mb = run.mu_bar[idx].copy()
    mb = np.where(mono & (mb < 0.0), monotone_start(a.mu, mu_min), mb)
    if not np.any(mono):
        return mb
    decreased = np.zeros(idx.size, dtype=bool)
    stat = a.stat
    if run.opt.nonconvex_monotone:
        # the barrier error's stationarity scaled by the mean multiplier [WB06, (5)], not the
        # largest (rules.barrier_stationarity)
        dual_sum = np.sum(np.abs(a.lam), axis=1) + np.sum(a.zl, axis=1) + np.sum(a.zu, axis=1)
        rd_max = np.max(np.abs(a.rd), axis=1, initial=0.0)
        stat = barrier_stationarity(rd_max, dual_sum, run.m + a.nc)
    while True:
        dev = np.maximum(
            _rowmax(np.abs(a.sl * a.zl - mb[:, None]), a.hl),
            _rowmax(np.abs(a.su * a.zu - mb[:, None]), a.hu),
        )
        err = np.maximum(np.maximum(a.feas, stat), dev / (1.0 + a.xnorm))
        dec = mono & (mb > mu_min) & (err <= 10.0 * mb)
        if not np.any(dec):
            break
        mb = np.where(dec, monotone_decrease(mb, mu_min), mb)
        decreased |= dec
    run.mu_bar[idx] = np.where(mono, mb, run.mu_bar[idx])
    run.filt.clear(idx[decreased])
    return mb


@dataclass
class _Trial:
    """The line search's outcome per active block."""

    accepted: BoolArray
    f_type: BoolArray  #: accepted by the Armijo rule (no filter entry)
    alpha: FloatArray  #: primal step length taken
    x: FloatArray  #: the accepted point
    f: FloatArray
    c: FloatArray
    step_x: FloatArray  #: x_new - x (with the second-order correction if one was taken)


def _line_search(
    run: _BatchRun,
    a: _Local,
    dx: FloatArray,
    tau: FloatArray,
    ap_max: FloatArray,
    target: FloatArray,
    inertia_failed: BoolArray,
) -> _Trial:
    """The filter line search [WB06, sec. 2.3] per block: the full step alone (with one
    second-order correction), then LS_TRIALS backtracks of every pending block in one
    evaluation (the first acceptable one is taken: the serial sequence, batched)."""
    opt, idx, k, n = run.opt, a.idx, a.idx.size, run.n
    _reference(run, a, dx, target)
    tr = _Trial(
        np.zeros(k, dtype=bool), np.zeros(k, dtype=bool), ap_max.copy(), a.x.copy(),
        a.f.copy(), a.c.copy(), np.zeros((k, n)),
    )  # fmt: skip
    due = np.flatnonzero(filter_reset_due(run.filt_rejections[idx], run.filt_resets[idx]))
    if due.size:  # the filter reset heuristic (rules.filter_reset_due)
        run.filt.clear(idx[due])
        run.filt_resets[idx[due]] += 1
        run.filt_rejections[idx[due]] = 0
    filtered = np.zeros(k, dtype=bool)  # the full step rejected by the filter itself
    pend = a.pos[~inertia_failed]
    bt = 0
    while pend.size and bt < opt.max_backtracks:
        nj = 1 if bt == 0 else min(LS_TRIALS, opt.max_backtracks - bt)
        mult = opt.backtrack ** np.arange(nj)
        # every block's full step (the usual first trial): the rows as they are, not gathered
        rows: IntArray | slice = slice(None) if bt == 0 and pend.size == k else np.repeat(pend, nj)
        al = (tr.alpha[pend][:, None] * mult[None, :]).ravel()
        stp = al[:, None] * dx[rows]
        x_try = a.x[rows] + stp
        f_try, c_try = run.evaluate(x_try, idx[rows])
        th_try = np.sum(np.abs(c_try), axis=1)
        ph_try = _barrier(a, rows, f_try, stp)
        acc, ft = _acceptable(a, run.filt, idx, opt.armijo_eta, rows, al, f_try, th_try, ph_try)
        if bt == 0:
            filtered[pend] = (
                ~acc
                & np.isfinite(th_try)
                & (th_try <= a.th_max[pend])
                & ~run.filt.allows(idx[pend], th_try, f_try)
            )
            soc = np.flatnonzero(~acc & (th_try >= a.theta0[pend]))
            if soc.size:
                _second_order_correction(run, a, tr, pend[soc], stp[soc], c_try[soc], tau)
        acc2d = acc.reshape(-1, nj)
        hit_b = np.flatnonzero(acc2d.any(axis=1))
        sel = hit_b * nj + np.argmax(acc2d[hit_b], axis=1)
        rh = pend[hit_b]
        tr.accepted[rh] = True
        tr.f_type[rh] = ft[sel]
        tr.alpha[rh] = al[sel]
        tr.x[rh], tr.f[rh], tr.c[rh] = x_try[sel], f_try[sel], c_try[sel]
        tr.step_x[rh] = stp[sel]
        pend = pend[~tr.accepted[pend]]
        tr.alpha[pend] *= opt.backtrack**nj
        bt += nj
    run.filt_rejections[idx] = np.where(filtered, run.filt_rejections[idx] + 1, 0)
    return tr


def _reference(run: _BatchRun, a: _Local, dx: FloatArray, target: FloatArray) -> None:
    """The line search's view of the current points: theta, its limits, the barrier function,
    its slope along dx and its round-off level (set on ``a``)."""
    idx = a.idx
    mu_t = np.maximum(target, 0.0)
    theta0 = np.sum(np.abs(a.c), axis=1)
    first = np.isnan(run.theta_max[idx])
    run.theta_max[idx[first]], run.theta_min[idx[first]] = infeasibility_limits(theta0[first])
    mt = mu_t[:, None]
    gbar = (
        a.g - np.where(a.hl & (mt > 0), mt / a.sl, 0.0) + np.where(a.hu & (mt > 0), mt / a.su, 0.0)
    )
    a.mu_t, a.theta0, a.th_max, a.th_min = mu_t, theta0, run.theta_max[idx], run.theta_min[idx]
    a.slope = np.sum(gbar * dx, axis=1)
    a.phi0 = _barrier(a, slice(None), a.f, 0.0)  # at x itself: x + 0.0, as x + zeros
    a.noise = round_off(a.phi0)


def _second_order_correction(
    run: _BatchRun,
    a: _Local,
    tr: _Trial,
    rs: IntArray,
    stp: FloatArray,
    c_try: FloatArray,
    tau: FloatArray,
) -> None:
    """One second-order correction of the full step (Maratos effect) [WB06, sec. 2.4] for the
    blocks at ``rs`` whose full step was rejected without reducing theta."""
    n, idx = run.n, a.idx
    rhs = np.hstack([np.zeros((rs.size, n)), -c_try])
    corr = run.kkt.solve(rhs, rs)[:, :n]
    if a.any_fixed:
        corr = np.where(a.fr[rs], corr, 0.0)
    dx_soc = stp + corr
    a_soc = np.minimum(
        _ftb(a.sl[rs], dx_soc, a.hl[rs], tau[rs]), _ftb(a.su[rs], -dx_soc, a.hu[rs], tau[rs])
    )
    use = np.flatnonzero(a_soc >= 1.0)
    if not use.size:
        return
    r2 = rs[use]
    x_soc = a.x[r2] + dx_soc[use]
    f_soc, c_soc = run.evaluate(x_soc, idx[r2])
    th_soc = np.sum(np.abs(c_soc), axis=1)
    ph_soc = _barrier(a, r2, f_soc, dx_soc[use])
    acc2, ft2 = _acceptable(
        a, run.filt, idx, run.opt.armijo_eta, r2, tr.alpha[r2], f_soc, th_soc, ph_soc
    )
    good = np.flatnonzero(acc2)
    rg = r2[good]
    tr.accepted[rg] = True
    tr.f_type[rg] = ft2[good]
    tr.x[rg], tr.f[rg], tr.c[rg] = x_soc[good], f_soc[good], c_soc[good]
    tr.step_x[rg] = dx_soc[use][good]


def _safeguards(
    run: _BatchRun, a: _Local, tr: _Trial, dw: FloatArray, inertia_failed: BoolArray
) -> BoolArray:
    """The stall test, then the failures: inertia, then the safeguards of the serial method
    (stronger regularisation, monotone mode; where the serial method would restore, the block
    stops with ``restoration_needed``). Returns the blocks whose step is not taken for a
    failed search."""
    opt, idx, feas = run.opt, a.idx, a.feas
    n_log = run.n_log
    run.theta_log[idx, n_log[idx]] = a.theta0
    n_log[idx] += 1
    can_restore = opt.restoration & (feas > opt.tol)
    ref = np.maximum(n_log[idx] - 1 - opt.stall_window, 0)
    big_mult = (
        np.maximum(
            np.max(np.abs(a.lam), axis=1, initial=0.0),
            np.maximum(np.max(a.zl, axis=1, initial=0.0), np.max(a.zu, axis=1, initial=0.0)),
        )
        > opt.stall_multiplier
    )
    stall = stalled(
        can_restore, n_log[idx], opt.stall_window, feas, opt.stall_feasibility, a.theta0,
        run.theta_log[idx, ref],
    ) & big_mult  # fmt: skip
    run.finish(
        idx[inertia_failed],
        SolverStatus.NUMERICAL_FAILURE,
        "The KKT matrix could not be made to have the right inertia.",
    )
    failed = (~tr.accepted | stall) & ~inertia_failed
    boost = failed & ~stall & (run.boosts[idx] < opt.max_boosts)
    bi = idx[boost]
    run.boosts[bi] += 1
    run.delta_w_boost[bi] = boosted(dw[boost], run.delta_w_boost[bi], opt.delta_w_init)
    to_mono = failed & ~stall & ~boost & ~run.monotone[idx]
    mi = idx[to_mono]
    run.monotone[mi] = True
    run.mu_bar[mi] = monotone_restart(
        a.mu[to_mono], feas[to_mono], a.stat[to_mono], a.mu_min[to_mono]
    )
    run.filt.clear(mi)
    run.boosts[mi] = 0
    run.delta_w_boost[mi] = 0.0
    give_up = failed & ~boost & ~to_mono
    gu = idx[give_up & can_restore]
    run.restoration_needed[gu] = True
    run.finish(gu, SolverStatus.NUMERICAL_FAILURE, RESTORATION_MESSAGE)
    gn = give_up & ~can_restore
    if np.any(gn):
        inf_stat = _infeasibility_stationary(a.jd[gn], a.c[gn], run.jt_times) & (feas[gn] > opt.tol)
        run.finish(idx[gn][inf_stat], SolverStatus.LOCALLY_INFEASIBLE)
        run.finish(
            idx[gn][~inf_stat],
            SolverStatus.NUMERICAL_FAILURE,
            "The line search could not find an acceptable step.",
        )
    return failed


def _take_steps(
    run: _BatchRun,
    a: _Local,
    tr: _Trial,
    failed: BoolArray,
    inertia_failed: BoolArray,
    dlam: FloatArray,
    dzl: FloatArray,
    dzu: FloatArray,
    ad_max: FloatArray,
) -> None:
    """The accepted steps: the primal step of the line search, the duals by the dual step
    bound, the bound duals kept near the primal ones [WB06, (16)]; then the test of five
    steps in a row below 1e-10."""
    opt = run.opt
    acc_rows = np.flatnonzero(~failed & ~inertia_failed)
    if acc_rows.size == 0:
        return
    # every block stepping (the usual case): the rows as they are, not gathered copies
    sel: IntArray | slice = slice(None) if acc_rows.size == a.idx.size else acc_rows
    ai = a.idx[sel]
    run.delta_w_boost[ai] = relaxed_boost(run.delta_w_boost[ai])
    run.boosts[ai] = 0
    htype = ~tr.f_type[sel]  # h-type steps: remember where we were [WB06, (22)]
    run.filt.augment(ai[htype], a.theta0[sel][htype], a.f[sel][htype])
    st_x = tr.step_x[sel]
    run.x[ai] = tr.x[sel]
    run.f[ai], run.c[ai] = tr.f[sel], tr.c[sel]
    hla, hua = a.hl[sel], a.hu[sel]
    sl_n = np.where(hla, a.sl[sel] + st_x, 1.0)
    su_n = np.where(hua, a.su[sel] - st_x, 1.0)
    ap = tr.alpha[sel]
    ad = ad_max[sel][:, None]
    run.lam[ai] = a.lam[sel] + ap[:, None] * dlam[sel]
    zl_n = np.where(hla, a.zl[sel] + ad * dzl[sel], 0.0)
    zu_n = np.where(hua, a.zu[sel] + ad * dzu[sel], 0.0)
    gap = np.sum(np.where(hla, sl_n * zl_n, 0.0) + np.where(hua, su_n * zu_n, 0.0), axis=1)
    mu_new = mean_complementarity(gap, a.nc[sel])
    ks = opt.kappa_sigma
    pm = (mu_new > 0)[:, None]
    mn = mu_new[:, None]
    zl_n = np.where(pm & hla, dual_safeguard(zl_n, sl_n, mn, ks), zl_n)
    zu_n = np.where(pm & hua, dual_safeguard(zu_n, su_n, mn, ks), zu_n)
    run.sl[ai], run.su[ai], run.zl[ai], run.zu[ai] = sl_n, su_n, zl_n, zu_n
    run.g[ai], run.jdata[ai] = run.derivatives(run.x[ai], ai)
    run.small_steps[ai] = np.where(ap < 1e-10, run.small_steps[ai] + 1, 0)
    tiny = ai[run.small_steps[ai] >= 5]
    if tiny.size:
        fe = run.measures(tiny)[0]
        inf_stat = _infeasibility_stationary(run.jdata[tiny], run.c[tiny], run.jt_times) & (
            fe > opt.tol
        )
        run.finish(tiny[inf_stat], SolverStatus.LOCALLY_INFEASIBLE)
        run.finish(
            tiny[~inf_stat],
            SolverStatus.NUMERICAL_FAILURE,
            "The step length stayed below 1e-10 for five iterations.",
        )


_STATUSES: list[SolverStatus] = list(SolverStatus)
#: the run's per-block arrays an iteration reads (_BatchRun.gather)
_GATHERED = ("has_l", "has_u", "free", "sl", "su", "zl", "zu", "c", "f", "x", "lam", "g", "jdata")


def _row_max_batched(values: FloatArray, rows: IntArray, m: int) -> FloatArray:
    """(k, m): the largest of ``values[:, e]`` over the entries e of each row (0 if none)."""
    out = np.zeros((values.shape[0], m))
    if rows.size == 0 or m == 0:
        return out
    order = np.argsort(rows, kind="stable")
    r = rows[order]
    starts = np.flatnonzero(np.concatenate([[True], r[1:] != r[:-1]]))
    out[:, r[starts]] = np.maximum.reduceat(values[:, order], starts, axis=1)
    return out


def _infeasibility_stationary(jd: FloatArray, c: FloatArray, jt_times: object) -> BoolArray:
    """Per block: x (nearly) stationary for ||c||^2 with c != 0, i.e. ||J^T c|| <= 1e-6 ||c||."""
    assert callable(jt_times)
    cn = np.linalg.norm(c, axis=1)
    jtc = np.linalg.norm(jt_times(jd, c), axis=1)
    return np.asarray((cn > 0.0) & (jtc <= 1e-6 * cn))

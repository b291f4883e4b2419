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
their blocks) is kept for comparison.

What is not batched: the restoration phase [WB06, sec. 3.3] and the warm start. A block that
would enter restoration (line search failed after the safeguards, or the stall test) stops with
``restoration_needed`` set, for the caller to solve it with the serial method. Inequalities
h(x) <= 0 are not supported (the dispatch problem has none).

Fixed variables (l_b = u_b, e.g. a stopped turbine's P and Q in some steps only) are handled per
block inside the method: the variable keeps its value, has no barrier term, its row and column
of the KKT matrix are the identity's, and it is left out of every norm, as the serial adapter
(windcli/optimize/fixed.py) takes it out of the problem. Its bound multipliers at the end are
those stationarity gives it, split by sign as there.

References: those of :mod:`windcli.optimize.ipm.serial` ([Meh92], [WB06], [ZM], [Van95]).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from windcli.core.status import TERMINATION_MESSAGES, SolverStatus
from windcli.core.types import BoolArray, FloatArray, IntArray
from windcli.optimize.ipm.filter import DELTA, EPS, GAMMA_F, GAMMA_THETA, S_PHI, S_THETA
from windcli.optimize.ipm.interface import BatchIPMResult, BatchNonlinearProgram, IPMOptions
from windcli.optimize.ipm.linalg import (
    BatchLDL,
    BlockKKT,
    NullSpaceKKT,
    PerPathKKT,
    ldl_path,
    scatter,
)
from windcli.optimize.ipm.state import relaxed_bounds
from windcli.optimize.scaling import SCALE_MAX, SCALE_MIN

#: backtracks evaluated together after a rejected full step (one problem evaluation for all)
LS_TRIALS = 4

__all__ = [
    "BatchIPMResult",
    "BatchLDL",
    "BatchNonlinearProgram",
    "BlockKKT",
    "NullSpaceKKT",
    "ldl_path",
    "solve_batch_ipm",
]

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
        self.theta[blocks, pos] = (1 - GAMMA_THETA) * theta
        self.f[blocks, pos] = f - GAMMA_F * theta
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
    mu_t: FloatArray = field(default_factory=lambda: np.zeros(0))  #: barrier target
    theta0: FloatArray = field(default_factory=lambda: np.zeros(0))  #: ||c||_1
    th_max: FloatArray = field(default_factory=lambda: np.zeros(0))
    th_min: FloatArray = field(default_factory=lambda: np.zeros(0))
    slope: FloatArray = field(default_factory=lambda: np.zeros(0))  #: barrier slope along dx
    sw: FloatArray = field(default_factory=lambda: np.zeros(0))  #: (-slope)^s_phi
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
    rhs_x = np.where(fr, rhs_x, 0.0)
    sol = kkt.solve(np.hstack([rhs_x, -loc.c]), pos)
    dx, dlam = sol[:, :n], sol[:, n:]
    dx = np.where(fr, dx, 0.0)
    dzl = np.where(hl, -(r_l + loc.zl * dx) / loc.sl, 0.0)
    dzu = np.where(hu, (-r_u + loc.zu * dx) / loc.su, 0.0)
    return dx, dlam, dzl, dzu


def _steps(
    loc: _Local, dx: FloatArray, dzl: FloatArray, dzu: FloatArray, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(primal, dual) fraction-to-the-boundary step bounds per block."""
    hl, hu = loc.hl, loc.hu
    ap = np.minimum(_ftb(loc.sl, dx, hl, tau), _ftb(loc.su, -dx, hu, tau))
    ad = np.minimum(_ftb(loc.zl, dzl, hl, tau), _ftb(loc.zu, dzu, hu, tau))
    return ap, ad


def _barrier(loc: _Local, rows: IntArray, f_: FloatArray, step: FloatArray) -> FloatArray:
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
    rows: IntArray,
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
    ftype = (
        (slope < 0)
        & (theta0 <= loc.th_min[rows])
        & (alpha * loc.sw[rows] > DELTA * theta0**S_THETA)
    )
    acc_f = ph <= loc.phi0[rows] + eta * alpha * slope + noise
    acc_h = (th <= (1 - GAMMA_THETA) * theta0) | (f_ <= loc.f[rows] - GAMMA_F * theta0 + noise)
    return fine & np.where(ftype, acc_f, acc_h), fine & ftype


# ---------------------------------------------------------------------------- the method
def solve_batch_ipm(
    problem: BatchNonlinearProgram, options: IPMOptions | None = None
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
        stall_window, stall_feasibility, stall_multiplier, monotone. Ignored: the warm-start,
        dense_threshold (always the block-sparse path) and restoration-phase tuning.

    Returns
    -------
    BatchIPMResult
    """
    opt = options or IPMOptions()
    t_start = time.perf_counter()
    n, m, nb = problem.n, problem.m, problem.batch_size
    jr, jc = (np.asarray(a, dtype=np.int64) for a in problem.jacobian_pattern)
    hr, hc = (np.asarray(a, dtype=np.int64) for a in problem.hessian_pattern)
    all_blocks = np.arange(nb)

    lo0 = np.asarray(problem.x_lower, dtype=float).reshape(nb, n)
    hi0 = np.asarray(problem.x_upper, dtype=float).reshape(nb, n)
    fixed = np.isfinite(lo0) & (lo0 == hi0)
    free = ~fixed
    # bounds relaxed by bound_relax * max(1, |bound|) [WB06, sec. 3.5]
    lo, hi = relaxed_bounds(lo0, hi0, opt.bound_relax)
    has_l = np.isfinite(lo) & free
    has_u = np.isfinite(hi) & free
    n_comp = (np.sum(has_l, axis=1) + np.sum(has_u, axis=1)).astype(float)
    j_fixed = fixed[:, jc]  # Jacobian entries in fixed columns (zeroed in the KKT)
    h_fixed = fixed[:, hr] | fixed[:, hc]

    # ---- interior initial point [WB06, (3.6)] (free variables), fixed ones at their value
    x = np.array(problem.initial_point(), dtype=float).reshape(nb, n)
    width = np.where(np.isfinite(lo0) & np.isfinite(hi0), hi0 - lo0, np.inf)
    with np.errstate(invalid="ignore"):
        push_l = np.minimum(opt.bound_push * np.maximum(1.0, np.abs(lo0)), opt.bound_frac * width)
        push_u = np.minimum(opt.bound_push * np.maximum(1.0, np.abs(hi0)), opt.bound_frac * width)
    fl = np.isfinite(lo0) & free
    fu = np.isfinite(hi0) & free
    x = np.where(fl, np.maximum(x, lo0 + np.where(fl, push_l, 0.0)), x)
    x = np.where(fu, np.minimum(x, hi0 - np.where(fu, push_u, 0.0)), x)
    x = np.where(fixed, lo0, x)

    # ---- scaling from the derivatives at x0 [WB06, sec. 3.8], free columns only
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

    def evaluate(xb: FloatArray, blocks: IntArray) -> tuple[FloatArray, FloatArray]:
        f_ = obj_scale[blocks] * problem.objective(xb, blocks)
        c_ = c_scale[blocks] * problem.eq_constraints(xb, blocks)
        return f_, c_

    def derivatives(xb: FloatArray, blocks: IntArray) -> tuple[FloatArray, FloatArray]:
        g_ = obj_scale[blocks][:, None] * problem.gradient(xb, blocks)
        g_ = np.where(free[blocks], g_, 0.0)
        jd = c_scale[blocks][:, jr] * problem.eq_jacobian(xb, blocks)
        jd = np.where(j_fixed[blocks], 0.0, jd)
        return g_, jd

    f, c = evaluate(x, all_blocks)
    g, jdata = derivatives(x, all_blocks)
    sl = np.where(has_l, x - np.where(has_l, lo, 0.0), 1.0)  # 1 where there is no bound
    su = np.where(has_u, np.where(has_u, hi, 0.0) - x, 1.0)
    lam = np.zeros((nb, m))
    zl = np.where(has_l, opt.z_init, 0.0)
    zu = np.where(has_u, opt.z_init, 0.0)

    basis_attr = getattr(problem, "basis_columns", None)
    basis = None if basis_attr is None else np.asarray(basis_attr, dtype=np.int64)
    kkt = PerPathKKT(n, m, (hr, hc), (jr, jc), fixed, basis, opt)
    filt = _BatchFilter(nb)
    status = np.full(nb, -1, dtype=np.int64)  # index into _STATUSES; -1: running
    messages = [""] * nb
    restoration_needed = np.zeros(nb, dtype=bool)
    iterations = np.zeros(nb, dtype=np.int64)
    monotone = np.full(nb, opt.monotone)
    delta_w_boost = np.zeros(nb)
    delta_w_last = np.zeros(nb)
    boosts = np.zeros(nb, dtype=np.int64)
    mu_bar = np.full(nb, -1.0 if opt.monotone else 0.0)
    theta_max = np.full(nb, np.nan)
    theta_min = np.zeros(nb)
    small_steps = np.zeros(nb, dtype=np.int64)
    theta_log = np.zeros((nb, opt.max_iter + 2))
    n_log = np.zeros(nb, dtype=np.int64)
    active = np.ones(nb, dtype=bool)

    def jt_times(jd: FloatArray, v: FloatArray) -> FloatArray:
        return scatter(jd * v[:, jr], jc, n)

    def j_times(jd: FloatArray, v: FloatArray) -> FloatArray:
        return scatter(jd * v[:, jc], jr, m)

    def measures(
        blocks: IntArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        hl, hu, fr_ = has_l[blocks], has_u[blocks], free[blocks]
        zl_, zu_ = zl[blocks], zu[blocks]
        rd = g[blocks] + jt_times(jdata[blocks], lam[blocks]) - zl_ + zu_
        rd = np.where(fr_, rd, 0.0)
        gap = np.sum(np.where(hl, sl[blocks] * zl_, 0.0) + np.where(hu, su[blocks] * zu_, 0.0), 1)
        nc = n_comp[blocks]
        mu = np.where(nc > 0, gap / np.maximum(nc, 1.0), 0.0)
        xnorm = _rowmax(np.abs(x[blocks]), fr_)
        dnorm = np.maximum(
            np.max(np.abs(lam[blocks]), axis=1, initial=0.0),
            np.maximum(np.max(zl_, axis=1, initial=0.0), np.max(zu_, axis=1, initial=0.0)),
        )
        feas = np.max(np.abs(c[blocks]), axis=1, initial=0.0) / (1.0 + xnorm)
        stat = np.max(np.abs(rd), axis=1, initial=0.0) / (1.0 + dnorm)
        comp = gap / (1.0 + xnorm)
        return feas, stat, comp, rd, mu, xnorm

    def finish(blocks: IntArray, st: SolverStatus, msg: str = "") -> None:
        if blocks.size == 0:
            return
        status[blocks] = _STATUSES.index(st)
        for b in blocks.tolist():  # messages only (no arithmetic)
            messages[b] = msg
        active[blocks] = False

    while True:
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        feas, stat, comp, rd, mu, xnorm = measures(idx)
        bad = ~(np.isfinite(feas) & np.isfinite(stat) & np.isfinite(comp))
        finish(idx[bad], SolverStatus.NUMERICAL_FAILURE, "Non-finite residuals.")
        conv = ~bad & (feas <= opt.tol) & (stat <= opt.tol) & (comp <= opt.tol)
        finish(idx[conv], SolverStatus.OPTIMAL)
        lim = ~bad & ~conv & (iterations[idx] >= opt.max_iter)
        finish(idx[lim], SolverStatus.ITERATION_LIMIT)
        keep = ~(bad | conv | lim)
        idx = idx[keep]
        feas, stat, comp, rd, mu, xnorm = (a[keep] for a in (feas, stat, comp, rd, mu, xnorm))
        k = idx.size
        if k == 0:
            break
        iterations[idx] += 1
        pos = np.arange(k)
        hl, hu, fr_ = has_l[idx], has_u[idx], free[idx]
        x_a, sl_a, su_a, zl_a, zu_a = x[idx], sl[idx], su[idx], zl[idx], zu[idx]
        lam_a, c_a, f_a, g_a, jd_a = lam[idx], c[idx], f[idx], g[idx], jdata[idx]

        # ---- KKT matrices; inertia correction [WB06, Alg. IC], per block
        w = problem.lagrangian_hessian(x_a, idx, obj_scale[idx], c_scale[idx] * lam_a)
        w = np.where(h_fixed[idx], 0.0, w)
        sig = np.where(hl, zl_a / sl_a, 0.0) + np.where(hu, zu_a / su_a, 0.0)
        kkt.begin(w, np.where(fr_, sig, 1.0), jd_a, fr_, idx)
        dw = delta_w_boost[idx].copy()
        _, right = kkt.factorise_with(dw, pos)
        corrected = np.zeros(k, dtype=bool)
        wrong = np.flatnonzero(~right)
        if wrong.size:
            corrected[wrong] = True
            last = delta_w_last[idx][wrong]
            dw[wrong] = np.maximum(
                dw[wrong], np.where(last == 0.0, opt.delta_w_init, np.maximum(1e-20, last / 3.0))
            )
            grow = np.where(last == 0.0, 100.0, 8.0)
            while wrong.size:
                _, right_w = kkt.factorise_with(dw[wrong], wrong)
                still = ~right_w
                dw[wrong[still]] *= grow[still]
                over = dw[wrong] > opt.delta_w_max
                keep_w = still & ~over
                wrong, grow = wrong[keep_w], grow[keep_w]
        inertia_failed = dw > opt.delta_w_max
        delta_w_last[idx] = np.where(corrected & ~inertia_failed, dw, delta_w_last[idx])

        # ---- barrier target: Mehrotra's predictor-corrector [Meh92] or the monotone mode
        mu_min = opt.mu_min_factor * opt.tol * (1.0 + xnorm) / np.maximum(n_comp[idx], 1.0)
        mono = monotone[idx]
        loc = _Local(hl, hu, fr_, sl_a, su_a, zl_a, zu_a, c_a, f_a, rd, n)

        # predictor (affine scaling, sigma = 0) for the predictor-corrector blocks
        dx_a, _, dzl_a, dzu_a = _direction(
            loc, kkt, pos, np.where(hl, sl_a * zl_a, 0.0), np.where(hu, su_a * zu_a, 0.0)
        )
        a_p, a_d = _steps(loc, dx_a, dzl_a, dzu_a, np.ones(k))
        nc = n_comp[idx]
        mu_aff = np.sum(
            np.where(hl, (sl_a + a_p[:, None] * dx_a) * (zl_a + a_d[:, None] * dzl_a), 0.0)
            + np.where(hu, (su_a - a_p[:, None] * dx_a) * (zu_a + a_d[:, None] * dzu_a), 0.0),
            axis=1,
        ) / np.maximum(nc, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            sigma = np.where(
                mu > 0, (np.maximum(mu_aff, 0.0) / np.where(mu > 0, mu, 1.0)) ** 3, 0.0
            )
        sigma = np.where(feas > 1e3 * np.maximum(comp, opt.tol), np.maximum(sigma, 0.1), sigma)
        sigma = np.where(nc > 0, np.clip(sigma, opt.sigma_min, opt.sigma_max), 0.0)
        target_pc = np.maximum(sigma * mu, np.minimum(mu, mu_min))
        # monotone (Fiacco-McCormick) mode [WB06, sec. 2.1, (7)]
        mb = mu_bar[idx].copy()
        mb = np.where(mono & (mb < 0.0), np.maximum(mu, mu_min), mb)
        decreased = np.zeros(k, dtype=bool)
        if np.any(mono):
            while True:
                dev = np.maximum(
                    _rowmax(np.abs(sl_a * zl_a - mb[:, None]), hl),
                    _rowmax(np.abs(su_a * zu_a - mb[:, None]), hu),
                )
                err = np.maximum(np.maximum(feas, stat), dev / (1.0 + xnorm))
                dec = mono & (mb > mu_min) & (err <= 10.0 * mb)
                if not np.any(dec):
                    break
                mb = np.where(dec, np.maximum(mu_min, np.minimum(0.2 * mb, mb**1.5)), mb)
                decreased |= dec
            mu_bar[idx] = np.where(mono, mb, mu_bar[idx])
            filt.clear(idx[decreased])
        target = np.where(mono, mb, target_pc)
        sigma = np.where(mono, np.where(mu > 0, target / np.where(mu > 0, mu, 1.0), 0.0), sigma)
        so = np.where(mono, 0.0, 1.0)[:, None]  # second-order term only for predictor-corrector
        r_l = np.where(hl, sl_a * zl_a + so * dx_a * dzl_a - target[:, None], 0.0)
        r_u = np.where(hu, su_a * zu_a - so * dx_a * dzu_a - target[:, None], 0.0)
        dx, dlam, dzl, dzu = _direction(loc, kkt, pos, r_l, r_u)

        tau = np.minimum(np.maximum(opt.tau_min, 1.0 - mu), 1.0 - 1e-12)
        ap_max, ad_max = _steps(loc, dx, dzl, dzu, tau)

        # ---- filter line search [WB06, sec. 2.3] per block
        mu_t = np.maximum(target, 0.0)
        theta0 = np.sum(np.abs(c_a), axis=1)
        first = np.isnan(theta_max[idx])
        theta_max[idx[first]] = 1e4 * np.maximum(1.0, theta0[first])
        theta_min[idx[first]] = 1e-4 * np.maximum(1.0, theta0[first])
        th_max, th_min = theta_max[idx], theta_min[idx]
        mt = mu_t[:, None]
        gbar = (
            g_a - np.where(hl & (mt > 0), mt / sl_a, 0.0) + np.where(hu & (mt > 0), mt / su_a, 0.0)
        )
        slope = np.sum(gbar * dx, axis=1)

        loc.mu_t, loc.theta0, loc.th_max, loc.th_min, loc.slope = (
            mu_t,
            theta0,
            th_max,
            th_min,
            slope,
        )
        phi0 = _barrier(loc, pos, f_a, np.zeros((k, n)))
        loc.phi0 = phi0
        loc.noise = 10.0 * EPS * np.maximum(1.0, np.abs(phi0))
        with np.errstate(invalid="ignore"):
            loc.sw = np.where(slope < 0, np.abs(slope) ** S_PHI, 0.0)

        accepted = np.zeros(k, dtype=bool)
        f_type = np.zeros(k, dtype=bool)
        alpha = ap_max.copy()
        n_back = np.full(k, opt.max_backtracks, dtype=np.int64)
        x_new, f_new, c_new, step_x = x_a.copy(), f_a.copy(), c_a.copy(), np.zeros((k, n))
        pend = pos[~inertia_failed]
        bt = 0
        while pend.size and bt < opt.max_backtracks:
            # the full step alone, then LS_TRIALS backtracks of every pending block in one
            # evaluation (the first acceptable one is taken: the serial sequence, batched)
            nj = 1 if bt == 0 else min(LS_TRIALS, opt.max_backtracks - bt)
            mult = opt.backtrack ** np.arange(nj)
            rows = np.repeat(pend, nj)
            al = (alpha[pend][:, None] * mult[None, :]).ravel()
            stp = al[:, None] * dx[rows]
            x_try = x_a[rows] + stp
            f_try, c_try = evaluate(x_try, idx[rows])
            th_try = np.sum(np.abs(c_try), axis=1)
            ph_try = _barrier(loc, rows, f_try, stp)
            acc, ft = _acceptable(loc, filt, idx, opt.armijo_eta, rows, al, f_try, th_try, ph_try)
            if bt == 0:
                soc = np.flatnonzero(~acc & (th_try >= theta0[pend]))
                if soc.size:
                    # second-order correction of the full step (Maratos effect) [WB06, 2.4]
                    rs = pend[soc]
                    rhs = np.hstack([np.zeros((soc.size, n)), -c_try[soc]])
                    corr = kkt.solve(rhs, rs)[:, :n]
                    corr = np.where(fr_[rs], corr, 0.0)
                    dx_soc = stp[soc] + corr
                    a_soc = np.minimum(
                        _ftb(sl_a[rs], dx_soc, hl[rs], tau[rs]),
                        _ftb(su_a[rs], -dx_soc, hu[rs], tau[rs]),
                    )
                    use = np.flatnonzero(a_soc >= 1.0)
                    if use.size:
                        r2 = rs[use]
                        x_soc = x_a[r2] + dx_soc[use]
                        f_soc, c_soc = evaluate(x_soc, idx[r2])
                        th_soc = np.sum(np.abs(c_soc), axis=1)
                        ph_soc = _barrier(loc, r2, f_soc, dx_soc[use])
                        acc2, ft2 = _acceptable(
                            loc, filt, idx, opt.armijo_eta, r2, alpha[r2], f_soc, th_soc, ph_soc
                        )
                        good = np.flatnonzero(acc2)
                        rg = r2[good]
                        accepted[rg] = True
                        f_type[rg] = ft2[good]
                        n_back[rg] = bt
                        x_new[rg], f_new[rg], c_new[rg] = x_soc[good], f_soc[good], c_soc[good]
                        step_x[rg] = dx_soc[use][good]
            acc2d = acc.reshape(-1, nj)
            hit_b = np.flatnonzero(acc2d.any(axis=1))
            sel = hit_b * nj + np.argmax(acc2d[hit_b], axis=1)
            rh = pend[hit_b]
            accepted[rh] = True
            f_type[rh] = ft[sel]
            n_back[rh] = bt + sel - hit_b * nj
            alpha[rh] = al[sel]
            x_new[rh], f_new[rh], c_new[rh] = x_try[sel], f_try[sel], c_try[sel]
            step_x[rh] = stp[sel]
            pend = pend[~accepted[pend]]
            alpha[pend] *= opt.backtrack**nj
            bt += nj

        # ---- stall test (restoration in the serial method)
        slot = n_log[idx]
        theta_log[idx, slot] = theta0
        n_log[idx] += 1
        can_restore = opt.restoration & (feas > opt.tol)
        ref = np.maximum(n_log[idx] - 1 - opt.stall_window, 0)
        big_mult = (
            np.maximum(
                np.max(np.abs(lam_a), axis=1, initial=0.0),
                np.maximum(np.max(zl_a, axis=1, initial=0.0), np.max(zu_a, axis=1, initial=0.0)),
            )
            > opt.stall_multiplier
        )
        stalled = (
            can_restore
            & (n_log[idx] > opt.stall_window)
            & (feas > opt.stall_feasibility)
            & (theta0 > 0.9 * theta_log[idx, ref])
            & big_mult
        )
        # ---- failures: inertia, then the safeguards of the serial method
        finish(
            idx[inertia_failed],
            SolverStatus.NUMERICAL_FAILURE,
            "The KKT matrix could not be made to have the right inertia.",
        )
        failed = (~accepted | stalled) & ~inertia_failed
        boost = failed & ~stalled & (boosts[idx] < opt.max_boosts)
        bi = idx[boost]
        boosts[bi] += 1
        delta_w_boost[bi] = np.maximum(
            opt.delta_w_init, 100.0 * np.maximum(dw[boost], delta_w_boost[bi])
        )
        to_mono = failed & ~stalled & ~boost & ~mono
        mi = idx[to_mono]
        monotone[mi] = True
        mu_bar[mi] = np.maximum(
            np.maximum(mu[to_mono], 0.1 * np.maximum(feas, stat)[to_mono]), mu_min[to_mono]
        )
        filt.clear(mi)
        boosts[mi] = 0
        delta_w_boost[mi] = 0.0
        give_up = failed & ~boost & ~to_mono
        gu = idx[give_up & can_restore]
        restoration_needed[gu] = True
        finish(gu, SolverStatus.NUMERICAL_FAILURE, RESTORATION_MESSAGE)
        gn = give_up & ~can_restore
        if np.any(gn):
            inf_stat = _infeasibility_stationary(jd_a[gn], c_a[gn], jt_times) & (feas[gn] > opt.tol)
            finish(idx[gn][inf_stat], SolverStatus.LOCALLY_INFEASIBLE)
            finish(
                idx[gn][~inf_stat],
                SolverStatus.NUMERICAL_FAILURE,
                "The line search could not find an acceptable step.",
            )

        # ---- accepted steps
        acc_rows = np.flatnonzero(~failed & ~inertia_failed)
        if acc_rows.size == 0:
            continue
        ai = idx[acc_rows]
        b_old = delta_w_boost[ai]
        delta_w_boost[ai] = np.where(b_old < 1e-12, 0.0, b_old / 10.0)
        boosts[ai] = 0
        htype = ~f_type[acc_rows]
        filt.augment(ai[htype], theta0[acc_rows][htype], f_a[acc_rows][htype])
        st_x = step_x[acc_rows]
        x[ai] = x_new[acc_rows]
        f[ai], c[ai] = f_new[acc_rows], c_new[acc_rows]
        hla, hua = hl[acc_rows], hu[acc_rows]
        sl_n = np.where(hla, sl_a[acc_rows] + st_x, 1.0)
        su_n = np.where(hua, su_a[acc_rows] - st_x, 1.0)
        ap = alpha[acc_rows]
        ad = ad_max[acc_rows][:, None]
        lam[ai] = lam_a[acc_rows] + ap[:, None] * dlam[acc_rows]
        zl_n = np.where(hla, zl_a[acc_rows] + ad * dzl[acc_rows], 0.0)
        zu_n = np.where(hua, zu_a[acc_rows] + ad * dzu[acc_rows], 0.0)
        # keep the primal-dual Hessian close to the primal one [WB06, (16)]
        gap = np.sum(np.where(hla, sl_n * zl_n, 0.0) + np.where(hua, su_n * zu_n, 0.0), axis=1)
        mu_new = np.where(nc[acc_rows] > 0, gap / np.maximum(nc[acc_rows], 1.0), 0.0)
        ks = opt.kappa_sigma
        pm = (mu_new > 0)[:, None]
        mn = mu_new[:, None]
        zl_n = np.where(pm & hla, np.clip(zl_n, mn / (ks * sl_n), ks * mn / sl_n), zl_n)
        zu_n = np.where(pm & hua, np.clip(zu_n, mn / (ks * su_n), ks * mn / su_n), zu_n)
        sl[ai], su[ai], zl[ai], zu[ai] = sl_n, su_n, zl_n, zu_n
        g[ai], jdata[ai] = derivatives(x[ai], ai)
        small_steps[ai] = np.where(ap < 1e-10, small_steps[ai] + 1, 0)
        tiny = ai[small_steps[ai] >= 5]
        if tiny.size:
            fe = measures(tiny)[0]
            inf_stat = _infeasibility_stationary(jdata[tiny], c[tiny], jt_times) & (fe > opt.tol)
            finish(tiny[inf_stat], SolverStatus.LOCALLY_INFEASIBLE)
            finish(
                tiny[~inf_stat],
                SolverStatus.NUMERICAL_FAILURE,
                "The step length stayed below 1e-10 for five iterations.",
            )

    # ---- final measures and unscaling
    feas, stat, comp, rd, mu, _ = measures(all_blocks)
    sts = tuple(_STATUSES[i] for i in status)
    msgs = []
    for st_, msg in zip(sts, messages, strict=True):
        if st_ is SolverStatus.ITERATION_LIMIT and not msg:
            msg = f"{TERMINATION_MESSAGES[st_]} ({opt.max_iter} iterations)"
        msgs.append(msg or TERMINATION_MESSAGES[st_])
    os_ = obj_scale[:, None]
    lam_u = c_scale * lam / os_
    zl_u = np.where(has_l, zl, 0.0) / os_
    zu_u = np.where(has_u, zu, 0.0) / os_
    rd_u = rd / os_
    comp_abs = np.maximum(_rowmax(sl * zl_u, has_l), _rowmax(su * zu_u, has_u))
    primal_abs = np.max(np.abs(c / c_scale), axis=1, initial=0.0)
    if np.any(fixed):
        # bound multipliers of the fixed variables from stationarity, split by sign (as
        # windcli/optimize/fixed.py does), on the unscaled, unmasked derivatives
        with np.errstate(all="ignore"):
            g_full = problem.gradient(x, all_blocks)
            j_full = problem.eq_jacobian(x, all_blocks)
            v = -(g_full + jt_times(j_full, lam_u))
        zl_u = np.where(fixed, np.maximum(-v, 0.0), zl_u)
        zu_u = np.where(fixed, np.maximum(v, 0.0), zu_u)
    result = BatchIPMResult(
        status=sts,
        message=tuple(msgs),
        x=x,
        objective=f / obj_scale,
        lam_eq=lam_u,
        z_lower=zl_u,
        z_upper=zu_u,
        iterations=iterations,
        feasibility=feas,
        stationarity=stat,
        complementarity=comp,
        primal_abs=primal_abs,
        dual_abs=np.max(np.abs(rd_u), axis=1, initial=0.0),
        complementarity_abs=comp_abs,
        restoration_needed=restoration_needed,
        objective_scale=obj_scale,
        eq_scale=c_scale,
        solve_time_s=time.perf_counter() - t_start,
        factorisations=kkt.factorisations,
        polished=np.zeros(nb, dtype=bool),
    )
    if opt.polish:
        from windcli.optimize.ipm.polish import polish_batch_result

        result = polish_batch_result(problem, result, opt)
    return result


_STATUSES: list[SolverStatus] = list(SolverStatus)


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

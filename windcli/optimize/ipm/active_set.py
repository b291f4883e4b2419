"""Active-set phase of our interior point method's warm start: Newton's method on the KKT
conditions with a guessed set of active bounds held fixed (docs/ipm.md, "Warm start: the
active-set phase").

An interior point warm start from a neighbouring optimum still has to walk down the barrier
(docs/notes/ipm-rounds.md, "Why the sweep series warm-starts poorly"). A previous primal-dual
solution, however, nearly tells which bounds are active at the new optimum. With those bounds
held at the *new* problem's bound values, the optimum is a solution of the equality-constrained
KKT system

    grad f(x) + J(x)^T lam - z_l + z_u = 0      (the rows of the free variables)
    c(x) = 0,   x_i = bound_i for i active,

which Newton's method solves in a few steps near a solution: each step is one factorisation of

    [ W_FF + dw I   J_F^T ] [dx_F]     [ -(g + J^T lam)_F ]
    [ J_F          -dc I  ] [lam+]  =  [ -c               ]

(W the Lagrangian's Hessian of the new problem, F the free variables) through the IPM's own KKT
system (module kkt_system; the fixed variables' rows and columns replaced by the identity, so that
the pattern and the inertia test, n positive and m negative pivots [WB06, sec. 3.1], are the
IPM's; a wrong inertia is corrected once with a small diagonal, INERTIA_DIAGONAL, and ends the
phase if it persists, see below). The bound multipliers are the stationarity residuals of the
active rows. After each step the active set is updated as a primal-dual active-set method does
[HIK02], one bound at a time: the bound that the Newton point violates most joins it (the
variable put on the bound), the active bound whose multiplier has the most negative sign leaves
it. The idea is that
of OSQP's solution polishing [SBG20, sec. 4] and of SQP warm starts, whose active-set QP
subproblems start from the previous active set [NW06, sec. 18.2; GMS05].

Within each Newton step the same rules are also applied to the step's linearisation (the inner
updates, INNER_MAX, round 5 of docs/ipm.md): the step of a set that differs from the factorised
one in k bounds is solved from the same factorisation by the Sherman-Morrison-Woodbury formula
(a rank-2k change of the KKT matrix; one solve per changed bound, no factorisation, no
evaluation) and its inertia read from the small capacitance matrix (Haynsworth), as the
Schur-complement method of active-set QP solvers does [NW06, sec. 16.3]; the Newton step taken
is that of the last set whose inertia is right, with that set. An active-set QP on the
linearisation, in short, whose iterations cost solves; the Newton steps (the counted
iterations, one factorisation and one evaluation each) then mostly see the set already right.

A point is accepted only if it passes the IPM's own stopping test at the requested ``tol`` (the
same scaled measures, :func:`windcli.optimize.ipm.state.measures`, the same scaling as the cold
run, the slacks measured to the IPM's relaxed bounds), every bound holds (within the IPM's
relaxation) and every active bound's multiplier is >= 0. Otherwise the phase reports failure
and how many Newton steps it spent, and the caller falls back to the interior point warm start.
Problems with general inequalities (m_ineq > 0) are not handled (the caller skips the phase).

References
----------
[HIK02] M. Hintermueller, K. Ito, K. Kunisch, "The primal-dual active set strategy as a
        semismooth Newton method", SIAM J. Optim. 13(3), 2002.
[SBG20] B. Stellato, G. Banjac, P. Goulart, A. Bemporad, S. Boyd, "OSQP: an operator splitting
        solver for quadratic programs", Math. Program. Comput. 12, 2020.
[GMS05] P. E. Gill, W. Murray, M. A. Saunders, "SNOPT: an SQP algorithm for large-scale
        constrained optimization", SIAM Review 47(1), 2005.
[NW06]  J. Nocedal, S. J. Wright, Numerical Optimization, 2nd ed., Springer, 2006.
[WB06]  A. Waechter, L. T. Biegler, Math. Program. 106, 2006.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.linalg import lapack

from windcli.core.pattern import with_data
from windcli.core.status import TERMINATION_MESSAGES, SolverStatus
from windcli.core.types import BoolArray, FloatArray
from windcli.optimize.ipm.interface import IPMOptions, IPMResult, WarmStart
from windcli.optimize.ipm.kkt_system import DenseKKTSystem, KKTSystem, as_csr
from windcli.optimize.ipm.rules import converged
from windcli.optimize.ipm.state import (
    Frame,
    Iterate,
    Measures,
    measures,
    nnz_rows,
    relaxed_bounds,
    rmatvec,
)
from windcli.optimize.nlp import NonlinearProgram
from windcli.optimize.records import IterationRecord, Residuals
from windcli.optimize.scaling import Scaling, interior_point, scaling_at

#: the phase's name in iteration records and in ``IPMResult.warm_start``
PHASE = "active_set"
#: a bound whose multiplier is within this factor of the largest bound multiplier is guessed
#: active even when the new bound has moved from x by more than the multiplier (docs/ipm.md)
RELATIVE_MULTIPLIER = 1e-3
#: a change of the active set after the first is allowed only where the KKT error (the scaled
#: equality violation and the free rows' stationarity) at the Newton point is at most this
#: factor times the error at the one before: a change that comes with a much larger error is
#: taken as cycling or wandering, and the phase gives up. Above 1 because a right change can
#: raise the error: a dropped bound's multiplier becomes a free row's stationarity residual
#: (docs/ipm.md: 3 against 1, 1.5, 2, 5 and 10 measured; the paper park the same up to 5)
PROGRESS = 3.0
#: diagonal added to the free variables' rows of the KKT matrix (scaled units): a turbine's P
#: and Q enter the power flow linearly and the objective not at all, so their rows of W are
#: zero, where SuperLU's static diagonal pivots meet an exact zero and report a wrong inertia
#: (the IPM never does: its barrier term z/s > 0 is there). 1e-10 slows Newton's convergence
#: invisibly (a relative perturbation 1e-10 / the reduced Hessian's smallest eigenvalue per
#: step) and does not move its fixed point: the residuals are evaluated exactly
FREE_DIAGONAL = 1e-10
#: where the KKT matrix with FREE_DIAGONAL has the wrong inertia, it is factorised once more
#: with this diagonal on the free rows (scaled units) before the phase gives up: on the
#: 40-turbine park the P split along the valley of the loss term has a curvature at the level
#: of FREE_DIAGONAL, which the static pivots see with either sign. Newton's fixed point does not
#: move (the residuals are exact); its convergence becomes linear with a rate of about this
#: value over the reduced Hessian's smallest eigenvalue (docs/ipm.md: one correction of 1e-6
#: against the ladders 1e-7, 1e-6, 1e-5 and 3e-7, 3e-6 measured; 1e-4 on every step stalled)
INERTIA_DIAGONAL = 1e-6


@dataclass(frozen=True)
class ActiveSetOutcome:
    """What the phase did: an accepted result, or None and the Newton steps spent."""

    result: IPMResult | None  #: status optimal, ``warm_start = "active_set"``; None: not accepted
    iterations: int  #: Newton steps (one KKT factorisation each, two at an inertia correction)
    reason: str  #: why it was not accepted ("" when it was)


def guess_active(
    x: FloatArray,
    z_lower: FloatArray,
    z_upper: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
) -> tuple[BoolArray, BoolArray]:
    """Bounds guessed active from a previous primal-dual solution, for the new bounds lo, hi.

    A bound is guessed active when its (scaled) multiplier exceeds its slack to the new bound,
    z > x - lo (z > hi - x): at an interior point solution slack * z ~ mu (1e-12 or below at
    tol 1e-10), so an active bound has slack ~1e-10 and z ~1e-6..1, an inactive one slack
    ~1e-4..1 and z ~1e-14: the test z > slack splits the two at slack ~ sqrt(mu), about six
    decades from either (z in the units the IPM scales it to, slack in the variable's, as in
    the complementarity the IPM drives to mu). A bound the previous x violates (the new bound
    moved past it) is active too, and so is one whose multiplier is within
    RELATIVE_MULTIPLIER of the largest: a P bound moves with the wind by more than its
    multiplier where the request is met (docs/ipm.md).
    """
    has_l, has_u = np.isfinite(lo), np.isfinite(hi)
    z_big = RELATIVE_MULTIPLIER * max(
        float(np.max(z_lower, initial=0.0)), float(np.max(z_upper, initial=0.0))
    )
    with np.errstate(invalid="ignore"):
        at_lo = has_l & ((z_lower > x - lo) | (x < lo) | (z_lower > z_big))
        at_hi = has_u & ((z_upper > hi - x) | (x > hi) | (z_upper > z_big))
    both = at_lo & at_hi  # only where lo == hi or both multipliers are large: the larger wins
    at_lo &= ~both | (z_lower >= z_upper)
    at_hi &= ~at_lo
    return at_lo, at_hi


def solve_active_set(
    problem: NonlinearProgram,
    opt: IPMOptions,
    x0: FloatArray | None,
    warm: WarmStart,
    callback: Callable[[IterationRecord], None] | None = None,
) -> ActiveSetOutcome:
    """The active-set phase from ``warm`` (module docstring), at most
    ``opt.warm_active_set_max_iter`` Newton steps. ``x0`` is where the scaling is computed, as
    for the cold run (``problem.initial_point()`` by default).

    A loop of named steps over the phase's state (:class:`_Phase`): the point moved onto the
    held bounds; the active-set update there; the measures and the IPM's stopping test; the
    Newton step with the active bounds held (with the inner updates on its linearisation)."""
    if problem.m_ineq:
        return ActiveSetOutcome(None, 0, "general inequalities (m_ineq > 0) are not handled")
    ph = _Phase.start(problem, opt, x0, warm, callback)
    budget = opt.warm_active_set_max_iter
    while True:
        f, c, g, jc, r = ph.held_point()
        if ph.it > 0:
            point = _update_active_set(ph, (f, c, g, jc, r))
            if point is None:
                break
            f, c, g, jc, r = point
        # bound multipliers of the active set from the stationarity rows; 0 elsewhere
        zl = np.where(ph.at_lo, r, 0.0)[ph.fr.il]
        zu = np.where(ph.at_hi, -r, 0.0)[ph.fr.iu]
        st = ph.iterate(f, c, g, jc, zl, zu)
        me = measures(ph.fr, st)
        if ph.it > 0:
            ph.record(f, c, me)
        if not (np.isfinite(me.feas) and np.isfinite(me.stat) and np.isfinite(me.comp)):
            ph.reason = "non-finite residuals"
            break
        inside = bool(np.all(st.sl >= 0.0) and np.all(st.su >= 0.0))
        signs = bool(np.all(zl >= 0.0) and np.all(zu >= 0.0))
        if converged(me.feas, me.stat, me.comp, opt.tol) and inside and signs:
            return ActiveSetOutcome(_result(ph, f, c, zl, zu, st, me), ph.it, "")
        if ph.it >= budget:
            ph.reason = f"not converged in {budget} Newton steps ({ph.changes} active-set changes)"
            break
        ph.it += 1
        if not _newton_step(ph, jc, r, c):
            break
    return ActiveSetOutcome(None, ph.it, ph.reason)


@dataclass
class _Phase:
    """The state of one active-set phase (scaled as the cold IPM run would be)."""

    problem: NonlinearProgram
    opt: IPMOptions
    callback: Callable[[IterationRecord], None] | None
    t_start: float
    #: the IPM's relaxed bounds (bound_relax, floating-point safety [WB06, sec. 3.5]): its
    #: slacks, and so its complementarity measure, are to these, and the cold run's active
    #: variables end on them; the active bounds are held there, so that warm and cold end at
    #: the same point (held at the unrelaxed bounds, the objectives differed by 1e-8 relative
    #: at tol 1e-12: z times the 1e-12 relaxation, on an objective of 7e-7 pu^2)
    lo: FloatArray
    hi: FloatArray
    has_l: BoolArray
    has_u: BoolArray
    scaling: Scaling
    x: FloatArray
    lam: FloatArray
    at_lo: BoolArray  #: the bounds held
    at_hi: BoolArray
    kkt: KKTSystem | DenseKKTSystem
    fr: Frame
    history: list[IterationRecord] = field(default_factory=list)
    it: int = 0
    reason: str = ""  #: why the phase was left (none when it converged)
    changes: int = 0  #: active-set changes at the Newton points
    err_last: float = np.inf
    diagonal: float = FREE_DIAGONAL  #: on the free rows; INERTIA_DIAGONAL after a wrong inertia
    no_rows: sp.csr_matrix | None = None  #: J_h: no inequalities

    @classmethod
    def start(
        cls,
        problem: NonlinearProgram,
        opt: IPMOptions,
        x0: FloatArray | None,
        warm: WarmStart,
        callback: Callable[[IterationRecord], None] | None,
    ) -> _Phase:
        """The warm point with the bounds it says are active, in the cold run's scaling (so
        that the phase stops at the cold run's test)."""
        t_start = time.perf_counter()
        n, m = problem.n, problem.m_eq
        lo_b = np.asarray(problem.x_lower, dtype=float)
        hi_b = np.asarray(problem.x_upper, dtype=float)
        lo, hi = relaxed_bounds(lo_b, hi_b, opt.bound_relax)
        has_l, has_u = np.isfinite(lo_b), np.isfinite(hi_b)
        if opt.scale:
            x_cold = interior_point(
                problem,
                problem.initial_point() if x0 is None else x0,
                opt.bound_push,
                opt.bound_frac,
            )
            scaling = scaling_at(problem, x_cold)[0]
        else:
            scaling = Scaling.identity(m, 0)
        sf, dc = scaling.objective, scaling.eq
        x = np.array(warm.x, dtype=float)
        lam = np.asarray(warm.lam_eq, dtype=float) * sf / dc
        at_lo, at_hi = guess_active(
            x,
            np.asarray(warm.z_lower, dtype=float) * sf,
            np.asarray(warm.z_upper, dtype=float) * sf,
            lo_b,
            hi_b,
        )
        kkt: KKTSystem | DenseKKTSystem
        if n + m <= opt.dense_threshold:  # the IPM's choice of factorisation
            kkt = DenseKKTSystem(n, m, opt.delta_c, opt.refine_steps)
        else:
            kkt = KKTSystem(n, m, opt.delta_c, opt.refine_steps)
        fr = Frame(n, m, 0, np.flatnonzero(has_l), np.flatnonzero(has_u))
        ph = cls(
            problem, opt, callback, t_start, lo, hi, has_l, has_u, scaling, x, lam, at_lo,
            at_hi, kkt, fr,
        )  # fmt: skip
        ph.no_rows = sp.csr_matrix((0, n))
        return ph

    def held_point(self) -> tuple[float, FloatArray, FloatArray, sp.csr_matrix, FloatArray]:
        """x moved onto the held bounds; f, c, g, J_c there and grad L without the bound
        multipliers (scaled)."""
        x, problem, at_lo, at_hi = self.x, self.problem, self.at_lo, self.at_hi
        sf, dc = self.scaling.objective, self.scaling.eq
        x[at_lo] = self.lo[at_lo]
        x[at_hi] = self.hi[at_hi]
        f = sf * problem.objective(x)
        c = dc * problem.eq_constraints(x)
        g = sf * problem.gradient(x)
        jc = _scale_rows(problem.eq_jacobian(x), dc)
        return f, c, g, jc, g + rmatvec(jc, self.lam)

    def iterate(
        self,
        f: float,
        c: FloatArray,
        g: FloatArray,
        jc: sp.csr_matrix,
        zl: FloatArray,
        zu: FloatArray,
    ) -> Iterate:
        x, il, iu = self.x, self.fr.il, self.fr.iu
        return Iterate(
            x, _NO_H, x[il] - self.lo[il], self.hi[iu] - x[iu], self.lam, _NO_H, zl, zu, f, c,
            _NO_H, g, jc, self.no_rows,
        )  # fmt: skip

    def record(self, f: float, c: FloatArray, me: Measures) -> None:
        """The Newton step's row of the history, handed to the callback."""
        n, m = self.fr.n, self.fr.m
        rec = IterationRecord(
            iteration=self.it,
            objective=f / self.scaling.objective,
            primal_infeasibility=float(np.abs(c / self.scaling.eq).max()) if m else 0.0,
            dual_infeasibility=float(np.abs(me.rd).max()) if n else 0.0,
            complementarity=me.mu,
            sigma=0.0,
            alpha_primal=1.0,
            alpha_dual=1.0,
            delta_w=0.0,
            backtracks=0,
            phase=PHASE,
        )
        self.history.append(rec)
        if self.callback is not None:
            self.callback(rec)


_NO_H = np.zeros(0)  # h, s and nu: no inequalities (never written to)


@dataclass(frozen=True)
class _Bounds:
    """The bounds the set is held at (relaxed) and which are finite."""

    lo: FloatArray
    hi: FloatArray
    has_l: BoolArray
    has_u: BoolArray


def _set_change(
    r: FloatArray, x: FloatArray, bounds: _Bounds, at_lo: BoolArray, at_hi: BoolArray
) -> tuple[int, int, bool, bool]:
    """One change of the held set at (x, r) [HIK02], the rule of the Newton points and of the
    inner updates: (j_drop, j_add, add_lo, add_hi), -1 where there is none.

    * only the most negative multiplier leaves (dropping all at once, the semismooth Newton
      rule of [HIK02], freed several turbines' P at a time along the nearly flat valley of P
      splits and overshot: measured worse, docs/ipm.md);
    * only the most violated bound (relative to the bound's size) joins: a full Newton step
      along the flat valley of P splits overshoots several turbines' bounds at once, and adding
      all of them pinned every P that carried the split (the error grew twentyfold,
      docs/ipm.md); the others come back inside or join at the next points.
    """
    lo, hi = bounds.lo, bounds.hi
    drop_lo, drop_hi = at_lo & (r < 0.0), at_hi & (r > 0.0)
    j_drop = -1
    if drop_lo.any() or drop_hi.any():
        wrong = np.where(drop_lo, -r, 0.0) + np.where(drop_hi, r, 0.0)
        j_drop = int(np.argmax(wrong))
    free = ~at_lo & ~at_hi
    add_lo = bounds.has_l & free & (x < lo)
    add_hi = bounds.has_u & free & (x > hi)
    if not (add_lo.any() or add_hi.any()):
        return j_drop, -1, False, False
    with np.errstate(invalid="ignore"):
        v_lo = np.where(add_lo, (lo - x) / np.maximum(1.0, np.abs(lo)), 0.0)
        v_hi = np.where(add_hi, (x - hi) / np.maximum(1.0, np.abs(hi)), 0.0)
    j_add = int(np.argmax(v_lo + v_hi))
    return j_drop, j_add, bool(add_lo[j_add]), bool(add_hi[j_add])


def _update_active_set(
    ph: _Phase, point: tuple[float, FloatArray, FloatArray, sp.csr_matrix, FloatArray]
) -> tuple[float, FloatArray, FloatArray, sp.csr_matrix, FloatArray] | None:
    """The active-set update at the Newton point [HIK02] (:func:`_set_change`), and the point
    again where x moved onto an added bound. None: the set keeps changing without the error
    falling (cycling or wandering, seen at the steps after a 110 % request): the phase gives
    up."""
    _, c, _, _, r = point
    at_lo, at_hi = ph.at_lo, ph.at_hi
    bounds = _Bounds(ph.lo, ph.hi, ph.has_l, ph.has_u)
    j_drop, j_add, add_lo, add_hi = _set_change(r, ph.x, bounds, at_lo, at_hi)
    free_r = np.where(at_lo | at_hi, 0.0, r)
    err = max(float(np.abs(c).max()) if ph.fr.m else 0.0, float(np.abs(free_r).max()))
    if j_drop >= 0 or add_lo or add_hi:
        ph.changes += 1
        if ph.changes > 1 and err > PROGRESS * ph.err_last:
            ph.reason = f"the active set changed again without progress ({ph.changes} changes)"
            return None
        at_lo, at_hi = at_lo.copy(), at_hi.copy()
        if j_drop >= 0:
            if at_lo[j_drop]:
                at_lo[j_drop] = False
            else:
                at_hi[j_drop] = False
        if add_lo or add_hi:
            at_lo[j_add] |= add_lo
            at_hi[j_add] |= add_hi
        ph.at_lo, ph.at_hi = at_lo, at_hi
        if add_lo or add_hi:  # x moved onto the added bounds
            point = ph.held_point()
    ph.err_last = err
    return point


def _newton_step(ph: _Phase, jc: sp.csr_matrix, r: FloatArray, c: FloatArray) -> bool:
    """The Newton step on the equality-constrained KKT system with the active bounds held,
    with the inner updates of the set on its linearisation (:func:`_inner_active_set`).
    False: no step (wrong inertia or a non-finite step; ``ph.reason`` says which)."""
    problem, n, m = ph.problem, ph.fr.n, ph.fr.m
    sf, dc = ph.scaling.objective, ph.scaling.eq
    fixed = ph.at_lo | ph.at_hi
    w = as_csr(problem.lagrangian_hessian(ph.x, sf, dc * ph.lam, _NO_H))
    w_data = np.where(fixed[nnz_rows(w)] | fixed[w.indices], 0.0, w.data)
    w_f = with_data(w, w_data)
    j_f = with_data(jc, np.where(fixed[jc.indices], 0.0, jc.data))
    # the identity in the fixed variables' rows, FREE_DIAGONAL in the others
    sigma = np.where(fixed, 1.0, ph.diagonal)
    ok, n_pos, n_neg = ph.kkt.factorise(w_f, j_f, sigma, 0.0)
    if not (ok and n_pos == n and n_neg == m) and ph.diagonal < INERTIA_DIAGONAL:
        # a curvature at the level of FREE_DIAGONAL (INERTIA_DIAGONAL says where): one more
        # factorisation with the larger diagonal, kept for the rest of the phase
        ph.diagonal = INERTIA_DIAGONAL
        sigma = np.where(fixed, 1.0, ph.diagonal)
        ok, n_pos, n_neg = ph.kkt.factorise(w_f, j_f, sigma, 0.0)
    if not (ok and n_pos == n and n_neg == m):
        # W + INERTIA_DIAGONAL is not positive definite on the free variables' null space of
        # J (or J_F has lost rank): not near a strict local minimum with this active set. The
        # IPM's inertia correction [WB06, Alg. IC] would regularise the step further, which
        # then converges only linearly (measured: 10-40 steps instead of 2-4), so the
        # fallback takes over at once
        ph.reason = "wrong inertia: the reduced Hessian is not positive definite"
        return False
    if INNER_MAX:
        step = _inner_active_set(
            ph.kkt, w, jc, r, c, ph.x, ph.lo, ph.hi, ph.has_l, ph.has_u, ph.at_lo, ph.at_hi,
            ph.diagonal,
        )  # fmt: skip
        if step is None:
            ph.reason = "non-finite Newton step"
            return False
        dx, dlam, ph.at_lo, ph.at_hi = step
        ph.x = ph.x + dx
        ph.lam = ph.lam + dlam
        return True
    rhs_x = np.where(fixed, 0.0, -r)
    sol = ph.kkt.solve(np.concatenate([rhs_x, -c]))
    if not np.all(np.isfinite(sol)):
        ph.reason = "non-finite Newton step"
        return False
    dx = np.where(fixed, 0.0, sol[:n])
    ph.x = ph.x + dx
    ph.lam = ph.lam + sol[n:]
    return True


#: most active-set changes tried within one Newton step on its linearisation (0: none, the
#: phase of round 4). At a 110 % step of the sweep benchmark some twenty P bounds change at once
#: (docs/ipm.md, round 5)
INNER_MAX = 40
_SYTRF, _SYTRS = lapack.dsytrf, lapack.dsytrs


#: refinement steps (at most) of the inner updates' column solves, K0^-1 e_j and K0^-1 G0_j
#: (the Newton step's own solve keeps the IPM's refine_steps). Measured on the sweep chain of
#: 40 turbines (docs/ipm.md, round 5): 1 gives the same iterations on every step as 3, in
#: 10-30 % less CPU time; 0 (the regularised factor alone) breaks the Woodbury identity, whose
#: solves must all be of one operator, beyond the 1e-6 of tests/optimize/test_active_set.py
COLUMN_REFINE = 1


def _column_solve(kkt: KKTSystem | DenseKKTSystem, rhs: FloatArray) -> FloatArray:
    """kkt.solve with at most COLUMN_REFINE refinement steps."""
    steps = kkt.refine_steps
    kkt.refine_steps = min(steps, COLUMN_REFINE)
    try:
        return kkt.solve(rhs)
    finally:
        kkt.refine_steps = steps


class _Columns:
    """Per variable j, computed when j first changes, column slot[j] of: G0, the KKT matrix's
    column j with j free and the others held as in K0 (for j free in K0, K0's own column);
    WC, W[:, j]; Y, K0^-1 e_j; V, K0^-1 G0_j (for j held in K0)."""

    def __init__(
        self,
        kkt: KKTSystem | DenseKKTSystem,
        w: sp.csr_matrix,
        jc: sp.csr_matrix,
        fixed0: BoolArray,
        diagonal: float,
    ) -> None:
        n, m = jc.shape[1], jc.shape[0]
        self.n, self.size = n, n + m
        self.kkt, self.w, self.jc, self.fixed0, self.diagonal = kkt, w, jc, fixed0, diagonal
        self.slot = np.full(n, -1, dtype=np.intp)
        self.cap = 16
        self.g0, self.wc, self.yu, self.vf = (
            np.zeros((self.size, self.cap)),
            np.zeros((n, self.cap)),
            np.zeros((self.size, self.cap)),
            np.zeros((self.size, self.cap)),
        )
        self.used = 0
        self._csc: list[sp.csc_matrix] = []  # W and J_c by columns, built at the first change

    def slots(self, idx: npt.NDArray[np.intp]) -> npt.NDArray[np.intp]:
        """The slots of the variables ``idx``, computed where they are not yet."""
        n, size, fixed0, slot = self.n, self.size, self.fixed0, self.slot
        for j in idx[slot[idx] < 0]:
            j = int(j)
            if not self._csc:
                self._csc.extend((self.w.tocsc(), self.jc.tocsc()))
            w_csc, j_csc = self._csc
            if self.used == self.cap:
                self.cap *= 2
                self.g0, self.wc, self.yu, self.vf = (
                    np.hstack([a, np.zeros_like(a)]) for a in (self.g0, self.wc, self.yu, self.vf)
                )
            used = self.used
            v = np.zeros(size)
            lo_w, hi_w = w_csc.indptr[j], w_csc.indptr[j + 1]
            v[w_csc.indices[lo_w:hi_w]] = w_csc.data[lo_w:hi_w]
            self.wc[:, used] = v[:n]
            w_jj = v[j]
            v[:n][fixed0] = 0.0
            v[j] = w_jj + self.diagonal
            lo_j, hi_j = j_csc.indptr[j], j_csc.indptr[j + 1]
            v[n + j_csc.indices[lo_j:hi_j]] = j_csc.data[lo_j:hi_j]
            self.g0[:, used] = v
            e = np.zeros(size)
            e[j] = 1.0
            if fixed0[j]:  # K0's column j is e_j (a held variable's row and column): K0^-1 e_j
                self.yu[:, used] = e
                self.vf[:, used] = _column_solve(self.kkt, v)
            else:
                self.yu[:, used] = _column_solve(self.kkt, e)
            slot[j] = used
            self.used += 1
        return slot[idx]


def _inner_active_set(
    kkt: KKTSystem | DenseKKTSystem,
    w: sp.csr_matrix,
    jc: sp.csr_matrix,
    r: FloatArray,
    c: FloatArray,
    x: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    has_l: BoolArray,
    has_u: BoolArray,
    at_lo: BoolArray,
    at_hi: BoolArray,
    diagonal: float,
) -> tuple[FloatArray, FloatArray, BoolArray, BoolArray] | None:
    """The Newton step from x with the active set updated on the step's linearisation.

    ``kkt`` holds the factorisation of K0, the KKT matrix of the held set (at_lo, at_hi). The
    matrix of a held set that differs from it in the k variables T is K0 + U C U^T, U = [E_T,
    B] (E_T the unit columns of T, B the change's columns T), C = [[-B_T, I], [I, 0]]; its step
    is solved by the Sherman-Morrison-Woodbury formula with K0's factor and its inertia follows
    from Haynsworth's, In(K) = In(K0) + In(-M) - (k, k) with M = C^-1 + U^T K0^-1 U [NW06, sec.
    16.3: the Schur-complement method of active-set QP solvers]. K0^-1 E_T and K0^-1 B are
    kept per variable (K0^-1 of a freed variable's column, of a unit column), so that a change
    costs one solve and the step none: no factorisation, no new evaluation. On each
    such step the phase's rules update the set (the most violated bound added, the most
    negative multiplier dropped, one of each), until none applies, a set repeats, the inertia
    is wrong or INNER_MAX changes; the last step with the right inertia is returned with its
    set (None: no finite step)."""
    n = x.size
    fixed0 = at_lo | at_hi
    cols = _Columns(kkt, w, jc, fixed0, diagonal)
    bounds = _Bounds(lo, hi, has_l, has_u)
    rhs0 = np.concatenate([np.where(fixed0, 0.0, -r), -c])
    y0 = kkt.solve(rhs0)
    seen: set[bytes] = set()
    best: tuple[FloatArray, FloatArray, BoolArray, BoolArray] | None = None
    cur_lo, cur_hi = at_lo.copy(), at_hi.copy()
    for _ in range(INNER_MAX + 1):
        fixed = cur_lo | cur_hi
        key = np.packbits(np.concatenate([cur_lo, cur_hi])).tobytes()
        if key in seen:
            break
        seen.add(key)
        # the step of the held variables onto their bounds (0 for those held in K0: x is there)
        delta = np.where(cur_lo, lo - x, 0.0) + np.where(cur_hi, hi - x, 0.0)
        changed = np.flatnonzero(fixed != fixed0)
        y = _moved_rhs_solution(cols, y0, rhs0, r, fixed, delta, changed)
        sol = y if changed.size == 0 else _woodbury(cols, y, changed)
        if sol is None or not np.all(np.isfinite(sol)):
            break
        dx = np.where(fixed, delta, sol[:n])
        dlam = sol[n:]
        best = (dx, dlam, cur_lo.copy(), cur_hi.copy())
        # the rules of the outer loop on the linearised point
        r_lin = r + w @ dx + rmatvec(jc, dlam)
        j_drop, j_add, add_lo, add_hi = _set_change(r_lin, x + dx, bounds, cur_lo, cur_hi)
        if j_drop >= 0:
            cur_lo[j_drop] = cur_hi[j_drop] = False
        if j_add >= 0:
            cur_lo[j_add], cur_hi[j_add] = add_lo, add_hi
        if j_drop < 0 and j_add < 0:
            break
    return best


def _moved_rhs_solution(
    cols: _Columns,
    y0: FloatArray,
    rhs0: FloatArray,
    r: FloatArray,
    fixed: BoolArray,
    delta: FloatArray,
    changed: npt.NDArray[np.intp],
) -> FloatArray:
    """K0^-1 of the right-hand side of the held set ``fixed``, from y0 = K0^-1 rhs0: it
    differs from rhs0 by -delta_j G0_j for each moved j (K0^-1 G0_j = e_j where j is free in
    K0) and in the rows of the changed and moved variables."""
    src = np.flatnonzero(delta)  # newly held, or held on the other bound
    rows = np.union1d(changed, src)
    s_rows = cols.slots(rows)
    if not rows.size:
        return y0
    y_rows = cols.yu[:, s_rows]
    s_src = cols.slot[src]
    d_src = delta[src]
    w_delta = cols.wc[np.ix_(rows, s_src)] @ d_src  # (W delta)[rows]
    rhs_rows = np.where(fixed[rows], delta[rows], -r[rows] - w_delta)
    beta = rhs_rows - (rhs0[rows] - cols.g0[np.ix_(rows, s_src)] @ d_src)
    y = y0 + y_rows @ beta
    held0 = cols.fixed0[src]
    if held0.any():
        y -= cols.vf[:, s_src[held0]] @ d_src[held0]
    y[src[~held0]] -= d_src[~held0]
    return y


def _woodbury(cols: _Columns, y: FloatArray, changed: npt.NDArray[np.intp]) -> FloatArray | None:
    """The solution of the changed set's KKT system from y = K0^-1 rhs by the
    Sherman-Morrison-Woodbury formula (:func:`_inner_active_set`); None where its inertia
    (Haynsworth's) says the updated set's reduced Hessian is not positive definite."""
    k = changed.size
    s_t = cols.slot[changed]
    y_t = cols.yu[:, s_t]
    freed = cols.fixed0[changed]
    g_t = cols.g0[:, s_t]
    # B: newly held j, e_j - K0[:, j] (K0^-1 of it: K0^-1 e_j - e_j); freed j, G0_j with the
    # rows T as held now, less e_j
    coeff = np.where(freed[:, None], 1.0, -1.0) * cols.wc[np.ix_(changed, s_t)]  # W[T, T]
    np.fill_diagonal(coeff, 0.0)
    coeff[:, ~freed] = 0.0
    b = np.where(freed, g_t, -g_t)
    b[changed, np.arange(k)] += np.where(freed, -1.0, 1.0)
    b[changed] += coeff
    kb = y_t.copy()  # K0^-1 B
    kb[changed[~freed], np.flatnonzero(~freed)] -= 1.0
    if freed.any():
        kb[:, freed] = cols.vf[:, s_t[freed]] - y_t[:, freed] + y_t @ coeff[:, freed]
    bt_y = b.T @ np.column_stack([y_t, kb, y])
    mm = np.empty((2 * k, 2 * k))
    mm[:k, :k] = y_t[changed]
    mm[:k, k:] = kb[changed]
    mm[k:, :k] = bt_y[:, :k]
    mm[k:, k:] = b[changed] + bt_y[:, k : 2 * k]
    mm[:k, k:] += np.eye(k)
    mm[k:, :k] += np.eye(k)
    mm = 0.5 * (mm + mm.T)
    ldu, ipiv, info = _SYTRF(mm, 1)  # Bunch-Kaufman, as DenseKKTSystem
    ok, n_pos, n_neg = DenseKKTSystem._inertia(ldu, ipiv) if info == 0 else (0, 0, 0)
    if not (ok and n_pos == k and n_neg == k):
        return None
    ut_y = np.concatenate([y[changed], bt_y[:, 2 * k]])
    coef = _SYTRS(ldu, ipiv, ut_y, 1)[0]
    return np.asarray(y - y_t @ coef[:k] - kb @ coef[k:])


def _scale_rows(a: sp.spmatrix, scale: FloatArray) -> sp.csr_matrix:
    """diag(scale) @ a on a's pattern (as the IPM scales its Jacobian)."""
    a = as_csr(a)
    return with_data(a, a.data * scale[nnz_rows(a)])


def _result(
    ph: _Phase,
    f: float,
    c: FloatArray,
    zl: FloatArray,
    zu: FloatArray,
    st: Iterate,
    me: Measures,
) -> IPMResult:
    """The accepted point as an :class:`~windcli.optimize.ipm.interface.IPMResult`, unscaled as
    the IPM unscales its own (multipliers in the sign convention of :mod:`windcli.optimize.nlp`)."""
    problem, x, lam, n = ph.problem, ph.x, ph.lam, ph.fr.n
    sf, dc = ph.scaling.objective, ph.scaling.eq
    il, iu = (
        np.flatnonzero(np.isfinite(problem.x_lower)),
        np.flatnonzero(np.isfinite(problem.x_upper)),
    )
    zl_full = np.zeros(n)
    zu_full = np.zeros(n)
    zl_full[il] = zl / sf
    zu_full[iu] = zu / sf
    comp_abs = max(
        [float(np.max(a)) for a in (st.sl * zl_full[il], st.su * zu_full[iu]) if a.size] or [0.0]
    )
    residuals = Residuals(
        feasibility=me.feas,
        stationarity=me.stat,
        complementarity=me.comp,
        primal_abs=float(np.max(np.abs(c / dc))) if c.size else 0.0,
        dual_abs=float(np.max(np.abs(me.rd / sf))) if n else 0.0,
        complementarity_abs=comp_abs,
    )
    return IPMResult(
        status=SolverStatus.OPTIMAL,
        message=TERMINATION_MESSAGES[SolverStatus.OPTIMAL],
        x=x,
        objective=f / sf,
        lam_eq=dc * lam / sf,
        lam_ineq=np.zeros(0),
        z_lower=zl_full,
        z_upper=zu_full,
        iterations=ph.it,
        residuals=residuals,
        history=tuple(ph.history),
        solve_time_s=time.perf_counter() - ph.t_start,
        objective_scale=sf,
        stats={
            "factorisations": float(ph.kkt.factorisations),
            "restorations": 0.0,
            "mu": float(me.mu),
        },
        warm_start=PHASE,
        infeasibility_l1=float(np.sum(np.abs(c))),
        eq_scale=dc,
    )

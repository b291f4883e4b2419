"""The rules of our interior point method, written once for both drivers: the serial one
(:mod:`windcli.optimize.ipm.serial`, Python floats) and the batched one
(:mod:`windcli.optimize.ipm.batched`, arrays with a leading block axis).

Every rule is one function of its inputs' shape: with floats it computes with floats (the
builtin ``max``/``min`` and a conditional expression), with arrays elementwise
(``np.maximum``/``np.minimum``/``np.where``); the operations and their order are the same, so a
rule gives each block of a batch the very float it gives the serial method from the same
inputs. (The serial method
keeps floats, not 0-d arrays, for its speed and because numpy may evaluate a power of an array
by a vectorised routine whose last bit differs from the C library's ``pow`` used for floats:
measured, mu_bar**1.5 of :func:`monotone_decrease` by 1 ulp, tests/optimize/test_ipm_rules.py. That,
and the reductions below, are where the two drivers may differ in rounding; the batched rows
and the serial histories are kept as they were recorded, so neither is moved to the other's.)

What stays with each driver, and why:

* the reductions (mu_aff, the complementarity gap, the norms): the serial method sums each
  group by a dot product (BLAS), the batched one by row sums over masked arrays; so too the
  fraction-to-the-boundary bound (the same ratio -tau v / dv of each entry, its minimum over
  a gathered vector against over each masked row: state.fraction_to_boundary, batched._ftb)
  and the Newton direction's elimination of the bound duals (state.newton_direction,
  batched._direction);
* the filter's storage (a list against a padded array per block) and the line search's loop
  (the batched one evaluates several backtracks of all pending blocks at once);
* restoration, which is not batched (a block that would restore is handed back to the serial
  method), and of the warm start the active-set phase and the cold restart (the batched
  driver has the interior point warm start, by the rules below).

Where the batched iterates part from the serial ones although the rules are one: rounding.
The batched linear algebra is another (the null-space method and our L D L^T against LAPACK's
Bunch-Kaufman and SuperLU, with the fixed variables kept as identity rows where the serial
adapter, windcli/optimize/fixed.py, removes them, so another fill-reducing order), the sums
above are other sums, and where the optimum is not fixed by the tolerance that rounding moves
the path and its length (docs/notes/ipm-rounds.md, "Agreement with the serial IPM, and where it
stops"; the strict xfail of tests/sweep/test_sweep_batch_qa.py, 42 batched iterations against 83
serial, records such a parting: folding the copies into these rules changed no float of either).

References: those of :mod:`windcli.optimize.ipm.serial` ([Meh92], [WB06]).
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np

from windcli.core.types import FloatArray

# the reductions' ufuncs called directly: a.sum(), a.max() and a.min() of a 1-D array are these
# very reductions behind a Python-level wrapper (numpy/_core/_methods.py, ~0.3 us a call)
sum_1d = np.add.reduce
max_1d = np.maximum.reduce
min_1d = np.minimum.reduce

#: a float (the serial method) or an array over the blocks (the batched one)
Num = TypeVar("Num", float, FloatArray)

# filter line-search constants [WB06, sec. 3.2]
GAMMA_THETA = 1e-5
GAMMA_F = 1e-5
DELTA = 1.0
S_THETA = 1.1
S_PHI = 2.3
EPS = float(np.finfo(float).eps)


_ndarray = np.ndarray


# the shape-generic primitives (typed Any: a float, a bool or an array, as their inputs); the
# type tests written out, not by a generator over *args: they run a dozen times per serial
# iteration
def maximum(a: Any, b: Any) -> Any:
    """max(a, b) for floats, np.maximum for arrays."""
    if isinstance(a, _ndarray) or isinstance(b, _ndarray):
        return np.maximum(a, b)
    return max(a, b)


def minimum(a: Any, b: Any) -> Any:
    """min(a, b) for floats, np.minimum for arrays."""
    if isinstance(a, _ndarray) or isinstance(b, _ndarray):
        return np.minimum(a, b)
    return min(a, b)


def where(cond: Any, a: Any, b: Any) -> Any:
    """``a if cond else b`` for a bool, np.where for arrays (both sides evaluated: guard
    divisions as the callers do)."""
    if isinstance(cond, _ndarray) or isinstance(a, _ndarray) or isinstance(b, _ndarray):
        return np.where(cond, a, b)
    return a if cond else b


# ---------------------------------------------------------------------------- stopping test
def kkt_measures(viol: Num, xnorm: Num, rd_max: Num, dnorm: Num, gap: Num) -> tuple[Num, Num, Num]:
    """(feas, stat, comp) of the relative stopping test [ZM]: ||c||_inf / (1 + ||x||_inf),
    ||grad L||_inf / (1 + ||(lam, nu, z)||_inf), sum(slack * dual) / (1 + ||x||_inf)."""
    return viol / (1.0 + xnorm), rd_max / (1.0 + dnorm), gap / (1.0 + xnorm)


def converged(feas: Num, stat: Num, comp: Num, tol: float) -> Any:
    """The stopping test: all three relative measures at most ``tol``."""
    return (feas <= tol) & (stat <= tol) & (comp <= tol)


def mean_complementarity(gap: Num, n_pairs: Any) -> Num:
    """mu = sum(slack * dual) / n_pairs (0 without complementarity pairs)."""
    return where(n_pairs > 0, gap / maximum(n_pairs, 1), 0.0)


# ---------------------------------------------------------------------------- barrier target
def barrier_floor(xnorm: Num, n_pairs: Any, mu_min_factor: float, tol: float) -> Num:
    """mu_min: the barrier target is not driven far below what the stopping test needs (mu at
    1e-26 makes Sigma = Z/S explode and the last steps fail) [WB06, mu_min]."""
    return mu_min_factor * tol * (1.0 + xnorm) / maximum(n_pairs, 1)


def mehrotra_centring(
    mu_aff: Num,
    mu: Num,
    feas: Num,
    comp: Num,
    n_pairs: Any,
    tol: float,
    sigma_min: float,
    sigma_max: float,
    mu_min: Num,
) -> tuple[Num, Num]:
    """(sigma, target) of Mehrotra's predictor-corrector [Meh92]: sigma = (mu_aff / mu)^3 from
    the affine step's complementarity mu_aff, at least 0.1 while feasibility lags far behind
    complementarity, within [sigma_min, sigma_max] (0 without complementarity pairs); the
    target max(sigma mu, min(mu, mu_min))."""
    ratio = maximum(mu_aff, 0.0) / where(mu > 0, mu, 1.0)
    sigma = where(mu > 0, ratio**3, 0.0)
    # safeguard: keep centring while feasibility lags far behind complementarity
    sigma = where(feas > 1e3 * maximum(comp, tol), maximum(sigma, 0.1), sigma)
    sigma = where(n_pairs > 0, minimum(maximum(sigma, sigma_min), sigma_max), 0.0)
    return sigma, maximum(sigma * mu, minimum(mu, mu_min))


def centring_of(target: Num, mu: Num) -> Num:
    """sigma = target / mu (0 where mu = 0): the centring a fixed target amounts to."""
    return where(mu > 0, target / where(mu > 0, mu, 1.0), 0.0)


def monotone_start(mu: Num, mu_min: Num) -> Num:
    """The first monotone barrier parameter: the current complementarity (not below mu_min)."""
    return maximum(mu, mu_min)


def monotone_decrease(mu_bar: Num, mu_min: Num) -> Num:
    """mu_bar's decrease once its barrier problem is solved to 10 mu_bar [WB06, (7)]."""
    return maximum(mu_min, minimum(0.2 * mu_bar, mu_bar**1.5))


def monotone_restart(mu: Num, feas: Num, stat: Num, mu_min: Num) -> Num:
    """mu_bar where the predictor-corrector gives way to the monotone mode after a failed line
    search: at the size of the remaining KKT error [WB06, sec. 2.1]."""
    return maximum(maximum(mu, 0.1 * maximum(feas, stat)), mu_min)


#: s_max of IPOPT's scaled dual infeasibility [WB06, (5)]: the stationarity is divided by the
#: mean size of the multipliers only once that mean exceeds 100
DUAL_SCALE_MAX = 100.0


def barrier_stationarity(rd_max: Num, dual_sum: Num, n_duals: Any) -> Num:
    """The stationarity of the monotone mode's barrier error [WB06, (5)]: ||grad L||_inf / s_d
    with s_d = max(s_max, sum|duals| / n_duals) / s_max, the *mean* multiplier size (s_max =
    100), not the stopping test's 1 + ||duals||_inf [ZM]. Why: below sum Pmin on the 74-turbine
    ROWP one scaled equality multiplier is ~1.4e3 (the unmet P request's marginal), so the
    relative measure reads a dual infeasibility of 2e-3 as 1.6e-6, the barrier problem looks
    solved, and mu_bar fell to 6e-10 within 10 iterations while the dual infeasibility stayed
    at 2e-3 (docs/ipm.md, "Far below Pmin")."""
    mean = dual_sum / maximum(n_duals, 1)
    return rd_max / (maximum(DUAL_SCALE_MAX, mean) / DUAL_SCALE_MAX)


def enters_monotone(monotone: Any, corrected: Any) -> Any:
    """Whether the predictor-corrector gives way to the monotone mode now: at the first
    iteration whose KKT matrix needed the inertia correction (W indefinite on the null space
    of J: a nonconvex region). *A departure from [WB06]*, whose adaptive barrier update falls
    back to the monotone mode when the free mode stops making progress; in a nonconvex region
    Mehrotra's sigma = (mu_aff / mu)^3 drives mu to its floor within a few iterations while
    the iterates still cross the concave region, and every later step is cut by the fraction
    to the boundary (IPOPT with its Mehrotra oracle, mu_oracle=probing, took 762 iterations
    on the nine below-Pmin ROWP requests where its quality function took 382; docs/ipm.md).
    The monotone mode starts at the current mu (:func:`monotone_start`), as IPOPT's fixed mode
    does (at 0.8 of it)."""
    return (~monotone if isinstance(monotone, _ndarray) else not monotone) & corrected


def boundary_fraction(mu: Num, tau_min: float) -> Num:
    """tau = max(tau_min, 1 - mu) of the fraction-to-the-boundary rule, < 1 (stay strictly
    interior)."""
    return minimum(maximum(tau_min, 1.0 - mu), 1.0 - 1e-12)


def dual_safeguard(z: FloatArray, slack: FloatArray, mu: Num, kappa: float) -> FloatArray:
    """The bound duals kept within [mu/(kappa s), kappa mu/s] [WB06, (16)]: the primal-dual
    Hessian close to the primal one, around the complementarity mu actually reached."""
    return np.minimum(np.maximum(z, mu / (kappa * slack)), kappa * mu / slack)


# ---------------------------------------------------------------------------- warm start
def warm_bound_dual(z: FloatArray, obj_scale: Any, push: float) -> FloatArray:
    """A warm start's bound duals in the run's scaling (z~ = z s_f), floored at ``push``
    (``warm_mult_push``: strictly interior)."""
    return np.maximum(z * obj_scale, push)


def warm_barrier(kkt_error: Num, factor: float) -> Num:
    """mu_w, the barrier parameter a warm start is centred at: ``factor`` (``warm_mu_factor``)
    times the warm point's scaled KKT error for the new problem (docs/ipm.md, "Warm start").
    Without the centring the iterates hug the bounds that the new problem releases, the
    classic failure of interior point warm starts."""
    return factor * kkt_error


def warm_slack(slack: FloatArray, z: FloatArray, cap: FloatArray, mu_w: Any) -> FloatArray:
    """A warm start's bound slack raised to min(mu_w / z, cap), cap the cold start's push
    [WB06, (3.6)]: no pair far below the central path at mu_w, no variable moved further from
    its bound than a cold start would put it."""
    return np.maximum(slack, np.minimum(mu_w / z, cap))


def warm_dual(z: FloatArray, slack: FloatArray, mu_w: Any) -> FloatArray:
    """A warm start's bound dual raised to mu_w / slack (after :func:`warm_slack`)."""
    return np.maximum(z, mu_w / slack)


# ---------------------------------------------------------------------------- regularisation
def first_correction(delta_w_boost: Num, delta_w_last: Num, delta_w_init: float) -> Num:
    """The first delta_w tried when the inertia is wrong [WB06, Alg. IC]: delta_w_init the
    first time, else delta_w_last / 3 (not below 1e-20); not below delta_w_boost."""
    return maximum(
        delta_w_boost,
        where(delta_w_last == 0.0, delta_w_init, maximum(1e-20, delta_w_last / 3.0)),
    )


def correction_growth(delta_w_last: Num) -> Num:
    """delta_w's growth while the inertia stays wrong: x100 the first time, x8 after."""
    return where(delta_w_last == 0.0, 100.0, 8.0)


def boosted(delta_w: Num, delta_w_boost: Num, delta_w_init: float) -> Num:
    """The stronger primal regularisation an iteration is repeated with after a failed line
    search: it shortens and turns the step towards steepest descent where the reduced Hessian
    is nearly singular."""
    return maximum(delta_w_init, 100.0 * maximum(delta_w, delta_w_boost))


def relaxed_boost(delta_w_boost: Num) -> Num:
    """The boost after an accepted step: a tenth of it, 0 once below 1e-12."""
    return where(delta_w_boost < 1e-12, 0.0, delta_w_boost / 10.0)


# ---------------------------------------------------------------------------- the filter
def filter_corner(theta: Num, f: Num) -> tuple[Num, Num]:
    """The (theta, f) corner a filter entry forbids, with the margins of [WB06, (22)]."""
    return (1 - GAMMA_THETA) * theta, f - GAMMA_F * theta


def infeasibility_limits(theta0: Num) -> tuple[Num, Num]:
    """(theta_max, theta_min) from the first iterate's infeasibility [WB06, sec. 3.2]: no trial
    point above theta_max; the switching condition applies below theta_min."""
    return 1e4 * maximum(1.0, theta0), 1e-4 * maximum(1.0, theta0)


def round_off(phi0: Num) -> Num:
    """The round-off level of the barrier function: changes below it count as no change
    [WB06, sec. 3.9]."""
    return 10.0 * EPS * maximum(1.0, abs(phi0))


def switching(slope: Num, theta0: Num, theta_min: Num, alpha: Num) -> Any:
    """The switching condition [WB06, (19)]: a descent direction of the barrier function,
    theta small, and alpha (-slope)^s_phi > delta theta^s_theta (the step is then judged by
    the Armijo rule and adds no filter entry)."""
    sw = where(slope < 0, abs(slope) ** S_PHI, 0.0)
    return (slope < 0) & (theta0 <= theta_min) & (alpha * sw > DELTA * theta0**S_THETA)


def sufficient_progress(
    f_type: Any,
    alpha: Num,
    f: Num,
    theta: Num,
    phi: Num,
    f0: Num,
    theta0: Num,
    phi0: Num,
    slope: Num,
    noise: Num,
    eta: float,
) -> Any:
    """The acceptance test of a trial point the filter allows [WB06, (18), (20)]: the Armijo
    rule on the barrier function for an f-type step, else sufficient progress in theta or f
    (by a margin of the round-off level ``noise``)."""
    acc_f = phi <= phi0 + eta * alpha * slope + noise
    acc_h = (theta <= (1 - GAMMA_THETA) * theta0) | (f <= f0 - GAMMA_F * theta0 + noise)
    return where(f_type, acc_f, acc_h)


#: the filter reset heuristic of IPOPT (its options filter_reset_trigger = 5 and
#: max_filter_resets = 5): after this many successive iterations whose full step the filter
#: rejected, the filter is emptied, at most FILTER_MAX_RESETS times a run. Why: on the
#: 74-turbine ROWP (5.59 MW per turbine, 347.5 MW / -63.8 MVAr, case b) the filter's old
#: entries rejected 1002 trial points against 80 rejected for progress, and the run crept with
#: alpha = 0.004 from iteration 36 to its limit of 150 at theta 6e-7; without the filter it
#: ended optimal in 58. IPOPT counts the iterations whose *last* rejected trial was the
#: filter's; ours counts the full step's verdict (one test per iteration, the same in the
#: batched driver, which evaluates the backtracks together).
FILTER_RESET_TRIGGER = 5
FILTER_MAX_RESETS = 5


def filter_reset_due(rejections: Any, resets: Any) -> Any:
    """Whether the filter is to be emptied before this iteration's line search."""
    return (rejections >= FILTER_RESET_TRIGGER) & (resets < FILTER_MAX_RESETS)


# ---------------------------------------------------------------------------- stall test
def stalled(
    can_restore: Any,
    n_logged: Any,
    window: int,
    feas: Any,
    feas_min: float,
    theta0: Any,
    theta_then: Any,
) -> Any:
    """The stall test's first part: the infeasibility has not dropped by 10 % over ``window``
    iterations (theta_then: theta ``window`` iterations ago) while the relative infeasibility
    is above feas_min. The caller adds its second part, diverging multipliers (scaled, > 1e3:
    the signature of constraints that cannot be met; feasible problems have O(1) scaled
    multipliers), and then restores at once instead of the other safeguards."""
    return can_restore & (n_logged > window) & (feas > feas_min) & (theta0 > 0.9 * theta_then)


# ---------------------------------------------------------------------------- delta_c
#: the share of ||c||_1 that the refined Newton step may leave in its own linearisation,
#: ||c + J dx||_1, before the dual regularisation is taken to set the step
#: (:func:`step_misses_linearisation`; docs/ipm.md, "Rating rows with the machine capability":
#: at most 7e-10 in the recorded histories, 2e-3 to 0.9 in the stalled family from its first
#: iteration; measured 1e-5, 1e-3, 1e-2 and 1e-1 on the chart's 12 range solves: 10, 11, 10
#: and 7 of 12 optimal)
LINEAR_MISS = 1e-3
#: the factor delta_c is lowered by at each miss (:func:`lowered_delta_c`)
DELTA_C_CUT = 1e-2


def step_misses_linearisation(miss_l1: Num, c_l1: Num, feas: Num, tol: float, delta_w: Num) -> Any:
    """Whether the refined Newton step of an iteration whose inertia needed correcting
    (delta_w > 0) leaves more than 1e-3 of the infeasibility in its own linearisation
    (||c + J dx||_1 > 1e-3 ||c||_1) while the relative infeasibility is above the tolerance:
    the dual regularisation delta_c of the augmented system, not the problem, then sets the
    step. Newton's step meets J dx = -c; the -delta_c I block moves it by delta_c dlam, which
    the refinement on the unregularised system removes at the rate delta_c / (delta_c +
    lambda_min(J (W + Sigma + delta_w I)^-1 J^T)): slowly where that Schur complement is
    small, as a large delta_w makes it. IPOPT has no delta_c unless the matrix is singular
    [WB06, sec. 3.1]; ours is there for the static pivots' quasi-definiteness [Van95].

    Why delta_w > 0: on the chart's largest P_d at 0.95 pu (a rating row's j with a
    coefficient of 1e-4 in its scaled row, a line's two rated ends active together) the first
    step, with delta_w = 1e-4, missed its linearisation by 9.5 % of c, and from the sixth on,
    with delta_w = 1e2..1e4, by 35-87 %, every step then cut 2-12 times at a scaled
    infeasibility of 3e-6 (docs/ipm.md, "Rating rows with the machine capability"). Without
    an inertia correction the misses of that family's machine dispatches (up to 7e-2 of c at
    their first steps) are harmless, and there delta_c = 1e-9 is what holds the two
    near-parallel rows of a line's ends apart: lowered, 5.28 MW / 0 MVAr went from optimal in
    31 iterations to the iteration limit, every full step raising theta 40-3000 fold. The
    serial method asks only while mu > 1e-4 and only on problems with general inequalities
    (serial.py, ``_lower_delta_c``, says why)."""
    return (feas > tol) & (delta_w > 0.0) & (miss_l1 > LINEAR_MISS * c_l1)


def lowered_delta_c(delta_c: Num, delta_c_min: float) -> Num:
    """delta_c after a step that missed its linearisation: a hundredth of it, not below
    ``delta_c_min`` (the static pivots' (2,2) block kept negative definite far above the
    round-off of the scaled entries, which are O(1))."""
    return maximum(delta_c_min, DELTA_C_CUT * delta_c)

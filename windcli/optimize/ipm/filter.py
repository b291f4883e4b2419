"""The filter line search of our interior point method [WB06, sec. 2.3-2.4] (split out of
:mod:`windcli.optimize.ipm.serial` to be tested alone: tests/optimize/test_ipm_parts.py).

A trial point is accepted when the filter of (infeasibility, objective) pairs allows it and it
makes sufficient progress in either; where the direction is a good descent direction of the
barrier function (switching condition) the Armijo rule on the barrier function decides instead.
One second-order correction of the full step when it is rejected for infeasibility (Maratos
effect); changes at round-off level count as no change [WB06, sec. 3.9].
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from windcli.optimize.ipm.rules import (
    filter_corner,
    round_off,
    sufficient_progress,
    switching,
)
from windcli.optimize.ipm.rules import sum_1d as _sum
from windcli.optimize.ipm.state import (
    Direction,
    FloatArray,
    Frame,
    Iterate,
    LinearSolver,
    fraction_to_boundary,
)
from windcli.optimize.records import fast_init

Evaluate = Callable[[FloatArray], tuple[float, FloatArray, FloatArray]]


class Filter:
    """The set of forbidden (theta, f) corners [WB06, (21)-(22)]."""

    def __init__(self) -> None:
        self.entries: list[tuple[float, float]] = []

    def allows(self, theta: float, f: float) -> bool:
        return not any(theta >= th_j and f >= f_j for th_j, f_j in self.entries)

    def augment(self, theta: float, f: float) -> None:
        """Forbid the region dominated by (theta, f) with the margins of [WB06, (22)]."""
        self.entries.append(filter_corner(theta, f))

    def clear(self) -> None:
        self.entries.clear()

    def __len__(self) -> int:
        return len(self.entries)


def infeasibility(p: int, c: FloatArray, h: FloatArray, s: FloatArray) -> float:
    """theta = ||c||_1 + ||h + s||_1."""
    return float(_sum(np.abs(c)) + (_sum(np.abs(h + s)) if p else 0.0))


def _barrier_parts(
    fr: Frame, st: Iterate, mu_t: float, f: float, dx: FloatArray, s: FloatArray
) -> tuple[float, FloatArray | None, float]:
    """The barrier function at x + dx (bound slacks from the step, as the state carries them),
    and the bound slacks [sl + dx[il], su - dx[iu]] and the sum of logs it computed (None and
    NaN where it did not), for the caller that moves to the point (the IPM's next slacks are
    these very numbers, and its next barrier value takes the sum).

    A slack <= 0 (or NaN) makes the sum of logs non-finite and the barrier value infinite; it
    is tested first, so that the logs never warn and need no ``np.errstate`` (~3 us per call).
    The slacks are formed by one gather, ``dx[bounded] * bound_sign`` (x - d is x + (-d)
    exactly); each group's logs are summed alone."""
    if mu_t <= 0:
        return f, None, math.nan
    nl = fr.il.size
    v = st.primal_slacks[: nl + fr.iu.size] + dx[fr.bounded] * fr.bound_sign
    if np.count_nonzero(v > 0) < v.size or (fr.p and not (s > 0).all()):
        return np.inf, None, math.nan
    lg = np.log(v)
    logs = float(_sum(lg[:nl]) + _sum(lg[nl:]) + (_sum(np.log(s)) if fr.p else 0.0))
    if not math.isfinite(logs):
        return np.inf, None, math.nan
    return f - mu_t * logs, v, logs


def _barrier_here(fr: Frame, st: Iterate, mu_t: float) -> float:
    """The barrier function at the current point (dx = 0: sl + 0 is sl, so the same number
    without the zero step), on the state's concatenated slacks [sl, su, s]."""
    if mu_t <= 0:
        return st.f
    logs_known: float | None = st.__dict__.get("_logs")
    if logs_known is not None:  # the line search's sum at this point (the IPM sets it)
        return st.f - mu_t * logs_known
    v = st.primal_slacks
    if np.count_nonzero(v > 0) < v.size:
        return np.inf
    lg = np.log(v)
    nl, nb = fr.il.size, fr.il.size + fr.iu.size
    logs = float(_sum(lg[:nl]) + _sum(lg[nl:nb]) + (_sum(lg[nb:]) if fr.p else 0.0))
    return st.f - mu_t * logs if math.isfinite(logs) else np.inf


@fast_init
@dataclass(frozen=True)
class Reference:
    """The current point as the line search sees it."""

    f: float  #: objective (scaled)
    theta: float  #: infeasibility
    phi: float  #: barrier function
    slope: float  #: directional derivative of the barrier function along dx
    theta_min: float  #: switching condition applies below this infeasibility
    theta_max: float  #: no trial point above this infeasibility


def acceptable(
    ref: Reference, filt: Filter, alpha: float, f: float, theta: float, phi: float, eta: float
) -> tuple[bool, bool]:
    """(accepted, f-type step) for a trial point with objective f, infeasibility theta and
    barrier value phi at step length alpha [WB06, (18)-(20)]."""
    if not (math.isfinite(phi) and math.isfinite(theta)) or theta > ref.theta_max:
        return False, False
    if not filt.allows(theta, f):
        return False, False
    f_type = bool(switching(ref.slope, ref.theta, ref.theta_min, alpha))
    # changes at round-off level count as no change [WB06, sec. 3.9]
    noise = round_off(ref.phi)
    ok = sufficient_progress(
        f_type, alpha, f, theta, phi, ref.f, ref.theta, ref.phi, ref.slope, noise, eta
    )
    return bool(ok), f_type


def reference_point(
    fr: Frame,
    st: Iterate,
    d: Direction,
    mu_t: float,
    theta_min: float,
    theta_max: float,
    theta: float | None = None,
) -> Reference:
    """The barrier function and its slope along ``d`` at the current point (``theta``: its
    infeasibility, when the caller has it)."""
    il, iu, p = fr.il, fr.iu, fr.p
    theta0 = infeasibility(p, st.c, st.h, st.s) if theta is None else theta
    gbar = st.g.copy()
    if mu_t > 0:
        # [mu/sl, mu/su] by one division of the state's concatenation [sl, su, s]
        q = mu_t / st.primal_slacks
        gbar[il] -= q[: il.size]
        gbar[iu] += q[il.size : il.size + iu.size]
    slope = float(gbar @ d.dx) - (float(mu_t * (d.ds / st.s).sum()) if p and mu_t > 0 else 0.0)
    phi0 = _barrier_here(fr, st, mu_t)
    return Reference(st.f, theta0, phi0, slope, theta_min, theta_max)


@fast_init
@dataclass(frozen=True)
class LineSearchResult:
    accepted: bool
    f_type: bool  #: accepted by the Armijo rule (no filter entry)
    alpha: float  #: primal step length taken
    backtracks: int
    x: FloatArray  #: the accepted point (the current one if not accepted)
    s: FloatArray
    f: float
    c: FloatArray
    h: FloatArray
    step_x: FloatArray  #: x_new - x (with the second-order correction if one was taken)
    theta: float = math.nan  #: infeasibility of the accepted point (nan if none accepted)
    #: without inequalities: the accepted point's bound slacks [sl + dx[il], su - dx[iu]] and
    #: the (finite) sum of their logs, when the barrier value was computed from them
    slacks: FloatArray | None = None
    logs: float = math.nan
    #: the full step (the first trial, before its second-order correction) was rejected by the
    #: filter itself (finite, below theta_max): the count of the filter reset heuristic
    full_step_filtered: bool = False


def filter_line_search(
    fr: Frame,
    st: Iterate,
    d: Direction,
    ref: Reference,
    filt: Filter,
    alpha_max: float,
    tau: float,
    mu_t: float,
    evaluate: Evaluate,
    kkt: LinearSolver,
    eta: float,
    backtrack: float,
    max_backtracks: int,
) -> LineSearchResult:
    """Backtracking from alpha_max by ``backtrack`` until a trial point is acceptable."""
    n, p, il, iu = fr.n, fr.p, fr.il, fr.iu
    s, dx, ds = st.s, d.dx, d.ds
    alpha = alpha_max
    filtered = False
    for k in range(max_backtracks):
        step = alpha * dx
        s_try = s + alpha * ds if p else s
        trial = _try_step(fr, st, ref, filt, evaluate, mu_t, eta, alpha, k, step, s_try)
        if trial.accepted:
            return _with_filtered(trial, filtered)
        if k == 0:
            filtered = filtered_out(ref, filt, trial.f, trial.theta)
        if k == 0 and trial.theta >= ref.theta:
            # second-order correction of the full step (Maratos effect) [WB06, sec. 2.4]
            corr = kkt.solve(np.concatenate([np.zeros(n), -trial.c]))[:n]
            dx_soc = alpha * dx + corr  # x + alpha dx + corr, J corr = -c(x + alpha dx)
            a_soc = fraction_to_boundary(
                np.concatenate((st.sl, st.su)), np.concatenate((dx_soc[il], -dx_soc[iu])), tau
            )
            if a_soc >= 1.0:
                trial = _try_step(fr, st, ref, filt, evaluate, mu_t, eta, alpha, k, dx_soc, s_try)
                if trial.accepted:
                    return _with_filtered(trial, filtered)
        alpha *= backtrack
    return LineSearchResult(
        False, False, alpha, max_backtracks, st.x, st.s, st.f, st.c, st.h, np.zeros(n),
        full_step_filtered=filtered,
    )  # fmt: skip


def filtered_out(ref: Reference, filt: Filter, f: float, theta: float) -> bool:
    """A trial point the filter itself rejects (finite, not above theta_max)."""
    return math.isfinite(theta) and theta <= ref.theta_max and not filt.allows(theta, f)


def _with_filtered(trial: LineSearchResult, filtered: bool) -> LineSearchResult:
    if not filtered:
        return trial
    import dataclasses

    return dataclasses.replace(trial, full_step_filtered=True)


def _try_step(
    fr: Frame,
    st: Iterate,
    ref: Reference,
    filt: Filter,
    evaluate: Evaluate,
    mu_t: float,
    eta: float,
    alpha: float,
    k: int,
    step: FloatArray,
    s_try: FloatArray,
) -> LineSearchResult:
    """The trial point x + step (slacks s_try) judged by :func:`acceptable`: the result of the
    line search if it is accepted; its theta and c serve the second-order correction if not."""
    x_try = st.x + step
    f_try, c_try, h_try = evaluate(x_try)
    theta_try = infeasibility(fr.p, c_try, h_try, s_try)
    phi_try, v_try, logs_try = _barrier_parts(fr, st, mu_t, f_try, step, s_try)
    accepted, f_type = acceptable(ref, filt, alpha, f_try, theta_try, phi_try, eta)
    return LineSearchResult(
        accepted, f_type, alpha, k, x_try, s_try, f_try, c_try, h_try, step, theta_try,
        None if fr.p else v_try, logs_try,
    )  # fmt: skip

"""The barrier target of our interior point method: Mehrotra's predictor-corrector [Meh92,
TQ98] and the monotone (Fiacco-McCormick) safeguard mode [WB06, sec. 2.1] (split out of
:mod:`windcli.optimize.ipm.serial` to be tested alone: tests/optimize/test_ipm_parts.py).

Both return the complementarity right-hand sides r_* = X Z e (+ second-order term) - target of
the direction that is taken.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windcli.optimize.ipm.rules import (
    centring_of,
    mehrotra_centring,
    monotone_decrease,
    monotone_start,
)
from windcli.optimize.ipm.state import (
    _NONE,
    Direction,
    FloatArray,
    Frame,
    Iterate,
    max_steps,
)
from windcli.optimize.records import fast_init


@fast_init
@dataclass(frozen=True)
class Target:
    """The barrier target of one iteration and the right-hand sides it gives."""

    sigma: float  #: centring parameter (target / mu)
    target: float  #: the barrier parameter aimed at
    r_l: FloatArray
    r_u: FloatArray
    r_s: FloatArray
    r_bounded: FloatArray | None = None  #: [r_l, r_u] as one array (r_l, r_u: views of it)


def affine_rhs(st: Iterate) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Right-hand sides of the predictor (affine scaling, sigma = 0) direction: sl zl, su zu
    and s nu, as one product of the state's concatenations [sl, su, s] * [zl, zu, nu]."""
    hit: tuple[FloatArray, FloatArray, FloatArray] | None = st.__dict__.get("_xz_parts")
    if hit is not None:
        return hit
    prod = st.primal_slacks * st.duals
    nl, nb = st.sl.size, st.sl.size + st.su.size
    parts = (prod[:nl], prod[nl:nb], prod[nb:])
    st.__dict__["_xz"], st.__dict__["_xz_parts"] = prod, parts  # kept, as Iterate keeps its own
    return parts


def mehrotra_target(
    fr: Frame,
    st: Iterate,
    affine: Direction,
    mu: float,
    feas: float,
    comp: float,
    tol: float,
    sigma_min: float,
    sigma_max: float,
    mu_min: float,
    products: tuple[FloatArray, FloatArray, FloatArray] | None = None,
) -> Target:
    """sigma = (mu_aff / mu)^3 from the affine step to the boundary, safeguarded (at least 0.1
    while feasibility lags far behind complementarity; within [sigma_min, sigma_max]); target
    max(sigma mu, min(mu, mu_min)); the corrector's right-hand sides carry the second-order term
    dX_aff dZ_aff [Meh92]. ``products``: :func:`affine_rhs` of ``st`` when the caller has it."""
    il, p, n_comp = fr.il, fr.p, fr.n_comp
    a_p, a_d = max_steps(fr, st, affine, 1.0)
    # on the concatenations [sl, su, s] and [zl, zu, nu], with the primal step [dx[il],
    # -dx[iu], ds] of max_steps: xu - a dx is xu + a (-dx) exactly, so the same numbers as
    # group by group, in fewer calls; each group's dot product alone, as before
    dv = affine.__dict__["_primal_step"]
    dz = affine.duals
    nl, nb = il.size, il.size + fr.iu.size
    if n_comp:
        pa = st.primal_slacks + a_p * dv
        za = st.duals + a_d * dz
        mu_aff = (
            float(pa[:nl] @ za[:nl] + pa[nl:nb] @ za[nl:nb] + (pa[nb:] @ za[nb:] if p else 0.0))
            / n_comp
        )
    else:
        mu_aff = 0.0
    sigma, target = mehrotra_centring(
        mu_aff, mu, feas, comp, n_comp, tol, sigma_min, sigma_max, mu_min
    )
    sigma = float(sigma)
    if products is None:
        products = affine_rhs(st)
    if products is st.__dict__.get("_xz_parts"):  # affine_rhs's: views of one product
        xz = st.__dict__["_xz"]
    else:
        xz = np.concatenate(products)
    # r = XZ e + dX_aff dZ_aff - target: xz_u - dxu dzu is xz_u + (-dxu) dzu exactly
    r = xz + dv * dz - target
    r_l, r_u = r[:nl], r[nl:nb]
    r_s = r[nb:] if p else _NONE
    return Target(sigma, target, r_l, r_u, r_s, r[:nb])


def barrier_error(st: Iterate, feas: float, stat: float, mu_b: float) -> float:
    """KKT error of the barrier problem with parameter mu_b [WB06, (5)]."""
    dev = max(
        [
            float(np.abs(a - mu_b).max())
            for a in (st.sl * st.zl, st.su * st.zu, st.s * st.nu)
            if a.size
        ]
        or [0.0]
    )
    return max(feas, stat, dev / (1.0 + float(np.abs(st.x).max())))


def monotone_target(
    fr: Frame,
    st: Iterate,
    mu: float,
    mu_bar: float,
    feas: float,
    stat: float,
    mu_min: float,
) -> tuple[Target, float, bool]:
    """The fixed barrier parameter mu_bar, decreased to max(mu_min, min(0.2 mu_bar,
    mu_bar^1.5)) while its barrier problem is solved to 10 mu_bar [WB06, (7)]. mu_bar < 0 means
    'not set yet' (start at the current mu). Returns (target, new mu_bar, decreased)."""
    p = fr.p
    if mu_bar < 0.0:
        mu_bar = monotone_start(mu, mu_min)
    decreased = False
    while mu_bar > mu_min and barrier_error(st, feas, stat, mu_bar) <= 10.0 * mu_bar:
        mu_bar = monotone_decrease(mu_bar, mu_min)
        decreased = True
    target = mu_bar
    sigma = centring_of(target, mu)
    r_l = st.sl * st.zl - target
    r_u = st.su * st.zu - target
    r_s = st.s * st.nu - target if p else np.zeros(0)
    return Target(sigma, target, r_l, r_u, r_s), mu_bar, decreased

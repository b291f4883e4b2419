"""The barrier target of our interior point method: Mehrotra's predictor-corrector [Meh92,
TQ98] and the monotone (Fiacco-McCormick) safeguard mode [WB06, sec. 2.1] (split out of
:mod:`windcli.optimize.ipm` to be tested alone: tests/test_ipm_parts.py).

Both return the complementarity right-hand sides r_* = X Z e (+ second-order term) - target of
the direction that is taken.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windcli.optimize.ipm_state import (
    _NONE,
    Direction,
    FloatArray,
    Frame,
    Iterate,
    _dx_bounded,
    max_steps,
)


@dataclass(frozen=True)
class Target:
    """The barrier target of one iteration and the right-hand sides it gives."""

    sigma: float  #: centring parameter (target / mu)
    target: float  #: the barrier parameter aimed at
    r_l: FloatArray
    r_u: FloatArray
    r_s: FloatArray


def affine_rhs(st: Iterate) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Right-hand sides of the predictor (affine scaling, sigma = 0) direction."""
    return st.sl * st.zl, st.su * st.zu, st.s * st.nu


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
    xl, xu, s, zl, zu, nu = st.sl, st.su, st.s, st.zl, st.zu, st.nu
    dzl_a, dzu_a, ds_a, dnu_a = affine.dzl, affine.dzu, affine.ds, affine.dnu
    a_p, a_d = max_steps(fr, st, affine, 1.0)
    dxb = _dx_bounded(fr, affine)  # [dx_a[il], dx_a[iu]], gathered once
    dxl_a, dxu_a = dxb[: il.size], dxb[il.size :]
    if n_comp:
        mu_aff = (
            float(
                (xl + a_p * dxl_a) @ (zl + a_d * dzl_a)
                + (xu - a_p * dxu_a) @ (zu + a_d * dzu_a)
                + ((s + a_p * ds_a) @ (nu + a_d * dnu_a) if p else 0.0)
            )
            / n_comp
        )
        sigma = (max(mu_aff, 0.0) / mu) ** 3 if mu > 0 else 0.0
        # safeguard: keep centring while feasibility lags far behind complementarity
        if feas > 1e3 * max(comp, tol):
            sigma = max(sigma, 0.1)
        sigma = float(min(max(sigma, sigma_min), sigma_max))  # np.clip without its overhead
    else:
        sigma = 0.0
    target = max(sigma * mu, min(mu, mu_min))
    xz_l, xz_u, sn = products if products is not None else affine_rhs(st)
    r_l = xz_l + dxl_a * dzl_a - target
    r_u = xz_u - dxu_a * dzu_a - target
    r_s = sn + ds_a * dnu_a - target if p else _NONE
    return Target(sigma, target, r_l, r_u, r_s)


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
        mu_bar = max(mu, mu_min)
    decreased = False
    while mu_bar > mu_min and barrier_error(st, feas, stat, mu_bar) <= 10.0 * mu_bar:
        mu_bar = max(mu_min, min(0.2 * mu_bar, mu_bar**1.5))
        decreased = True
    target = mu_bar
    sigma = target / mu if mu > 0 else 0.0
    r_l = st.sl * st.zl - target
    r_u = st.su * st.zu - target
    r_s = st.s * st.nu - target if p else np.zeros(0)
    return Target(sigma, target, r_l, r_u, r_s), mu_bar, decreased

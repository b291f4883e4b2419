r"""Fifth-order DFIG: the third-order model with the stator flux transients kept, for comparison.

Same frame, per unit, conventions, controls and limits as
:mod:`windcli.dynamics.machines.third_order`
(whose control law this model reuses unchanged: only the machine differs). Two more states per
turbine, the stator flux linkage psi_s = psi_ds + j psi_qs, integrated instead of being set to its
steady value -j v_s:

.. math::

    \frac{1}{\omega_b}\frac{d\psi_s}{dt} = v_s - R_s i_s - j\,\omega_s \psi_s
    \qquad(\omega_s = 1)

    \frac{1}{\omega_b}\frac{d\psi_r}{dt} = v_r - R_r i_r - j\,s\,\psi_r
    \qquad(s = 1 - \omega_r)

    \psi_s = X_{ss} i_s + X_m i_r,\qquad \psi_r = X_m i_s + X_{rr} i_r

([1] sec. 6 (the induction machine in the synchronous frame), [2] eqs. (1)-(4) of the full model,
[3] (15.5)-(15.8); motor convention for both currents.) The rotor equation is the third-order
model's, written in e' = j (X_m/X_rr) psi_r; eliminating i_r from psi_s gives the stator current

    i_s = (psi_s + j e') / X'          (so psi_s = -j v_s returns v_s = e' + j X' i_s)

Air-gap torque (generator sign) T_e = psi_qs i_ds - psi_ds i_qs, terminal powers P_s = -V i_qs,
Q_s = -V i_ds with v_s = j V; the shaft is 2 H omega d omega/dt = P_mec - omega T_e.

R_s is neglected as in the other models (docs/dynamics.md on the appendix's R_s); the stator flux
mode (50 Hz in the d-q frame, the dc offset of the stator currents, which any step of the terminal
voltage excites) is then damped only through the rotor circuit and its current control (measured
on the paper's request: below 0.1 kW 0.23 s after it). It needs a step of about 1 ms to be
resolved (docs/dynamics.md); the trapezoidal rule is A-stable, so a coarser step runs but
aliases it. ``FifthOrderGains.rs_pu`` gives the stator a resistance (the steady state then
carries the stator copper loss as well, which the dispatch's availability does not).
The network stays algebraic (phasors): the stator transients are kept against a network whose own
transients, as fast, are not -- the usual caveat of a fifth-order model in an RMS simulation [2].

References
----------
[1] P. C. Krause, O. Wasynczuk, S. D. Sudhoff, Analysis of Electric Machinery and Drive Systems,
    2nd ed. IEEE Press / Wiley, 2002, ch. 6.
[2] J. B. Ekanayake, L. Holdsworth, X. Wu, N. Jenkins, "Dynamic modeling of doubly fed induction
    generator wind turbines," IEEE Trans. Power Syst., vol. 18, no. 2, pp. 803-809, 2003
    (the fifth-order model and its reduction to third order, sec. II).
[3] P. Kundur, Power System Stability and Control. McGraw-Hill, 1994, sec. 15.1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windcli.core.types import FloatArray
from windcli.dynamics.machines import third_order as third
from windcli.dynamics.machines.reduced import ControlGains, Setpoints, TurbineParams
from windcli.dynamics.machines.third_order import (
    E_D,
    E_Q,
    OMEGA_B_RAD_S,
    ThirdOrderDFIG,
    ThirdOrderGains,
)

STATE_NAMES = (*third.STATE_NAMES, "psi_ds", "psi_qs")
N_STATES = len(STATE_NAMES)
PSI_DS, PSI_QS = third.N_STATES, third.N_STATES + 1


@dataclass(frozen=True)
class FifthOrderGains(ThirdOrderGains):
    """The third-order model's gains and limits, and the stator resistance of this model."""

    #: stator resistance R_s [pu machine]; 0 (default): neglected as in the other models
    rs_pu: float = 0.0


class FifthOrderDFIG(ThirdOrderDFIG):
    """The fifth-order DFIG (stator flux transients kept) as a ``TurbineModel``."""

    name = "fifth-order"
    state_names: tuple[str, ...] = STATE_NAMES

    def __init__(self, gains: ControlGains | None = None) -> None:
        if gains is not None and not isinstance(gains, FifthOrderGains):
            gains = FifthOrderGains(**{k: getattr(gains, k) for k in gains.__dataclass_fields__})
        fifth = gains or FifthOrderGains()
        super().__init__(fifth)
        self.rs_pu = fifth.rs_pu

    def _currents(
        self, p: TurbineParams, x: FloatArray, v_pu: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(i_ds, i_qs, i_dr, i_qr): i_s = (psi_s + j e')/X', i_r = (psi_r - X_m i_s)/X_rr."""
        c = self._c(p)
        e_d, e_q = x[:, E_D], x[:, E_Q]
        i_ds = (x[:, PSI_DS] - e_q) / c.xp
        i_qs = (x[:, PSI_QS] + e_d) / c.xp
        i_dr = e_q / p.xm_pu - c.k_mr * i_ds
        i_qr = -e_d / p.xm_pu - c.k_mr * i_qs
        return i_ds, i_qs, i_dr, i_qr

    def evaluate(
        self, p: TurbineParams, x: FloatArray, v_pu: FloatArray, s: Setpoints
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(dx/dt, P, Q): the third-order control law with the stator flux as a state."""
        cur = self._currents(p, x, v_pu)
        i_ds, i_qs = cur[0], cur[1]
        psi_d, psi_q = x[:, PSI_DS], x[:, PSI_QS]
        p_s = -v_pu * i_qs  # terminal power, v_s = j V (generator sign)
        q_s = -v_pu * i_ds
        t_e = psi_q * i_ds - psi_d * i_qs  # air-gap torque (generator sign) [1]
        dx, p_out, q_out = self._evaluate(p, x, v_pu, s, cur, p_s, q_s, t_e)
        # stator flux [1], [3]: d psi_s/dt = omega_b (v_s - R_s i_s - j psi_s), v_s = j V
        dx[:, PSI_DS] = OMEGA_B_RAD_S * (-self.rs_pu * i_ds + psi_q)
        dx[:, PSI_QS] = OMEGA_B_RAD_S * (v_pu - self.rs_pu * i_qs - psi_d)
        return dx, p_out, q_out

    def rotor_loss(self, p: TurbineParams, x: FloatArray, v_pu: FloatArray) -> FloatArray:
        """R_r |i_r|^2 (+ R_s |i_s|^2 when the stator has a resistance). [pu machine]"""
        i_ds, i_qs, i_dr, i_qr = self._currents(p, x, v_pu)
        return np.asarray(p.rr_pu * (i_dr**2 + i_qr**2) + self.rs_pu * (i_ds**2 + i_qs**2))

    def _steady_states(self, x: FloatArray, v_pu: FloatArray) -> FloatArray:
        """The third-order equilibrium with psi_s = -j v_s = V (d axis; R_s = 0)."""
        x5 = np.zeros((x.shape[0], N_STATES))
        x5[:, : third.N_STATES] = x
        x5[:, PSI_DS] = v_pu
        return x5

r"""The DFIG's rotor copper loss at a steady operating point: what the turbine's electrical output
falls short of its mechanical power (docs/turbine.md, "Rotor loss"; docs/dynamics.md).

The paper's operating points (10)-(25) are lossless: the available power Po is the aerodynamic
optimum. The simulation's DFIG models keep the rotor resistance R_r (the third-order model needs
it for its rotor time constant), so in the steady state the turbine delivers

.. math:: P = \omega_r P_s - R_r |i_r|^2 = P_{mec} - R_r |i_r|^2

(the rotor voltage equation times conj(i_r) with d psi_r/dt = 0: [1] eqs. (1)-(6), [2] sec. 15.1;
R_s neglected as in docs/dynamics.md). The rotor current follows from the stator equations with the
stator transients and R_s neglected, q axis on the terminal voltage V, motor-convention currents
([3] eqs. (10)-(13), [4] eq. (3)):

.. math::

    i_{qr} = \frac{X_{ss}}{X_m V} P_s,\qquad i_{dr} = \frac{X_{ss} Q + V^2}{X_m V},\qquad
    P_s = P_{mec}/\omega_r

so the loss depends on the reactive output Q and on V as well as on P. windcli evaluates it at a
stated reference, V = 1 pu and Q = :data:`LOSS_REFERENCE_Q_PU` (the upper end of the paper's Q box
(7)); the loss grows with Q over the whole box (i_dr >= 0 for Q >= -V^2/X_ss = -0.43 pu), so a
set-point at the available power so reduced is reachable anywhere in the box at 1 pu.

References
----------
[1] J. B. Ekanayake, L. Holdsworth, X. Wu, N. Jenkins, "Dynamic modeling of doubly fed induction
    generator wind turbines," IEEE Trans. Power Syst., vol. 18, no. 2, pp. 803-809, 2003.
[2] P. Kundur, Power System Stability and Control. McGraw-Hill, 1994, sec. 15.1.
[3] J. G. Slootweg, S. W. H. de Haan, H. Polinder, W. L. Kling, "General model for representing
    variable speed wind turbines in power system dynamics simulations," IEEE Trans. Power Syst.,
    vol. 18, no. 1, pp. 144-151, 2003.
[4] T. Lund, P. Sorensen, J. Eek, "Reactive power capability of a wind turbine with doubly fed
    induction generator," Wind Energy, vol. 10, no. 4, pp. 379-394, 2007.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from windcli.core.types import FloatArray
from windcli.turbine.parameters import TurbineModel

#: reactive output at which the available power's rotor loss is taken [pu machine]: the upper
#: end of the paper's Q box (7), 0.28 MVAr on the 660 kVA machine (0.4242 pu; about power factor
#: 0.92 at the rated power). Below it a turbine at Po has a little power to spare
LOSS_REFERENCE_Q_PU = 0.28 / 0.66

#: terminal voltage of that reference [pu]
LOSS_REFERENCE_V_PU = 1.0


def _coefficients(
    model: TurbineModel, omega_pu: npt.ArrayLike, q_pu: npt.ArrayLike, v_pu: npt.ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """(a, b) with R_r |i_r|^2 = R_r ((a P_mec)^2 + b^2): a = X_ss/(X_m V omega), b = i_dr."""
    xss = model.xs_pu + model.xm_pu
    w = np.asarray(omega_pu, dtype=float)
    v = np.asarray(v_pu, dtype=float)
    q = np.asarray(q_pu, dtype=float)
    a = xss / (model.xm_pu * v * w)  # i_qr = a P_mec ([3] (13), P_s = P_mec / omega)
    b = (xss * q + v**2) / (model.xm_pu * v)  # i_dr ([3] (13))
    return np.asarray(a), np.asarray(b)


def rotor_loss_pu(
    model: TurbineModel,
    p_mec_pu: npt.ArrayLike,
    omega_pu: npt.ArrayLike,
    q_pu: npt.ArrayLike = LOSS_REFERENCE_Q_PU,
    v_pu: npt.ArrayLike = LOSS_REFERENCE_V_PU,
) -> FloatArray:
    """R_r |i_r|^2 of the steady state with mechanical power ``p_mec_pu`` at ``omega_pu``, output
    ``q_pu`` at terminal voltage ``v_pu`` (module docstring). [pu machine]"""
    a, b = _coefficients(model, omega_pu, q_pu, v_pu)
    p = np.asarray(p_mec_pu, dtype=float)
    return np.asarray(model.rr_pu * ((a * p) ** 2 + b**2))


def rotor_loss_of_output_pu(
    model: TurbineModel,
    p_out_pu: npt.ArrayLike,
    omega_pu: npt.ArrayLike,
    q_pu: npt.ArrayLike = LOSS_REFERENCE_Q_PU,
    v_pu: npt.ArrayLike = LOSS_REFERENCE_V_PU,
) -> FloatArray:
    """The loss L of the steady state that *delivers* ``p_out_pu``: L = R_r (a^2 (P + L)^2 + b^2)
    solved for L (the smaller root of the quadratic, in the form stable for R_r -> 0). [pu]"""
    a, b = _coefficients(model, omega_pu, q_pu, v_pu)
    p = np.asarray(p_out_pu, dtype=float)
    k = model.rr_pu * a**2  # A L^2 - B L + c = 0 with A = k, B = 1 - 2 k P, c = R_r (a^2 P^2 + b^2)
    big_b = 1.0 - 2.0 * k * p
    c = model.rr_pu * ((a * p) ** 2 + b**2)
    return np.asarray(2.0 * c / (big_b + np.sqrt(np.maximum(big_b**2 - 4.0 * k * c, 0.0))))

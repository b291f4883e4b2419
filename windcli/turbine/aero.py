"""Rotor aerodynamics: Cp(lambda, beta), the optimum power and the optimum curve, eqs. (10)-(16).

Pure functions, vectorised over any broadcastable arrays of turbines and wind speeds. Speeds are
per unit on the generator's synchronous speed (omega_r of eq. (16) divided by (p/2) * 1500 rpm,
which is the mechanical generator speed over 1500 rpm for the paper's 4-pole machine); powers are
per unit on the turbine's rated power, or MW where the name says so.

References
----------
.. [1] R. G. de Almeida, E. D. Castronuovo, J. A. Pecas Lopes, "Optimum Generation Control in
   Wind Parks When Carrying Out System Operator Requests", IEEE Trans. Power Systems, sec. II-C.
.. [2] J. G. Slootweg, S. W. H. de Haan, H. Polinder, W. L. Kling, "Modeling wind turbines in power
   system dynamics simulations", IEEE PES Summer Meeting, 2001 (the Cp formula, beta in degrees).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from windcli.core.types import FloatArray
from windcli.turbine.parameters import TurbineModel

ArrayLike = npt.ArrayLike


def power_coefficient(tip_speed_ratio: ArrayLike, pitch_deg: ArrayLike) -> FloatArray:
    r"""Power coefficient of the rotor, eqs. (11)-(12) of [1] (Slootweg's formula [2]).

    .. math:: C_p = 0.22 (116/\lambda_i - 0.4\beta - 5) e^{-12.5/\lambda_i},\quad
              1/\lambda_i = 1/(\lambda + 0.08\beta) - 0.035/(\beta^3 + 1)

    The paper writes lambda_opt in (11)-(12); the formula holds for any tip speed ratio and is
    used so. It is not clipped: it turns negative far from the optimum (the rotor would motor).

    Parameters
    ----------
    tip_speed_ratio : array_like
        lambda = omega_t R / U_w, eq. (13). [-]
    pitch_deg : array_like
        Blade pitch angle beta. [deg]

    Returns
    -------
    numpy.ndarray
        Cp. [-]
    """
    lam = np.asarray(tip_speed_ratio, dtype=float)
    beta = np.asarray(pitch_deg, dtype=float)
    inv_lambda_i = 1.0 / (lam + 0.08 * beta) - 0.035 / (beta**3 + 1.0)  # Eq. (12)
    return 0.22 * (116.0 * inv_lambda_i - 0.4 * beta - 5.0) * np.exp(-12.5 * inv_lambda_i)  # (11)


#: the maximum of Cp(lambda, 0), in closed form. At beta = 0, eq. (12) is 1/lambda_i =
#: 1/lambda - 0.035 =: u, and eq. (11) is Cp = 0.22 (116 u - 5) exp(-12.5 u), whose derivative in u,
#: 0.22 exp(-12.5 u) (116 - 12.5 (116 u - 5)), vanishes once, at u* = (116 + 62.5) / (12.5 * 116);
#: Cp rises before it and falls after it, so u* is the maximum, lambda_opt = 1 / (u* + 0.035).
#: (Formerly a bounded scalar minimisation on each new process, 0.9 s with the scipy.optimize
#: import; the two agree to its 1e-10 tolerance, tests/turbine/test_turbine.py.)
_U_OPT = (116.0 + 12.5 * 5.0) / (12.5 * 116.0)  # 1/lambda_i at the optimum, Eqs. (11)-(12)
_LAMBDA_OPT = 1.0 / (_U_OPT + 0.035)  # Eq. (12) at beta = 0
_CP_MAX = 0.22 * (116.0 * _U_OPT - 5.0) * math.exp(-12.5 * _U_OPT)  # Eq. (11)


def lambda_opt() -> float:
    """Tip speed ratio of Cp max at beta = 0, the lambda_opt of eq. (13) (6.3250). [-]"""
    return _LAMBDA_OPT


def cp_max() -> float:
    """Maximum of Cp(lambda, 0) of eqs. (11)-(12) (0.43821). [-]"""
    return _CP_MAX


def tip_speed_ratio(
    model: TurbineModel, omega_pu: ArrayLike, wind_speed_ms: ArrayLike
) -> FloatArray:
    """lambda = omega_t R / U_w, eq. (13), with omega_t from omega_r by eq. (16).

    Parameters
    ----------
    omega_pu : array_like
        Rotor speed referred to the generator side, omega_r. [pu]
    wind_speed_ms : array_like
        Wind speed U_w. [m/s]
    """
    omega_t = np.asarray(omega_pu, dtype=float) * model.omega_turbine_base_rad_s  # Eq. (16)
    return omega_t * model.rotor_radius_m / np.asarray(wind_speed_ms, dtype=float)  # Eq. (13)


def wind_power_pu(model: TurbineModel, wind_speed_ms: ArrayLike) -> FloatArray:
    """0.5 rho A U^3, the power in the wind through the rotor disc, eq. (10) without Cp. [pu]"""
    u = np.asarray(wind_speed_ms, dtype=float)
    return 0.5 * model.air_density_kgm3 * model.area_m2 * u**3 / (model.rated_power_kw * 1e3)


def aerodynamic_power_pu(
    model: TurbineModel, omega_pu: ArrayLike, pitch_deg: ArrayLike, wind_speed_ms: ArrayLike
) -> FloatArray:
    """Mechanical power of the rotor, 0.5 rho Cp(lambda, beta) A U^3, eq. (10). [pu]

    Eq. (10) states it at the optimum; here Cp is evaluated at the actual lambda and beta.
    """
    lam = tip_speed_ratio(model, omega_pu, wind_speed_ms)
    return power_coefficient(lam, pitch_deg) * wind_power_pu(model, wind_speed_ms)  # Eq. (10)


def optimum_power_pu(model: TurbineModel, wind_speed_ms: ArrayLike) -> FloatArray:
    """P_opt = 0.5 rho Cp_max A U^3, eq. (10), before the rated-power cap. [pu]"""
    return cp_max() * wind_power_pu(model, wind_speed_ms)  # Eq. (10)


def optimum_speed_pu(model: TurbineModel, wind_speed_ms: ArrayLike) -> FloatArray:
    """omega_r at lambda_opt, eqs. (13) and (16), before the speed limit. [pu]"""
    omega_t = lambda_opt() * np.asarray(wind_speed_ms, dtype=float) / model.rotor_radius_m  # (13)
    return omega_t / model.omega_turbine_base_rad_s  # Eq. (16)


def k_opt_si(model: TurbineModel, cp: float | None = None, lam: float | None = None) -> float:
    """k_opt = 0.5 rho (Cp / lambda^3) pi R^5, eq. (15), on the turbine shaft. [W s^3 / rad^3]

    P = k_opt omega_t^3 with omega_t the rotor speed in rad/s. The paper's (14) writes
    P = k_opt omega_r^3 with omega_r on the generator side; that needs k_opt / ((p/2) G)^3, which
    :func:`k_opt_pu` gives in per unit. ``cp``, ``lam`` default to Cp max and lambda_opt; another
    point on Cp(lambda, 0) gives k_op1 of eq. (20).
    """
    cp = cp_max() if cp is None else cp
    lam = lambda_opt() if lam is None else lam
    return 0.5 * model.air_density_kgm3 * (cp / lam**3) * math.pi * model.rotor_radius_m**5  # (15)


def k_opt_pu(model: TurbineModel, cp: float | None = None, lam: float | None = None) -> float:
    """k_opt of eq. (14)-(15) with P in pu of rated power and omega_r in pu: P = k omega^3."""
    return (
        k_opt_si(model, cp, lam) * model.omega_turbine_base_rad_s**3 / (model.rated_power_kw * 1e3)
    )  # Eq. (14)-(16)


def rated_wind_ms(model: TurbineModel) -> float:
    """Wind speed at which P_opt of eq. (10) reaches the rated power. [m/s]"""
    return float((1.0 / float(optimum_power_pu(model, 1.0))) ** (1.0 / 3.0))

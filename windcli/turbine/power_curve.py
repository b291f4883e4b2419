"""Power-curve turbines: Po and Ct from a tabulated curve, beside the paper's Cp model.

A windIO turbine gives its performance as a power curve and a thrust (Ct) curve, not as the
paper's Cp(lambda, beta) of eqs. (11)-(12). A power-curve model (a turbine model file with a
``[power_curve]`` table, docs/turbine.md "Power-curve turbines") makes such a turbine usable as
given:

- Po(U), the available power of eq. (6): the curve, linearly interpolated, 0 below cut-in and
  above cut-out (the turbine is stopped there), capped at the rated power;
- Pmin = (1 - deload/100) Po, as eqs. (18)-(19) give it for the Cp model. DEPARTURE: the paper
  derives the deloaded point from the rotor's Cp at a higher speed (eqs. (20)-(23)); a power curve
  holds no rotor aerodynamics, so the deload is taken as the same fraction of Po without its
  speed and pitch;
- Ct(U) for the wake model: the curve, linearly interpolated (clamped at its ends inside
  cut-in..cut-out), 0 where the turbine is stopped (a parked rotor, as the Cp model's).

What needs the rotor's aerodynamics (the optimum speed and pitch, the dynamic simulation, the
smallest-deload search of eqs. (20)-(23)) is refused for a power-curve model in one line
(:func:`require_cp_model`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import BoolArray, FloatArray
from windcli.turbine.parameters import PowerCurve, TurbineModel


def curve_of(model: TurbineModel) -> PowerCurve:
    """The model's power curve (an :class:`InputError` for a Cp model, which has none)."""
    if model.power_curve is None:
        raise InputError(model.source, "power_curve", None, "a power-curve turbine model")
    return model.power_curve


def available_power_mw(model: TurbineModel, wind_speed_ms: Any) -> tuple[FloatArray, BoolArray]:
    """Po of eq. (6) from the power curve [MW] and the stopped mask: linear interpolation, 0
    outside cut-in..cut-out, at most the rated power (module docstring)."""
    c = curve_of(model)
    u = np.asarray(wind_speed_ms, dtype=float)
    p_kw = np.interp(u, c.wind_speeds_ms, c.power_kw, left=0.0, right=0.0)
    running = (u >= model.cut_in_ms) & (u <= model.cut_out_ms)
    po = np.where(running, np.minimum(p_kw, model.rated_power_kw), 0.0) / 1e3
    return po, ~running | (po <= 0.0)


def thrust_coefficient(model: TurbineModel, wind_speed_ms: Any) -> FloatArray:
    """Ct(U) from the thrust curve, 0 where the turbine is stopped (module docstring). [-]"""
    c = curve_of(model)
    u = np.asarray(wind_speed_ms, dtype=float)
    ct = np.interp(u, c.ct_wind_speeds_ms, c.ct)
    _, stopped = available_power_mw(model, u)
    return np.where(stopped, 0.0, ct)


def require_cp_model(model: TurbineModel, what: str) -> None:
    """Refuse a power-curve model where ``what`` needs the paper's Cp aerodynamics: one line."""
    if model.power_curve is not None:
        raise InputError(
            model.source,
            "turbine model",
            model.name,
            f"a Cp-model turbine ({what} needs the rotor aerodynamics of eqs. (10)-(16), which "
            'a power-curve model does not hold; docs/turbine.md "Power-curve turbines")',
        )

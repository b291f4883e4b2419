r"""Wake-aware available power: each turbine's Po from a wake model of PyWake (DTU).

With turbine positions in the park file (``[[turbine]] x_m``, ``y_m``; x east, y north), a
free-stream wind speed and a wind direction, PyWake's engineering wake models give the effective
wind speed at each rotor; the available power is **our turbine model's power curve** (the optimum
power (10)-(16) capped at the rated power, 0 outside cut-in/cut-out, windcli.turbine) at that
speed. The paper assumes equal wind at all turbines (sec. III-A); this module is an extension
(issue 11, item 4). Documentation: docs/wake.md.

Why PyWake rather than FLORIS: PyWake ships the Horns Rev 1 layout with the Vestas V80 power and
thrust curves (``py_wake.examples.data.hornsrev1``), which the studies use and the tests compare
against; its wake models are plain numpy (no compiled parts, installs from PyPI here), take any
tabulated power and thrust curve in one call (``PowerCtTabular``), and are validated by DTU
against Horns Rev measurements. FLORIS would serve equally for the physics.

Thrust curve (the paper gives none). Loss-corrected actuator-disc momentum theory
(Burton et al., *Wind Energy Handbook*, sec. 3.2):

.. math::
    C_p(U) = \eta\, 4a(1-a)^2, \qquad C_t(U) = 4a(1-a), \qquad 0 \le a \le 1/3,

where :math:`C_p(U) = P_o(U) / (\tfrac12 \rho \pi R^2 U^3)` comes from our power curve and the
rotor efficiency :math:`\eta` is fixed by one design figure: :math:`C_t = 0.80` where
:math:`C_p = C_{p,max}` (the V80 data: 0.79-0.82 from 4 to 10 m/s). For the V80 this reproduces
the manufacturer's thrust curve above rated within 0.03 (docs/wake.md has the table).

References
----------
.. [1] M. M. Pedersen et al., "PyWake 2.5.0: An open-source wind farm simulation tool", DTU Wind
   Energy, 2023. https://gitlab.windenergy.dtu.dk/TOPFARM/PyWake
.. [2] M. Bastankhah, F. Porte-Agel, "A new analytical model for wind-turbine wakes", Renewable
   Energy 70, 2014.
.. [3] N. O. Jensen, "A note on wind generator interaction", Risoe-M-2411, 1983.
.. [4] T. Burton, N. Jenkins, D. Sharpe, E. Bossanyi, Wind Energy Handbook, 2nd ed., Wiley, 2011.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray
from windcli.network.park import Park
from windcli.resource.availability import park_fleet
from windcli.turbine import operating
from windcli.turbine.model import TurbineModel

#: thrust coefficient at the power coefficient's maximum (the design point); V80 data 0.79-0.82
CT_AT_CP_MAX = 0.80
#: wind speeds of the tabulated curves handed to PyWake [m/s]
CURVE_WIND_MS = np.round(np.arange(0.0, 35.0 + 1e-9, 0.05), 10)
#: wake models offered, by name: PyWake's literature implementations with their published
#: constants
WAKE_MODELS = {
    "bastankhah": "Bastankhah & Porte-Agel 2014 Gaussian wake, k = 0.0324555, linear sum [2]",
    "noj": "N. O. Jensen 1983 top-hat wake, k = 0.1, squared sum, area overlap [3]",
}
DEFAULT_WAKE_MODEL = "bastankhah"
#: turbulence intensity of the uniform site; neither model above uses it (their wake expansion
#: is fixed), PyWake's site needs a value
SITE_TI = 0.06


@dataclass(frozen=True)
class PowerThrustCurve:
    """A turbine's tabulated power and thrust curves, as handed to the wake model."""

    name: str
    wind_ms: FloatArray
    power_mw: FloatArray
    ct: FloatArray
    diameter_m: float
    hub_height_m: float


@dataclass(frozen=True)
class WakeAvailability:
    """Po per turbine with and without wakes, for one wind speed and direction.

    ``p_available_mw`` is our power curve at ``effective_wind_ms``; ``p_pywake_mw`` is PyWake's own
    power from the tabulated curve (they differ by the table's interpolation, < 1e-3 relative).
    """

    wind_speed_ms: float
    wind_direction_deg: float
    wake_model: str
    turbine_names: tuple[str, ...]
    effective_wind_ms: FloatArray
    p_available_mw: FloatArray
    p_free_mw: FloatArray
    p_pywake_mw: FloatArray
    ct: FloatArray

    @property
    def wake_loss_pct(self) -> float:
        """Park wake loss: 100 (1 - sum Po / sum Po without wakes). [%]"""
        free = float(self.p_free_mw.sum())
        return 0.0 if free == 0 else 100.0 * (1.0 - float(self.p_available_mw.sum()) / free)


def available_power_mw(model: TurbineModel, wind_ms: Any) -> FloatArray:
    """Our power curve: Po(U) = optimum power (10)-(16) capped at rated, 0 when stopped, eq. (6)
    (:func:`windcli.turbine.operating.available_power_mw` without the stopped mask). [MW]"""
    return operating.available_power_mw(model, np.asarray(wind_ms, dtype=float))[0]


def ct_from_cp(cp: Any, cp_design: float, ct_at_cp_max: float = CT_AT_CP_MAX) -> FloatArray:
    """Ct from Cp by loss-corrected momentum theory: Cp = eta 4a(1-a)^2, Ct = 4a(1-a), a <= 1/3,
    with eta such that Ct(cp_design) = ct_at_cp_max (module docstring, [4] sec. 3.2). [-]"""
    a_design = (1.0 - math.sqrt(1.0 - ct_at_cp_max)) / 2.0  # Ct = 4a(1-a) solved for a
    eta = cp_design / (4.0 * a_design * (1.0 - a_design) ** 2)
    target = np.clip(np.asarray(cp, dtype=float) / eta, 0.0, 16.0 / 27.0)  # 16/27 at a = 1/3
    lo, hi = np.zeros_like(target), np.full_like(target, 1.0 / 3.0)
    for _ in range(60):  # bisection: 4a(1-a)^2 increases on [0, 1/3]
        mid = (lo + hi) / 2
        below = 4 * mid * (1 - mid) ** 2 < target
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    a = np.where(target > 0, (lo + hi) / 2, 0.0)  # a stopped rotor (Cp = 0) has no thrust
    return np.asarray(4 * a * (1 - a))


def thrust_coefficient(
    model: TurbineModel, wind_ms: Any, ct_at_cp_max: float = CT_AT_CP_MAX
) -> FloatArray:
    """Ct(U) of our turbine model: :func:`ct_from_cp` of the Cp of our power curve; a
    power-curve model's own Ct curve (windcli/turbine/power_curve.py). [-]"""
    if model.power_curve is not None:
        from windcli.turbine import power_curve

        return power_curve.thrust_coefficient(model, wind_ms)
    from windcli.turbine.aero import cp_max
    from windcli.turbine.operating import SEGMENT_SPEED_MIN, line_segment, optimum_aero_power_pu

    u = np.asarray(wind_ms, dtype=float)
    # the rotor's Cp: its aerodynamic power, Po plus the rotor loss (docs/turbine.md)
    p_w = np.nan_to_num(optimum_aero_power_pu(model, u)) * model.rated_power_mw * 1e6
    with np.errstate(divide="ignore", invalid="ignore"):
        cp = np.where(u > 0, p_w / (0.5 * model.air_density_kgm3 * model.area_m2 * u**3), 0.0)
    # on the constant-speed segment at low wind the rotor runs above its optimum tip-speed
    # ratio: its Cp falls, its thrust does not (it rises with lambda, which this leaves out), so
    # Ct there is taken as the optimum's (docs/turbine.md, "Speed window")
    cp = np.where(line_segment(model, u) == SEGMENT_SPEED_MIN, cp_max(), cp)
    return ct_from_cp(cp, cp_max(), ct_at_cp_max)


def model_curve(model: TurbineModel, ct_at_cp_max: float = CT_AT_CP_MAX) -> PowerThrustCurve:
    """Tabulated power and thrust of one of our turbine models, for the wake model."""
    u = CURVE_WIND_MS
    return PowerThrustCurve(
        name=model.name,
        wind_ms=u,
        power_mw=available_power_mw(model, u),
        ct=thrust_coefficient(model, u, ct_at_cp_max),
        diameter_m=2.0 * model.rotor_radius_m,
        # no shear, no ground model: hub height does not enter; the V80's ratio 70 m / 40 m
        hub_height_m=1.75 * model.rotor_radius_m,
    )


def _pywake() -> Any:
    try:
        import py_wake
    except ImportError:
        raise InputError(
            "wind_direction_deg", "py_wake", "not installed", "pip install 'windcli[wake]'"
        ) from None
    return py_wake


def pywake_turbines(curves: list[PowerThrustCurve]) -> Any:
    """PyWake WindTurbines of our tabulated curves (one type per curve)."""
    _pywake()
    from py_wake.wind_turbines import WindTurbine, WindTurbines
    from py_wake.wind_turbines.power_ct_functions import PowerCtTabular

    wts = [
        WindTurbine(
            name=c.name,
            diameter=c.diameter_m,
            hub_height=c.hub_height_m,
            powerCtFunction=PowerCtTabular(c.wind_ms, c.power_mw * 1e6, "w", c.ct),
        )
        for c in curves
    ]
    return wts[0] if len(wts) == 1 else WindTurbines.from_WindTurbine_lst(wts)


def wind_farm_model(wake_model: str, turbines: Any) -> Any:
    """The PyWake wind farm model of name ``wake_model`` on a uniform site, for ``turbines``."""
    _pywake()
    from py_wake.literature.gaussian_models import Bastankhah_PorteAgel_2014
    from py_wake.literature.noj import Jensen_1983
    from py_wake.site import UniformSite

    site = UniformSite(p_wd=[1.0], ti=SITE_TI)
    if wake_model == "bastankhah":
        return Bastankhah_PorteAgel_2014(site, turbines, k=0.0324555)
    if wake_model == "noj":
        return Jensen_1983(site, turbines)
    raise InputError("wake_model", "name", wake_model, f"one of {sorted(WAKE_MODELS)}")


def run_pywake(
    wfm: Any, x_m: FloatArray, y_m: FloatArray, types: Any, wind_ms: float, directions_deg: Any
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Flow cases at one speed and several directions: effective wind [m/s], power [MW] and Ct
    per (direction, turbine) from PyWake, shape (n_directions, n_turbines)."""
    import warnings

    wd = np.atleast_1d(np.asarray(directions_deg, dtype=float))
    n = len(x_m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # PyWake's and xarray's notices
        sim = wfm(x_m, y_m, type=types, wd=wd, ws=[wind_ms])
        # PyWake's arrays are (turbine, direction, speed)
        ws_eff = np.asarray(sim.WS_eff.values, dtype=float).reshape(n, wd.size).T
        power = np.asarray(sim.Power.values, dtype=float).reshape(n, wd.size).T / 1e6
        ct = np.asarray(sim.CT.values, dtype=float).reshape(n, wd.size).T
    return ws_eff, power, ct


def _check(name: str, value: float, lo: float, hi: float, what: str) -> float:
    if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
        raise InputError(name, "value", value, what)
    return float(value)


def wake_availability(
    park: Park,
    wind_speed_ms: float,
    wind_direction_deg: float,
    *,
    wake_model: str = DEFAULT_WAKE_MODEL,
    ct_at_cp_max: float = CT_AT_CP_MAX,
    curves: Mapping[str, PowerThrustCurve] | None = None,
) -> WakeAvailability:
    """Po of every turbine of ``park`` behind the wakes of the others, for one free-stream wind
    speed [m/s] and the direction it comes from [deg, clockwise from north; 270 = from the west,
    blowing towards +x]; the options as in :func:`wake_availability_sweep`."""
    if isinstance(wind_direction_deg, bool) or not isinstance(wind_direction_deg, int | float):
        raise InputError("wind_direction_deg", "value", wind_direction_deg, "degrees from north")
    return wake_availability_sweep(
        park,
        wind_speed_ms,
        [wind_direction_deg],
        wake_model=wake_model,
        ct_at_cp_max=ct_at_cp_max,
        curves=curves,
    )[0]


def wake_availability_sweep(
    park: Park,
    wind_speed_ms: float,
    wind_directions_deg: Any,
    *,
    wake_model: str = DEFAULT_WAKE_MODEL,
    ct_at_cp_max: float = CT_AT_CP_MAX,
    curves: Mapping[str, PowerThrustCurve] | None = None,
) -> tuple[WakeAvailability, ...]:
    """:func:`wake_availability` for several wind directions in one PyWake run.

    Parameters
    ----------
    park : Park
        Needs ``x_m``, ``y_m`` for every turbine (docs/park-format.md).
    wind_speed_ms : float
        Free-stream wind speed at hub height. [m/s]
    wind_directions_deg : array_like
        Directions the wind comes from, clockwise from north (270 = from the west, blowing
        towards +x). [deg]
    wake_model : str
        One of :data:`WAKE_MODELS`.
    ct_at_cp_max : float
        The design thrust coefficient fixing the thrust curve (module docstring). [-]
    curves : mapping of model name to PowerThrustCurve, optional
        Tabulated curves the wake model uses instead of those of our models (e.g. a maker's
        thrust curve); the available power is still our power curve at the effective wind.
    """
    u = _check("wind_speed_ms", wind_speed_ms, 0.0, 100.0, "a free-stream speed in [0, 100] m/s")
    wds = [
        _check("wind_direction_deg", float(d), -360.0, 720.0, "degrees from north") % 360.0
        for d in np.atleast_1d(np.asarray(wind_directions_deg, dtype=float))
    ]  # PyWake's wind rose is tabulated on [0, 360)
    if park.turbine_x_m is None or park.turbine_y_m is None:
        raise InputError(
            park.source, "turbine[0].x_m", None, "turbine positions x_m, y_m (for the wake model)"
        )
    if wake_model not in WAKE_MODELS:
        raise InputError("wake_model", "name", wake_model, f"one of {sorted(WAKE_MODELS)}")
    fleet = park_fleet(park)
    types = fleet.model_index
    given = {} if curves is None else curves
    tables = [
        given.get(n) or model_curve(m, ct_at_cp_max)
        for n, m in zip(fleet.model_names, fleet.models, strict=True)
    ]
    wfm = wind_farm_model(wake_model, pywake_turbines(tables))
    ws_eff, p_pywake, ct = run_pywake(wfm, park.turbine_x_m, park.turbine_y_m, types, u, wds)
    # one vectorised call per turbine model
    p_avail = fleet.available_power_mw(ws_eff)[0]
    p_free = fleet.available_power_mw(np.full(park.n_turbine, u))[0]
    return tuple(
        WakeAvailability(
            wind_speed_ms=u,
            wind_direction_deg=float(wd),
            wake_model=wake_model,
            turbine_names=park.turbine_names,
            effective_wind_ms=ws_eff[j],
            p_available_mw=p_avail[j],
            p_free_mw=p_free,
            p_pywake_mw=p_pywake[j],
            ct=ct[j],
        )
        for j, wd in enumerate(wds)
    )


def wake_available_mw(
    park: Park, wind_speed_ms: float, wind_direction_deg: float, **options: Any
) -> FloatArray:
    """Per-turbine available power Po [MW] with wakes: what ``--available`` would take."""
    return wake_availability(park, wind_speed_ms, wind_direction_deg, **options).p_available_mw

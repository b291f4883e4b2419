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

Wake model (:class:`WakeSettings`, docs/wake.md "Model choices"): PyWake's deficit model
(Bastankhah's Gaussian [2], Jensen's top hat [3], Niayifar's turbulence-based Gaussian [5]), its
superposition (linear, squared [6], max) and wake expansion (k, or from the turbulence). The
wind direction is uncertain: by default each turbine's Po is the mean of its Po over a Gaussian
of directions of standard deviation 5 deg about the stated one (PyWake's Horns Rev validation
constant; Gaumond et al. fitted 4.5-7.4 deg at Horns Rev 1 [7]); with it the default matches the
Horns Rev 1 rows at 270 deg within 0.067 of the measured normalised power (tests/resource/
test_wake_benchmark.py).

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
.. [5] A. Niayifar, F. Porte-Agel, "Analytical modeling of wind farms: a new approach for power
   prediction", Energies 9, 741, 2016.
.. [6] I. Katic, J. Hojstrup, N. O. Jensen, "A simple model for cluster efficiency", EWEC 1986.
.. [7] M. Gaumond et al., "Evaluation of the wind direction uncertainty and its impact on wake
   modeling at the Horns Rev offshore wind farm", Wind Energy 17, 1169-1178, 2014.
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
#: wake deficit models offered, by name: PyWake's deficit classes with the constants of the
#: paper PyWake's ``literature`` module implements for each (docs/wake.md, "Model choices")
WAKE_MODELS = {
    "bastankhah": "Bastankhah & Porte-Agel 2014 Gaussian wake, k = 0.0324555 [2]",
    "noj": "N. O. Jensen 1983 top-hat wake, k = 0.1, area overlap [3]",
    "niayifar": "Niayifar & Porte-Agel 2016 Gaussian wake, k = 0.3837 TI + 0.003678, "
    "Crespo-Hernandez added turbulence [5]",
}
DEFAULT_WAKE_MODEL = "bastankhah"
#: superposition of the deficits of several upstream turbines: our name -> PyWake's class
SUPERPOSITIONS = {"linear": "LinearSum", "squared": "SquaredSum", "max": "MaxSum"}
#: each model's superposition when none is given: squared (Katic et al. 1986 [6]) for
#: Jensen's, as PyWake's Jensen_1983; linear for Niayifar's, as its paper [5] and PyWake's
#: Niayifar_PorteAgel_2016; squared for Bastankhah's, where PyWake's literature class sums
#: linearly: a departure, because with the 5 deg direction sigma the linear sum deepens the
#: deficit all along a Horns Rev row (0.48 of the first turbine at the tenth, measured 0.63)
#: and the squared sum follows the measurements (docs/wake.md, "Horns Rev 1 against the
#: measurements")
MODEL_SUPERPOSITION = {"bastankhah": "squared", "noj": "squared", "niayifar": "linear"}
#: the fixed wake expansion k of the models that have one (their published constants)
MODEL_K = {"bastankhah": 0.0324555, "noj": 0.1}
#: k = a1 TI + a2 of the turbulence-based expansion (Niayifar & Porte-Agel 2016, [5] eq. (13);
#: PyWake's NiayifarGaussianDeficit and NOJLocalDeficit defaults)
TI_EXPANSION = (0.38, 4e-3)
#: turbulence intensity of the uniform site (ambient, at hub height); the fixed-k models do not
#: use it, the turbulence-based expansions (niayifar, --wake-expansion ti) do. The
#: Horns Rev 1 validation case of PyWake uses 0.056 at 8 m/s; 0.06 is a typical offshore value
SITE_TI = 0.06
#: standard deviation of the wind direction about the stated one (Gaussian sector average,
#: docs/wake.md): 5 deg, the constant of PyWake's Horns Rev validation (``sigma_hornsrev``
#: 'constant') and the middle of the values Gaumond et al. 2014 fitted per row at Horns Rev 1
#: (4.5 to 7.4 deg) [7]; 0 = the one direction exactly
DEFAULT_DIRECTION_SIGMA_DEG = 5.0
#: the Gaussian is sampled every DIRECTION_STEP_DEG (at most; finer for sigma < 2 deg) out to
#: +-3 sigma, as PyWake's GaussianFilter (1 deg, +-ceil(3 sigma))
DIRECTION_STEP_DEG = 1.0


def _check(name: str, value: float, lo: float, hi: float, what: str) -> float:
    if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
        raise InputError(name, "value", value, what)
    return float(value)


@dataclass(frozen=True)
class WakeSettings:
    """The wake model: deficit model, superposition, expansion, direction uncertainty, site TI.

    ``superposition`` and ``expansion`` None: the model's published choice
    (:data:`MODEL_SUPERPOSITION`, :data:`MODEL_K`); ``expansion`` a number is a fixed k [-],
    ``"ti"`` the turbulence-based k of :data:`TI_EXPANSION` (for bastankhah and noj; niayifar is
    turbulence-based by construction). Checked on construction (InputError
    naming the parameter).
    """

    model: str = DEFAULT_WAKE_MODEL
    superposition: str | None = None
    expansion: float | str | None = None
    direction_sigma_deg: float = DEFAULT_DIRECTION_SIGMA_DEG
    turbulence_intensity: float = SITE_TI

    def __post_init__(self) -> None:
        if self.model not in WAKE_MODELS:
            raise InputError("wake_model", "name", self.model, f"one of {sorted(WAKE_MODELS)}")
        if self.superposition is not None and self.superposition not in SUPERPOSITIONS:
            raise InputError(
                "wake_superposition", "name", self.superposition, f"one of {sorted(SUPERPOSITIONS)}"
            )
        e = self.expansion
        if e is not None and e != "ti":
            if self.model not in MODEL_K:
                raise InputError(
                    "wake_expansion",
                    "value",
                    e,
                    f"none for {self.model} (its expansion follows the turbulence)",
                )
            if isinstance(e, bool) or not isinstance(e, int | float) or not 0 < e <= 1:
                raise InputError("wake_expansion", "value", e, "a number k in (0, 1], or 'ti'")
        _check("direction_sigma_deg", self.direction_sigma_deg, 0.0, 30.0, "0 to 30 deg")
        _check("turbulence_intensity", self.turbulence_intensity, 0.0, 1.0, "0 to 1")

    @property
    def superposition_name(self) -> str:
        """The superposition used: the given one or the model's published one."""
        return self.superposition or MODEL_SUPERPOSITION[self.model]

    @property
    def expansion_text(self) -> str:
        """The wake expansion used, in words (for tables)."""
        e = self.expansion
        if e == "ti" or (e is None and self.model not in MODEL_K):
            return f"k = {TI_EXPANSION[0]:g} TI + {TI_EXPANSION[1]:g}"
        return f"k = {MODEL_K[self.model] if e is None else float(e):g}"

    def describe(self) -> str:
        """One line for tables: model, superposition, expansion, direction sigma, TI."""
        return (
            f"{self.model}, {self.superposition_name} sum, {self.expansion_text}, "
            f"direction sigma {self.direction_sigma_deg:g} deg, TI {self.turbulence_intensity:g}"
        )


DEFAULT_WAKE = WakeSettings()

#: the flat parameters of windcli.api (dispatch, sweep, simulate) that make a WakeSettings
WAKE_PARAMETERS = (
    "wake_model",
    "wake_superposition",
    "wake_expansion",
    "direction_sigma_deg",
    "turbulence_intensity",
)


def settings_from(
    wake_model: str | None = None,
    wake_superposition: str | None = None,
    wake_expansion: float | str | None = None,
    direction_sigma_deg: float | None = None,
    turbulence_intensity: float | None = None,
) -> WakeSettings | None:
    """The WakeSettings of the flat parameters (None: the default's value), or None when none
    is given (the default settings)."""
    if (wake_model, wake_superposition, wake_expansion, direction_sigma_deg) == (None,) * 4 and (
        turbulence_intensity is None
    ):
        return None
    d = DEFAULT_WAKE
    return WakeSettings(
        model=d.model if wake_model is None else wake_model,
        superposition=wake_superposition,
        expansion=wake_expansion,
        direction_sigma_deg=(
            d.direction_sigma_deg if direction_sigma_deg is None else direction_sigma_deg
        ),
        turbulence_intensity=(
            d.turbulence_intensity if turbulence_intensity is None else turbulence_intensity
        ),
    )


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
    settings: WakeSettings = DEFAULT_WAKE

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


def _deficit_model(w: WakeSettings) -> tuple[Any, Any]:
    """PyWake's deficit model of ``w`` and its turbulence model (None: none needed)."""
    from py_wake.deficit_models.gaussian import (
        BastankhahGaussianDeficit,
        NiayifarGaussianDeficit,
    )
    from py_wake.deficit_models.noj import NOJDeficit, NOJLocalDeficit
    from py_wake.deficit_models.utils import ct2a_madsen, ct2a_mom1d
    from py_wake.rotor_avg_models.area_overlap_model import AreaOverlapAvgModel
    from py_wake.superposition_models import SqrMaxSum
    from py_wake.turbulence_models.crespo import CrespoHernandez
    from py_wake.turbulence_models.stf import STF2017TurbulenceModel

    # the added-turbulence model of Niayifar & Porte-Agel 2016 [5] (PyWake's literature class)
    crespo = CrespoHernandez(
        ct2a=ct2a_mom1d,
        c=[0.73, 0.8325, 0.0325, -0.32],
        addedTurbulenceSuperpositionModel=SqrMaxSum(),
    )
    k = w.expansion if isinstance(w.expansion, int | float) else None
    if w.model == "noj":  # PyWake's literature.noj.Jensen_1983 (NOJLocal with --wake-expansion ti)
        if w.expansion == "ti":
            deficit = NOJLocalDeficit(ct2a=ct2a_madsen, a=list(TI_EXPANSION))
            return deficit, STF2017TurbulenceModel()  # PyWake's NOJLocal pairing
        return NOJDeficit(
            k=k or MODEL_K["noj"], ct2a=ct2a_madsen, rotorAvgModel=AreaOverlapAvgModel()
        ), None
    if w.model == "bastankhah":  # literature.gaussian_models.Bastankhah_PorteAgel_2014
        if w.expansion == "ti":
            deficit = NiayifarGaussianDeficit(
                a=list(TI_EXPANSION), ct2a=ct2a_mom1d, use_effective_ws=True, use_effective_ti=True
            )
            return deficit, crespo
        deficit = BastankhahGaussianDeficit(
            ct2a=ct2a_mom1d, k=k or MODEL_K["bastankhah"], ceps=0.2, use_effective_ws=True
        )
        return deficit, None
    # niayifar: literature.gaussian_models.Niayifar_PorteAgel_2016 without its Gaussian overlap
    # rotor average (its table needs h5py, not a dependency): the wind at the rotor centre, as
    # for the other Gaussian model here (docs/wake.md)
    deficit = NiayifarGaussianDeficit(
        a=[0.3837, 0.003678],
        ceps=0.2,
        ct2a=ct2a_mom1d,
        use_effective_ws=True,
        use_effective_ti=True,
    )
    return deficit, crespo


def wind_farm_model(wake: WakeSettings | str, turbines: Any) -> Any:
    """The PyWake wind farm model (``PropagateDownwind``) of ``wake`` (settings, or a model name
    with the other settings at their defaults) on a uniform site, for ``turbines``."""
    _pywake()
    from py_wake import superposition_models
    from py_wake.site import UniformSite
    from py_wake.wind_farm_models.engineering_models import PropagateDownwind

    w = wake if isinstance(wake, WakeSettings) else WakeSettings(model=wake)
    site = UniformSite(p_wd=[1.0], ti=w.turbulence_intensity)
    deficit, turbulence = _deficit_model(w)
    superposition = getattr(superposition_models, SUPERPOSITIONS[w.superposition_name])()
    return PropagateDownwind(
        site,
        turbines,
        wake_deficitModel=deficit,
        superpositionModel=superposition,
        turbulenceModel=turbulence,
    )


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


def direction_weights(sigma_deg: float) -> tuple[FloatArray, FloatArray]:
    """The Gaussian over direction: offsets from the stated direction [deg] and their weights
    (summing to 1), every :data:`DIRECTION_STEP_DEG` (finer below sigma = 2 deg) to +-3 sigma,
    as PyWake's ``validation_lib.GaussianFilter``; sigma 0: the one direction, weight 1."""
    if sigma_deg == 0:
        return np.zeros(1), np.ones(1)
    step = min(DIRECTION_STEP_DEG, sigma_deg / 2.0)
    n = math.ceil(3.0 * sigma_deg / step)
    offsets = step * np.arange(-n, n + 1, dtype=float)
    weights = np.exp(-0.5 * (offsets / sigma_deg) ** 2)
    return offsets, weights / weights.sum()


def _settings(wake: WakeSettings | None, wake_model: str | None) -> WakeSettings:
    w = DEFAULT_WAKE if wake is None else wake
    if wake_model is not None and wake_model != w.model:
        from dataclasses import replace

        w = replace(
            w, model=wake_model, expansion=None if wake_model not in MODEL_K else w.expansion
        )
    return w


def wake_availability(
    park: Park,
    wind_speed_ms: float,
    wind_direction_deg: float,
    *,
    wake: WakeSettings | None = None,
    wake_model: str | None = None,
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
        wake=wake,
        wake_model=wake_model,
        ct_at_cp_max=ct_at_cp_max,
        curves=curves,
    )[0]


def equivalent_wind_ms(
    fleet: Any, samples_ms: FloatArray, weights: FloatArray, p_mean_mw: FloatArray
) -> FloatArray:
    """The wind at which our power curve gives the sector-average power: per (direction,
    turbine), the speed between the smallest and largest sampled wind where Po(U) = the
    weighted mean of Po over the samples (bisection; Po does not decrease with U below cut-out,
    and wakes only lower the wind, so the mean lies between the ends). Where Po is flat over the
    samples (all stopped or all at rated), the weighted mean wind. ``samples_ms`` has shape
    (n_direction, n_offset, n_turbine). [m/s]"""
    lo, hi = samples_ms.min(axis=1), samples_ms.max(axis=1)
    lo0 = lo
    p_lo, p_hi = fleet.available_power_mw(lo)[0], fleet.available_power_mw(hi)[0]
    flat = p_hi - p_lo <= 1e-12 * np.maximum(p_hi, 1.0)
    mean_ms = np.einsum("o,dot->dt", weights, samples_ms)
    for _ in range(60):  # the interval is at most 35 m/s: 35 / 2^60 m/s at the end
        mid = (lo + hi) / 2
        below = fleet.available_power_mw(mid)[0] < p_mean_mw
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    same = samples_ms.min(axis=1) == samples_ms.max(axis=1)  # e.g. a turbine no wake reaches
    return np.asarray(np.where(same, lo0, np.where(flat, mean_ms, (lo + hi) / 2)))


def wake_availability_sweep(
    park: Park,
    wind_speed_ms: float,
    wind_directions_deg: Any,
    *,
    wake: WakeSettings | None = None,
    wake_model: str | None = None,
    ct_at_cp_max: float = CT_AT_CP_MAX,
    curves: Mapping[str, PowerThrustCurve] | None = None,
) -> tuple[WakeAvailability, ...]:
    """:func:`wake_availability` for several wind directions in one PyWake run.

    With a direction uncertainty (``wake.direction_sigma_deg`` > 0, default 5 deg) each
    direction's Po is the Gaussian-weighted mean of the Po of the directions about it (the
    turbines' power averaged over the sector, as the measurements it is compared with are;
    docs/wake.md), and the effective wind reported is the wind at which our power curve gives
    that mean (:func:`equivalent_wind_ms`); Ct and PyWake's power are the weighted means.

    Parameters
    ----------
    park : Park
        Needs ``x_m``, ``y_m`` for every turbine (docs/park-format.md).
    wind_speed_ms : float
        Free-stream wind speed at hub height. [m/s]
    wind_directions_deg : array_like
        Directions the wind comes from, clockwise from north (270 = from the west, blowing
        towards +x). [deg]
    wake : WakeSettings, optional
        Deficit model, superposition, expansion, direction sigma, site TI (default
        :data:`DEFAULT_WAKE`).
    wake_model : str, optional
        One of :data:`WAKE_MODELS`: replaces ``wake.model`` (the other settings kept).
    ct_at_cp_max : float
        The design thrust coefficient fixing the thrust curve (module docstring). [-]
    curves : mapping of model name to PowerThrustCurve, optional
        Tabulated curves the wake model uses instead of those of our models (e.g. a maker's
        thrust curve); the available power is still our power curve at the effective wind.
    """
    u = _check("wind_speed_ms", wind_speed_ms, 0.0, 100.0, "a free-stream speed in [0, 100] m/s")
    wds = np.array(
        [
            _check("wind_direction_deg", float(d), -360.0, 720.0, "degrees from north") % 360.0
            for d in np.atleast_1d(np.asarray(wind_directions_deg, dtype=float))
        ]
    )  # PyWake's wind rose is tabulated on [0, 360)
    if park.turbine_x_m is None or park.turbine_y_m is None:
        raise InputError(
            park.source, "turbine[0].x_m", None, "turbine positions x_m, y_m (for the wake model)"
        )
    w = _settings(wake, wake_model)
    fleet = park_fleet(park)
    given = {} if curves is None else curves
    tables = [
        given.get(n) or model_curve(m, ct_at_cp_max)
        for n, m in zip(fleet.model_names, fleet.models, strict=True)
    ]
    wfm = wind_farm_model(w, pywake_turbines(tables))
    offsets, weights = direction_weights(w.direction_sigma_deg)
    # every (direction, offset) flow case in one PyWake run, each distinct direction once
    cases = np.round((wds[:, None] + offsets[None, :]) % 360.0, 9) % 360.0
    unique, inverse = np.unique(cases, return_inverse=True)
    ws_u, p_u, ct_u = run_pywake(
        wfm, park.turbine_x_m, park.turbine_y_m, fleet.model_index, u, unique
    )
    shape = (*cases.shape, park.n_turbine)  # (direction, offset, turbine)
    ws_s, p_s, ct_s = (v[inverse.ravel()].reshape(shape) for v in (ws_u, p_u, ct_u))
    p_free = fleet.available_power_mw(np.full(park.n_turbine, u))[0]
    if offsets.size == 1:  # one direction each: PyWake's wind, our curve at it
        ws_eff, p_pywake, ct = ws_s[:, 0], p_s[:, 0], ct_s[:, 0]
    else:  # the sector average of Po, and the wind that gives it on our curve
        p_mean = np.einsum("o,dot->dt", weights, fleet.available_power_mw(ws_s)[0])
        ws_eff = equivalent_wind_ms(fleet, ws_s, weights, p_mean)
        p_pywake = np.einsum("o,dot->dt", weights, p_s)
        ct = np.einsum("o,dot->dt", weights, ct_s)
    # one vectorised call per turbine model
    p_avail = fleet.available_power_mw(ws_eff)[0]
    return tuple(
        WakeAvailability(
            wind_speed_ms=u,
            wind_direction_deg=float(wd),
            wake_model=w.model,
            turbine_names=park.turbine_names,
            effective_wind_ms=ws_eff[j],
            p_available_mw=p_avail[j],
            p_free_mw=p_free,
            p_pywake_mw=p_pywake[j],
            ct=ct[j],
            settings=w,
        )
        for j, wd in enumerate(wds)
    )


def wake_available_mw(
    park: Park, wind_speed_ms: float, wind_direction_deg: float, **options: Any
) -> FloatArray:
    """Per-turbine available power Po [MW] with wakes: what ``--available`` would take."""
    return wake_availability(park, wind_speed_ms, wind_direction_deg, **options).p_available_mw

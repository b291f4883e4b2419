"""Turbine models as data: the machine, rotor, drive-train and control data of one turbine type.

A model lives in ``data/turbines/NAME.toml`` (shipped as ``windcli.data`` resources) and is
referenced by name from a park's ``[[turbine]] model``. The file format is in docs/turbine.md.
Units are in the field names; conversion to per unit happens in the aerodynamic functions. The
model's data class, :class:`~windcli.turbine.parameters.TurbineModel`, lives below this loader
(the loader calibrates the rotor radius with the aerodynamics and the rotor loss, which read it).

References
----------
.. [1] R. G. de Almeida, E. D. Castronuovo, J. A. Pecas Lopes, "Optimum Generation Control in
   Wind Parks When Carrying Out System Operator Requests", IEEE Trans. Power Systems, Appendix.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

from windcli.core import shipped
from windcli.core.errors import InputError
from windcli.core.validate import checked_number
from windcli.turbine.aero import aerodynamic_power_pu, cp_max, optimum_speed_pu
from windcli.turbine.losses import rotor_loss_of_output_pu, rotor_loss_pu
from windcli.turbine.parameters import TurbineModel

DEFAULT_MODEL = "paper-660kW"
TURBINE_DIR = "turbines"


def model_names() -> list[str]:
    root = shipped.files("windcli.data").joinpath(TURBINE_DIR)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_turbine_model(name_or_path: str = DEFAULT_MODEL) -> TurbineModel:
    """A turbine model by name (``data/turbines/NAME.toml``) or by the path of a model file."""
    return _load_cached(name_or_path)


@cache
def _load_cached(name_or_path: str) -> TurbineModel:
    from windcli.core.io import read_input_text
    from windcli.core.validate import parse_toml

    path = Path(name_or_path)
    if path.suffix == ".toml" and os.path.lexists(path):
        text, source = read_input_text(path, "turbine model file (TOML)"), str(path)
    elif name_or_path in model_names():
        res = shipped.files("windcli.data").joinpath(TURBINE_DIR, f"{name_or_path}.toml")
        text, source = res.read_text(encoding="utf-8"), f"data/turbines/{name_or_path}.toml"
    else:
        raise InputError(
            "turbine model",
            "name",
            name_or_path,
            f"one of {model_names()} or the path of a turbine model file (.toml)",
        )
    return model_from_dict(parse_toml(text, source), source)


#: the keys each table of a turbine model file may hold (any other is an error naming the nearest)
MODEL_KEYS: dict[str, frozenset[str]] = {
    "": frozenset(
        {
            "turbine",
            "generator",
            "rotor",
            "calibration",
            "control",
            "rotor_transformer",
            "capability",
            "converter",
        }
    ),
    "turbine": frozenset({"name", "notes"}),
    "generator": frozenset(
        {
            "rated_power_kw",
            "rated_voltage_v",
            "rs_pu",
            "xs_pu",
            "rr_pu",
            "xr_pu",
            "xm_pu",
            "synchronous_speed_rpm",
            "poles",
            "rated_slip_pct",
            "dc_voltage_v",
            "dc_capacitor_uf",
        }
    ),
    "rotor": frozenset(
        {
            "blades",
            "diameter_m",
            "radius_m",
            "cut_in_ms",
            "cut_out_ms",
            "air_density_kgm3",
            "inertia_h_s",
            "gearbox_ratio",
            "hub_height_m",
        }
    ),
    "calibration": frozenset({"wind_ms", "p_mw"}),
    "control": frozenset(
        {
            "speed_min_pu",
            "speed_max_pu",
            "deload_pct",
            "deload_step_pct",
            "deload_max_pct",
            "pitch_max_deg",
        }
    ),
    "rotor_transformer": frozenset({"s_kva", "x_pct", "v_low_v", "v_high_v"}),
    #: the DFIG's reactive capability (windcli/turbine/capability.py, which checks the values)
    "capability": frozenset(
        {
            "stator_current_max_pu",
            "rotor_current_max_pu",
            "rotor_voltage_max_v",
            "rotor_stator_turns_ratio",
            "gsc_rating_kva",
        }
    ),
    #: the converter kind and its reactive capability at standstill (docs/turbine.md,
    #: "Reactive power at standstill")
    "converter": frozenset({"kind", "rating_kva", "q_at_standstill"}),
}

#: the converter kinds of ``[converter] kind``
CONVERTER_KINDS = ("dfig", "full")

#: upper bounds of model numbers: beyond any real turbine, and far from overflow in (10)-(25)
MODEL_BOUNDS: dict[str, float] = {
    "rated_power_kw": 1e6,
    "rated_voltage_v": 1e6,
    "synchronous_speed_rpm": 1e5,
    "poles": 1000,
    "blades": 100,
    "diameter_m": 2e3,
    "radius_m": 1e3,
    "cut_in_ms": 100.0,
    "cut_out_ms": 100.0,
    "air_density_kgm3": 10.0,
    "inertia_h_s": 1e3,
    "gearbox_ratio": 1e4,
    "hub_height_m": 2e3,
    "speed_min_pu": 10.0,
    "speed_max_pu": 10.0,
    "wind_ms": 100.0,
    "p_mw": 1e3,
    "pitch_max_deg": 90.0,
}


#: the keys of a power-curve model file (docs/turbine.md "Power-curve turbines")
CURVE_KEYS: dict[str, frozenset[str]] = {
    "": frozenset({"turbine", "generator", "rotor", "control", "power_curve"}),
    "turbine": frozenset({"name", "notes"}),
    "generator": frozenset({"rated_power_kw"}),
    "rotor": frozenset({"diameter_m", "hub_height_m", "cut_in_ms", "cut_out_ms"}),
    "control": frozenset({"deload_pct", "deload_step_pct", "deload_max_pct"}),
    "power_curve": frozenset({"wind_speeds_ms", "power_kw", "ct_wind_speeds_ms", "ct"}),
}


def _curve(source: str, table: Mapping[str, Any], speeds: str, values: str) -> tuple[Any, Any]:
    """Two lists of one length of finite numbers, the first increasing: one curve."""
    import numpy as np

    out = []
    for key in (speeds, values):
        raw = table.get(key)
        try:
            arr = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            arr = np.zeros(0)
        if arr.ndim != 1 or arr.size < 2 or not np.all(np.isfinite(arr)):
            raise InputError(source, f"power_curve.{key}", raw, "a list of at least 2 numbers")
        out.append(arr)
    u, v = out
    if u.size != v.size:
        raise InputError(source, f"power_curve.{values}", v.size, f"{u.size} values, one a speed")
    if np.any(np.diff(u) <= 0) or u[0] < 0:
        raise InputError(source, f"power_curve.{speeds}", u.tolist()[:5], "increasing speeds >= 0")
    if np.any(v < 0):
        raise InputError(source, f"power_curve.{values}", float(v.min()), "values >= 0")
    return u, v


def curve_model_from_dict(doc: Mapping[str, Any], source: str = "<turbine>") -> TurbineModel:
    """A power-curve model (windcli/turbine/power_curve.py): Po and Ct from the curve; no Cp,
    generator or speed-window data (NaN, 0 for the counts)."""
    from windcli.core.validate import check_known_keys
    from windcli.turbine.parameters import PowerCurve

    check_known_keys(source, doc, CURVE_KEYS[""], "")
    for section, value in doc.items():
        if not isinstance(value, dict):
            raise InputError(source, f"[{section}]", value, "a table")
        check_known_keys(source, value, CURVE_KEYS[section], section)
    r = _Fields(doc, source)
    rated_kw = r.num("generator", "rated_power_kw", positive=True)
    cut_in = r.num("rotor", "cut_in_ms", positive=True)
    cut_out = r.num("rotor", "cut_out_ms", positive=True)
    if cut_out <= cut_in:
        raise InputError(source, "rotor.cut_out_ms", cut_out, f"more than cut_in_ms = {cut_in}")
    u, p_kw = _curve(source, doc["power_curve"], "wind_speeds_ms", "power_kw")
    # 1e-4: published curves overshoot their rating by round-off (the IEA 10 MW's windIO curve
    # reaches 10000.04 kW); Po is capped at the rated power (windcli/turbine/power_curve.py)
    if p_kw.max() > rated_kw * (1 + 1e-4):
        raise InputError(
            source, "power_curve.power_kw", float(p_kw.max()), f"at most {rated_kw:g} kW (rated)"
        )
    uc, ct = _curve(source, doc["power_curve"], "ct_wind_speeds_ms", "ct")
    if ct.max() > 3.0:  # beyond any rotor's thrust (momentum theory: 1 at a = 1/2; 2-3 stalled)
        raise InputError(source, "power_curve.ct", float(ct.max()), "thrust coefficients <= 3")
    deload = r.num("control", "deload_pct", default=20.0, nonnegative=True)
    deload_max = r.num("control", "deload_max_pct", default=80.0, positive=True)
    for key, v in (("deload_pct", deload), ("deload_max_pct", deload_max)):
        if v >= 100.0:
            raise InputError(source, f"control.{key}", v, "a percentage in [0, 100)")
    diameter = r.num("rotor", "diameter_m", positive=True)
    nan = math.nan
    return TurbineModel(
        name=r.string("turbine", "name"),
        source=source,
        notes=r.text("turbine", "notes"),
        rated_power_kw=rated_kw,
        rated_voltage_v=nan,
        rs_pu=nan,
        xs_pu=nan,
        rr_pu=nan,
        xr_pu=nan,
        xm_pu=nan,
        synchronous_speed_rpm=nan,
        poles=0,
        rated_slip_pct=nan,
        dc_voltage_v=nan,
        dc_capacitor_uf=nan,
        blades=0,
        diameter_printed_m=diameter,
        rotor_radius_m=diameter / 2,
        cut_in_ms=cut_in,
        cut_out_ms=cut_out,
        run_from_ms=cut_in,
        air_density_kgm3=nan,
        inertia_h_s=nan,
        gearbox_ratio=nan,
        speed_min_pu=nan,
        speed_max_pu=nan,
        deload_pct=deload,
        deload_step_pct=r.num("control", "deload_step_pct", default=5.0, positive=True),
        deload_max_pct=deload_max,
        pitch_max_deg=nan,
        calibration=f"power curve of {source} (no Cp aerodynamics)",
        hub_height_m=r.num("rotor", "hub_height_m", default=math.nan, positive=True),
        power_curve=PowerCurve(
            tuple(u.tolist()), tuple(p_kw.tolist()), tuple(uc.tolist()), tuple(ct.tolist())
        ),
    )


def model_from_dict(doc: Mapping[str, Any], source: str = "<turbine>") -> TurbineModel:
    """Build and validate a :class:`TurbineModel` from a parsed model document: the paper's Cp
    model, or with a ``[power_curve]`` table a power-curve model (:func:`curve_model_from_dict`)."""
    from windcli.core.validate import check_known_keys

    if "power_curve" in doc:  # Po from the curve (windcli.turbine.operating.available_power_mw)
        return curve_model_from_dict(doc, source)
    check_known_keys(source, doc, MODEL_KEYS[""], "")
    for section, value in doc.items():
        if not isinstance(value, dict):
            raise InputError(source, f"[{section}]", value, "a table")
        check_known_keys(source, value, MODEL_KEYS[section], section)
    r = _Fields(doc, source)
    cut_in = r.num("rotor", "cut_in_ms", positive=True)
    cut_out = r.num("rotor", "cut_out_ms", positive=True)
    if cut_out <= cut_in:
        raise InputError(source, "rotor.cut_out_ms", cut_out, f"more than cut_in_ms = {cut_in}")
    rho = r.num("rotor", "air_density_kgm3", positive=True)
    rated_kw = r.num("generator", "rated_power_kw", positive=True)
    deload = r.num("control", "deload_pct", default=20.0, nonnegative=True)
    deload_max = r.num("control", "deload_max_pct", default=80.0, positive=True)
    for key, v in (("deload_pct", deload), ("deload_max_pct", deload_max)):
        if v >= 100.0:
            raise InputError(source, f"control.{key}", v, "a percentage in [0, 100)")
    if deload_max < deload:
        raise InputError(source, "control.deload_max_pct", deload_max, f"at least {deload}")
    diameter = r.num("rotor", "diameter_m", positive=True)
    rotor = doc.get("rotor", {})
    calibrate: tuple[float, float, float] | None = None
    if "radius_m" in rotor:
        radius = r.num("rotor", "radius_m", positive=True)
        calibration = f"rotor radius as given in {source}"
    elif "calibration" in doc:
        wind = r.num("calibration", "wind_ms", positive=True)
        p_mw = r.num("calibration", "p_mw", positive=True)
        radius = calibrated_radius_m(p_mw, wind, rho, cp_max())
        calibration = (
            f"rotor radius calibrated so that Po({wind:g} m/s) = {p_mw:g} MW at Cp max, "
            f"after the rotor loss (the printed {diameter:g} m diameter is not used)"
        )
        calibrate = (p_mw, wind, rho)
    else:
        radius = diameter / 2
        calibration = f"rotor radius = printed diameter / 2 = {radius:g} m"
    poles = r.num("generator", "poles", positive=True)
    if poles != int(poles) or int(poles) % 2:
        raise InputError(source, "generator.poles", poles, "an even whole number")
    speed_max = r.num("control", "speed_max_pu", positive=True)
    # the speed window [speed_min, speed_max] (a departure: the paper has only the upper limit,
    # sec. II-D; docs/turbine.md, "Speed window")
    speed_min = r.num("control", "speed_min_pu", positive=True)
    if speed_min >= speed_max:
        raise InputError(
            source, "control.speed_min_pu", speed_min, f"less than speed_max_pu = {speed_max:g}"
        )
    model = TurbineModel(
        name=r.string("turbine", "name"),
        source=source,
        notes=r.text("turbine", "notes"),
        rated_power_kw=rated_kw,
        rated_voltage_v=r.num("generator", "rated_voltage_v", positive=True),
        rs_pu=r.num("generator", "rs_pu", nonnegative=True),
        xs_pu=r.num("generator", "xs_pu", nonnegative=True),
        rr_pu=r.num("generator", "rr_pu", nonnegative=True),
        xr_pu=r.num("generator", "xr_pu", nonnegative=True),
        xm_pu=r.num("generator", "xm_pu", positive=True),
        synchronous_speed_rpm=r.num("generator", "synchronous_speed_rpm", positive=True),
        poles=int(poles),
        rated_slip_pct=r.num("generator", "rated_slip_pct", default=0.0),
        dc_voltage_v=r.num("generator", "dc_voltage_v", default=math.nan),
        dc_capacitor_uf=r.num("generator", "dc_capacitor_uf", default=math.nan),
        blades=_whole(source, "rotor.blades", r.num("rotor", "blades", positive=True)),
        diameter_printed_m=diameter,
        rotor_radius_m=radius,
        cut_in_ms=cut_in,
        cut_out_ms=cut_out,
        run_from_ms=cut_in,  # the speed window's start, set below (_run_from_ms)
        air_density_kgm3=rho,
        inertia_h_s=r.num("rotor", "inertia_h_s", positive=True),
        gearbox_ratio=r.num("rotor", "gearbox_ratio", positive=True),
        speed_min_pu=speed_min,
        speed_max_pu=speed_max,
        deload_pct=deload,
        deload_step_pct=r.num("control", "deload_step_pct", default=5.0, positive=True),
        deload_max_pct=deload_max,
        pitch_max_deg=r.num("control", "pitch_max_deg", default=45.0, positive=True),
        calibration=calibration,
        hub_height_m=r.num("rotor", "hub_height_m", default=math.nan, positive=True),
    )
    model = dataclasses.replace(model, **_converter(doc, r, source, rated_kw))
    model = model if calibrate is None else _calibrated_on_output(model, *calibrate)
    _check_calibration_wind(model, None if calibrate is None else calibrate[1])
    return dataclasses.replace(model, run_from_ms=_run_from_ms(model))


def _converter(doc: Mapping[str, Any], r: _Fields, source: str, rated_kw: float) -> dict[str, Any]:
    """The ``[converter]`` table: kind ("dfig" default, or "full"), the grid-side converter's
    rating [kVA] (full: default the rated power; DFIG: default ``[capability] gsc_rating_kva``)
    and whether it runs as a STATCOM at standstill (default false: no Q when stopped)."""
    conv = doc.get("converter", {})
    kind = conv.get("kind", "dfig")
    if kind not in CONVERTER_KINDS:
        raise InputError(source, "converter.kind", kind, f"one of {list(CONVERTER_KINDS)}")
    if kind == "full":
        default = rated_kw
    else:
        default = r.num("capability", "gsc_rating_kva", default=math.nan, positive=True)
    rating = r.num("converter", "rating_kva", default=default, positive=True)
    statcom = conv.get("q_at_standstill", False)
    if not isinstance(statcom, bool):
        raise InputError(source, "converter.q_at_standstill", statcom, "true or false")
    if statcom and not math.isfinite(rating):
        raise InputError(
            source,
            "converter.rating_kva",
            None,
            "the grid-side converter's rating [kVA] (or [capability] gsc_rating_kva) with "
            "q_at_standstill = true",
        )
    return {"converter_kind": kind, "converter_rating_kva": rating, "q_at_standstill": statcom}


def _output_at_window_pu(model: TurbineModel, wind_ms: float) -> float:
    """Po at ``wind_ms`` with the rotor at its speed in the window and beta = 0: Eq. (10) less
    the rotor loss (windcli.turbine.operating.optimum_point below rated wind). [pu]"""
    w_opt = float(optimum_speed_pu(model, wind_ms))  # Eq. (13), (16)
    omega = min(max(w_opt, model.speed_min_pu), model.speed_max_pu)  # the window (a departure)
    p_mec = float(aerodynamic_power_pu(model, omega, 0.0, wind_ms))  # Eq. (10) at beta = 0
    return p_mec - float(rotor_loss_pu(model, max(p_mec, 0.0), omega))


def _run_from_ms(model: TurbineModel) -> float:
    """The lowest wind at which the turbine runs (a departure, docs/turbine.md "Speed window"):
    cut-in, or, where the rotor held at speed_min there takes no more than its rotor copper loss
    (lambda far above lambda_opt: Cp(lambda, 0) small or negative), the wind above it at which
    it first gives power. Po rises with the wind on the speed-min segment (lambda falls towards
    lambda_opt), so bisection finds it; 60 halvings of the segment leave 1e-17 m/s."""
    lo = model.cut_in_ms
    if _output_at_window_pu(model, lo) > 0.0:
        return lo
    hi = max(lo, model.speed_min_pu / float(optimum_speed_pu(model, 1.0)))  # lambda_opt's wind
    if not _output_at_window_pu(model, hi) > 0.0 or hi > model.cut_out_ms:
        raise InputError(
            model.source,
            "control.speed_min_pu",
            model.speed_min_pu,
            f"a minimum speed at which the rotor gives power at some wind from cut-in "
            f"{lo:g} m/s (at {hi:.4g} m/s, on lambda_opt, it gives "
            f"{_output_at_window_pu(model, hi) * model.rated_power_kw:.3g} kW after its loss)",
        )
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _output_at_window_pu(model, mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return hi


def _check_calibration_wind(model: TurbineModel, calibration_wind_ms: float | None) -> None:
    """The calibration wind must lie on the optimum-lambda segment (the radius is calibrated at
    Cp max): one :class:`InputError` naming the field."""
    if calibration_wind_ms is not None:
        w_cal = float(optimum_speed_pu(model, calibration_wind_ms))
        if not model.speed_min_pu <= w_cal <= model.speed_max_pu:
            raise InputError(
                model.source,
                "calibration.wind_ms",
                calibration_wind_ms,
                f"a wind whose optimum speed ({w_cal:.4g} pu) lies in the speed window "
                f"{model.speed_min_pu:g}..{model.speed_max_pu:g} pu (the radius is calibrated "
                "at Cp max)",
            )


def _calibrated_on_output(
    model: TurbineModel, p_mw: float, wind_ms: float, rho_kgm3: float
) -> TurbineModel:
    """``model`` with the rotor radius at which the optimum power (10) at Cp max, less the rotor
    copper loss it costs (:mod:`windcli.turbine.losses`), is ``p_mw`` at ``wind_ms``.

    Po is the electrical output the dispatch may ask for (departure: docs/turbine.md, "Rotor
    loss"): the rotor must take P + R_r |i_r|^2. The loss depends on the optimum speed and so on
    the radius; the fixed point contracts by ~0.005 per pass (the loss's share of the power),
    so 6 passes leave the radius exact to round-off.
    """
    m = model
    for _ in range(6):
        # Eq. (16) in the speed window (windcli.turbine.operating.operating_speed_pu; the
        # calibration wind is on the optimum-lambda segment, checked in _check_calibration_wind)
        omega0 = min(max(float(optimum_speed_pu(m, wind_ms)), m.speed_min_pu), m.speed_max_pu)
        loss_mw = float(rotor_loss_of_output_pu(m, p_mw / m.rated_power_mw, omega0))
        loss_mw *= m.rated_power_mw
        radius = calibrated_radius_m(p_mw + loss_mw, wind_ms, rho_kgm3, cp_max())
        m = dataclasses.replace(m, rotor_radius_m=radius)
    return m


def calibrated_radius_m(p_mw: float, wind_ms: float, rho_kgm3: float, cp: float) -> float:
    """Rotor radius R with 0.5 rho pi R^2 cp U^3 = P, eq. (10) solved for R. [m]"""
    return math.sqrt(p_mw * 1e6 / (0.5 * rho_kgm3 * math.pi * cp * wind_ms**3))  # Eq. (10)


class _Fields:
    """``section.key`` access that raises :class:`InputError` with the field's full name."""

    def __init__(self, doc: Mapping[str, Any], source: str) -> None:
        self.doc = doc
        self.source = source

    def _section(self, section: str) -> Mapping[str, Any]:
        value = self.doc.get(section)
        if not isinstance(value, dict):
            raise InputError(self.source, f"[{section}]", value, "a table")
        return value

    def string(self, section: str, key: str) -> str:
        value = self._section(section).get(key)
        if not isinstance(value, str) or not value:
            raise InputError(self.source, f"{section}.{key}", value, "a non-empty string")
        return value

    def num(
        self,
        section: str,
        key: str,
        default: float | None = None,
        positive: bool = False,
        nonnegative: bool = False,
    ) -> float:
        table = self.doc.get(section, {}) if default is not None else self._section(section)
        name = f"{section}.{key}"
        if not isinstance(table, dict) or key not in table:
            if default is not None:
                return default
            raise InputError(self.source, name, None, "a number (missing)")
        value = checked_number(
            self.source, name, table[key], positive=positive, nonnegative=nonnegative
        )
        bound = MODEL_BOUNDS.get(key, 1e6)  # every number: at most 1e6 unless bounded above
        if abs(value) > bound:
            raise InputError(self.source, name, value, f"a number of at most {bound:g}")
        return value

    def text(self, section: str, key: str) -> str:
        value = self.doc.get(section, {}).get(key, "")
        if not isinstance(value, str):
            raise InputError(self.source, f"{section}.{key}", value, "a string")
        return value


def _whole(source: str, name: str, value: float) -> int:
    if value != int(value):
        raise InputError(source, name, value, "a whole number")
    return int(value)

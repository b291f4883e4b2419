"""Power-curve turbine models (windcli/turbine/power_curve.py, model.py's curve kind) and the
shipped data/turbines/iea-10mw-curve.toml, written from the ROWP's IEA37_10MW_turbine.yaml."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from windcli.core import shipped
from windcli.core.errors import InputError
from windcli.core.validate import parse_toml
from windcli.turbine import power_curve
from windcli.turbine.model import curve_model_from_dict, load_turbine_model
from windcli.turbine.parameters import TurbineModel

ROWP = Path(__file__).parent.parent / "data" / "windio" / "rowp"
SHIPPED = "iea-10mw-curve.toml"


def _text() -> str:
    root = shipped.files("windcli.data").joinpath("turbines", SHIPPED)
    return root.read_text(encoding="utf-8")


def _model(text: str | None = None) -> TurbineModel:
    return curve_model_from_dict(parse_toml(text or _text(), SHIPPED), SHIPPED)


def test_the_shipped_curve_model_is_what_the_writer_makes_of_the_rowp_turbine() -> None:
    pytest.importorskip("yaml")
    from windcli.network.windio import turbine_curve_toml

    assert turbine_curve_toml(ROWP / "IEA37_10MW_turbine.yaml", "iea-10mw-curve") == _text()


def test_po_is_the_curve_zero_outside_cut_in_cut_out_and_capped_at_rated() -> None:
    pytest.importorskip("yaml")
    from windcli.network.windio import _turbine, read_yaml

    src = ROWP / "IEA37_10MW_turbine.yaml"
    t = _turbine(str(src), read_yaml(src))
    m = _model()
    assert m.rated_power_mw == 10.0 and m.hub_height_m == 119.0 and m.power_curve is not None
    # at the file's own wind speeds: the file's powers (capped at the 10 MW rating: the file
    # reaches 10000.04 kW)
    po, stopped = power_curve.available_power_mw(m, t.power_wind_speeds_ms)
    np.testing.assert_allclose(po, np.minimum(t.power_mw, 10.0), rtol=1e-15)
    assert not stopped.any()
    # between two points: the straight line (linear interpolation)
    u0, u1 = t.power_wind_speeds_ms[10:12]
    p0, p1 = t.power_mw[10:12]
    mid, _ = power_curve.available_power_mw(m, 0.5 * (u0 + u1))
    assert mid == pytest.approx(0.5 * (p0 + p1), rel=1e-12)  # 1e-12: float interpolation
    # stopped below cut-in and above cut-out; Ct 0 there, the file's Ct inside
    po, stopped = power_curve.available_power_mw(m, [3.99, 25.01, 40.0])
    assert po.tolist() == [0.0, 0.0, 0.0] and stopped.all()
    ct = power_curve.thrust_coefficient(m, [3.0, *t.ct_wind_speeds_ms[:3], 26.0])
    np.testing.assert_allclose(ct, [0.0, *t.ct[:3], 0.0], rtol=1e-15)


def test_the_wake_model_takes_a_curve_models_ct() -> None:
    from windcli.resource.wake import thrust_coefficient

    m = _model()
    u = np.array([5.0, 9.0, 13.0])
    np.testing.assert_array_equal(thrust_coefficient(m, u), power_curve.thrust_coefficient(m, u))


def test_deload_gives_pmin_as_for_the_cp_model() -> None:
    m = _model(_text().replace("deload_pct = 20.0", "deload_pct = 35.0"))
    assert m.deload_pct == 35.0  # Pmin = (1 - 0.35) Po: availability.for_park, eqs. (18)-(19)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("rated_power_kw = 10000.0", "rated_power_kw = 9000.0", "power_curve.power_kw"),
        ("cut_out_ms = 25.0", "cut_out_ms = 3.0", "rotor.cut_out_ms"),
        ("wind_speeds_ms = [\n    4.0,", "wind_speeds_ms = [\n    4.6,", "wind_speeds_ms"),
        ("[rotor]", "[rotor]\nradius_m = 3", "rotor.radius_m"),
        ("ct = [\n", "ct = [\n    9.0,\n", "power_curve.ct"),
    ],
)
def test_a_bad_curve_model_is_refused_naming_the_field(old: str, new: str, field: str) -> None:
    text = _text()
    assert old in text
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        _model(text.replace(old, new, 1))


def test_commands_needing_the_aerodynamics_are_refused_in_one_line() -> None:
    with pytest.raises(InputError, match="Cp-model turbine") as info:
        power_curve.require_cp_model(_model(), "the dynamic simulation")
    assert "\n" not in str(info.value)
    power_curve.require_cp_model(load_turbine_model("iea-10mw"), "the dynamic simulation")


def test_the_availability_is_the_curve() -> None:
    """Po of a power-curve model is its curve (windcli.turbine.operating.available_power_mw):
    the ROWP's IEA 10 MW at 8.09 m/s, 0 outside cut-in..cut-out, capped at 10 MW."""
    from windcli.turbine.operating import available_power_mw

    model = load_turbine_model("iea-10mw-curve")
    po, stopped = available_power_mw(model, np.array([3.0, 8.090907197, 15.0, 26.0]))
    # 1e-6 MW: the curve's point at 8.0909 m/s is 4239.645746 kW, written to 6 decimals
    np.testing.assert_allclose(po, [0.0, 4.239645746, 10.0, 0.0], atol=1e-6)
    assert stopped.tolist() == [True, False, False, True]

"""Grid-code templates (data/grid_codes) and pass/fail on hand-made charts."""

from __future__ import annotations

import math

import pytest

from windcli.capability.chart import CapabilityChart, ChartPoint
from windcli.capability.gridcode import (
    EDGE_TOL_MVAR,
    check_chart,
    grid_code_names,
    load_grid_code,
)
from windcli.core.errors import InputError


def test_templates_are_shipped() -> None:
    assert {"vde-4120-v1", "vde-4120-v2", "vde-4120-v3", "vde-4110", "entsoe-rfg-ppm"} <= set(
        grid_code_names()
    )
    for name in grid_code_names():
        code = load_grid_code(name)
        assert code.source and code.edition and code.clause and code.unchecked


@pytest.mark.parametrize(
    ("name", "cos_over", "cos_under"),
    [("vde-4120-v1", 0.90, 0.975), ("vde-4120-v2", 0.925, 0.95), ("vde-4120-v3", 0.95, 0.925)],
)
def test_vde_4120_full_power_figures(name: str, cos_over: float, cos_under: float) -> None:
    # the issue's +0.484/-0.228, +0.411/-0.329, +0.329/-0.411 are tan(acos(cos phi)); the
    # files carry pandapower's six digits: 1e-6
    lo, hi = load_grid_code(name).required([1.0, 0.2], 1.0)
    assert hi[0] == pytest.approx(math.tan(math.acos(cos_over)), abs=1e-6)
    assert lo[0] == pytest.approx(-math.tan(math.acos(cos_under)), abs=1e-6)
    assert hi[1] == hi[0] and lo[1] == lo[0]  # full range from 0.2 Pb,inst


def test_vde_4120_taper_and_step() -> None:
    code = load_grid_code("vde-4120-v1")
    lo, hi = code.required([0.0, 0.049, 0.05, 0.125], 1.0)
    assert list(lo[:3]) == [-0.05, -0.05, -0.1] and list(hi[:3]) == [0.0, 0.0, 0.1]
    # halfway between 0.05 and 0.2: halfway between +-0.1 and the full range
    assert hi[3] == pytest.approx(0.5 * (0.1 + 0.484322))
    assert lo[3] == pytest.approx(0.5 * (-0.1 - 0.227902))


def test_vde_4120_voltage_dependence() -> None:
    code = load_grid_code("vde-4120-v2")
    lo, hi = code.required([1.0] * 4, [96 / 110, 99.5 / 110, 1.0, 127 / 110])
    assert lo[0] == pytest.approx(0.410775) and hi[0] == pytest.approx(0.410775)  # 96 kV
    assert lo[1] == pytest.approx(0.5 * (0.410775 - 0.328684))  # halfway up the ramp
    assert (lo[2], hi[2]) == pytest.approx((-0.328684, 0.410775))
    assert lo[3] == pytest.approx(-0.328684) and hi[3] == pytest.approx(-0.328684)


def test_vde_4110() -> None:
    lo, hi = load_grid_code("vde-4110").required([1.0, 0.05, 1.0], [1.0, 1.0, 0.9])
    assert (lo[0], hi[0]) == (-0.33, 0.33)
    assert (lo[1], hi[1]) == (-0.05, 0.02)
    assert (lo[2], hi[2]) == (0.0, 0.33)  # at 0.9 pu only overexcited is required


def _chart(points: list[tuple[float, float, float | None, float | None]]) -> CapabilityChart:
    """A hand-made chart of a 10 MW (installed) park: (v, p, q_min, q_max)."""
    pts = tuple(
        ChartPoint(v, p, lo, hi, None, None, reason=None if lo is not None else "not delivered")
        for v, p, lo, hi in points
    )
    return CapabilityChart(
        park_name="hand",
        q_capability="box",
        availability_source="hand",
        wind_ms=None,
        available_mw=(),
        installed_mw=10.0,
        v_grid_pu=(1.0,),
        ranges=(),
        points=pts,
    )


def test_edge_of_the_envelope_passes_and_just_inside_fails() -> None:
    code = load_grid_code("vde-4120-v1")
    q_lo, q_hi = -2.27902, 4.84322  # exactly the requirement at P >= 0.2 Pb,inst = 2 MW
    chart = _chart(
        [
            (1.0, 5.0, q_lo, q_hi),  # on the edge: margin 0
            (1.0, 6.0, q_lo - 0.1, q_hi + 0.2),  # 0.1 MVAr to spare
            (1.0, 7.0, q_lo, q_hi - 1e-3),  # 1 kvar short overexcited
            (1.0, 8.0, q_lo + 2e-3, q_hi),  # 2 kvar short underexcited
        ]
    )
    res = check_chart(code, chart)
    m = [p.margin_mvar for p in res.points]
    assert m[0] == pytest.approx(0.0, abs=1e-12) and res.points[0].passed
    assert m[1] == pytest.approx(0.1) and res.points[1].passed
    assert m[2] == pytest.approx(-1e-3) and not res.points[2].passed
    assert "overexcited" in res.points[2].reason
    assert m[3] == pytest.approx(-2e-3) and "underexcited" in res.points[3].reason
    assert not res.passed
    assert res.first_failure is res.points[2]
    assert res.worst_margin_mvar == pytest.approx(-2e-3)


def test_edge_tolerance_is_round_off_only() -> None:
    code = load_grid_code("vde-4110")
    res = check_chart(code, _chart([(1.0, 5.0, -3.3 + 0.5 * EDGE_TOL_MVAR, 3.3)]))
    assert res.passed
    res = check_chart(code, _chart([(1.0, 5.0, -3.3 + 2 * EDGE_TOL_MVAR, 3.3)]))
    assert not res.passed


def test_undelivered_point_fails() -> None:
    res = check_chart(load_grid_code("vde-4110"), _chart([(1.0, 5.0, None, None)]))
    assert not res.passed and res.points[0].margin_mvar is None


def test_rfg_envelope_parameters() -> None:
    code = load_grid_code("entsoe-rfg-ppm:q_min=-0.25,q_max=0.5,v_min=0.92,v_max=1.1,p_min=0.1")
    lo, hi = code.required([0.05, 0.5, 0.5], [1.0, 1.0, 1.12])
    assert (lo[0], hi[0]) == (0.0, 0.0)  # below p_min nothing is required
    assert (lo[1], hi[1]) == (-0.25, 0.5)
    assert math.isnan(lo[2])  # outside the voltage span
    res = check_chart(code, _chart([(1.12, 5.0, 0.0, 0.0), (1.0, 5.0, -2.5, 5.0)]))
    assert res.passed
    assert res.points[0].required_q_min_mvar is None


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("no-such-code", "one of"),
        ("entsoe-rfg-ppm:q_min=-0.4,q_max=0.5", "Table 9"),  # range 0.9 > 0.75 (CE)
        ("entsoe-rfg-ppm:q_min=-0.6,q_max=0.1", "outer envelope"),
        ("entsoe-rfg-ppm:v_min=0.85,v_max=1.1", "Table 9"),  # span 0.25 > 0.225
        ("entsoe-rfg-ppm:area=mars", "one of"),
        ("entsoe-rfg-ppm:colour=red", "one of"),
        ("entsoe-rfg-ppm:q_min=x", "a number"),
        ("vde-4110:q_min=0", "takes none"),
    ],
)
def test_bad_grid_codes(spec: str, match: str) -> None:
    with pytest.raises(InputError, match=match):
        load_grid_code(spec)


def test_nordic_allows_a_wider_range() -> None:
    code = load_grid_code("entsoe-rfg-ppm:area=nordic,q_min=-0.4,q_max=0.5,v_min=0.95,v_max=1.05")
    assert code.required([1.0], 1.0)[1][0] == 0.5


def test_chart_ends_are_not_checked_and_inside_points_are() -> None:
    """At the least and largest P the chart is one Q: a required range would always fail there."""
    from windcli.capability.chart import capability_chart
    from windcli.capability.gridcode import check_chart, load_grid_code
    from windcli.dispatch import resolve_availability
    from windcli.network.park import load_park

    park = load_park(None)
    chart = capability_chart(park, resolve_availability(park), v_grid_pu=(1.0,), n_points=5)
    check = check_chart(load_grid_code("vde-4110"), chart)
    ends = [pc for pc in check.points if "not checked" in pc.reason]
    assert len(ends) == 2 and all(pc.passed for pc in ends)
    inside = [pc for pc in check.points if "not checked" not in pc.reason]
    assert len(inside) == 3 and all(pc.margin_mvar is not None for pc in inside)


def test_capability_at_an_infeasible_grid_voltage_says_why(tmp_path) -> None:
    """Grid at 1.2 pu: no point of the park can meet v_max = 1.1; one row with the reason, no
    traceback (an IndexError in the CSV writer before)."""
    from click.testing import CliRunner

    from windcli.cli import cli

    out = tmp_path / "c"
    res = CliRunner().invoke(
        cli, ["capability", "--v-grid", "1.0,1.2", "--points", "3", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    text = (out / "capability.csv").read_text()
    assert "locally_infeasible" in text
    assert "no P range at V grid = 1.2 pu" in res.output

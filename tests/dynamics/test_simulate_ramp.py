"""The PCC ramp-rate limit (issue 12, sec. 2): ``--ramp-limit PCT_PER_MIN`` moves the set-points
within it, and the summary reports the largest ramps over 1 s and 1 min and whether it held."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli
from windcli.core.errors import InputError
from windcli.dispatch.problem import Weights
from windcli.dynamics.events import RequestEvent, WindSchedule
from windcli.dynamics.result import SimulationResult
from windcli.dynamics.simulate import simulate
from windcli.dynamics.summary import largest_ramp_pct_per_min, ramp_summary
from windcli.network.park import load_park

INSTALLED_MW = 5 * 0.66  # the paper park: five 660 kW turbines


def _run(limit: float | None, t_end_s: float = 150.0) -> SimulationResult:
    # the paper's reduction at 5 s (2.85 -> 2.5 MW), then a rise beyond the wind (3.0 MW) at 60 s
    return simulate(
        load_park(),
        requests=[RequestEvent(5.0, 2.5, 1.0), RequestEvent(60.0, 3.0, 1.0)],
        weights=Weights.case("b"),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=t_end_s,
        step_s=0.05,
        ramp_limit_pct_per_min=limit,
    )


@pytest.fixture(scope="module")
def limited() -> SimulationResult:
    return _run(10.0)


def test_the_limit_holds(limited: SimulationResult) -> None:
    r = limited
    assert r.success, r.message
    ramps = ramp_summary(r)
    # the set-points are planned at 95 % of the limit (supervisor.RAMP_LIMIT_MARGIN); measured
    # 9.06 %/min over 1 s and 7.8 over 1 min
    assert ramps["held"] is True
    assert ramps["largest_1s_pct_per_min"] <= 10.0
    assert ramps["largest_60s_pct_per_min"] <= 10.0
    # and the ramp is used, not avoided: the PCC moves at close to the limit
    assert ramps["largest_1s_pct_per_min"] > 8.0


def test_the_requests_are_still_met(limited: SimulationResult) -> None:
    r = limited
    # the reduction is done by 60 s (0.25 MW at 0.31 MW/min takes 48 s), the rise by 150 s
    i60 = int(np.searchsorted(r.t_s, 60.0 - 1e-9))
    assert r.pcc_p_mw[i60] == pytest.approx(r.requests[0].dispatch_pcc_p_mw, rel=0.01)
    assert r.pcc_p_mw[-1] == pytest.approx(r.requests[1].dispatch_pcc_p_mw, rel=0.01)
    # the rise's conditions of tests/dynamics/test_simulate_rise.py hold with the limit too
    late = r.t_s >= 60.0
    top = np.maximum(r.requests[0].pitch_steady_deg, r.requests[1].pitch_steady_deg)
    assert np.all(r.pitch_deg[late] <= top + 0.5)
    assert np.max(r.p_mw[late]) <= 1.02 * 0.5685
    assert np.min(r.pcc_p_mw[late]) >= r.pcc_p_mw[i60] * 0.99


def test_without_a_limit_the_ramps_are_fast() -> None:
    r = _run(None, t_end_s=70.0)
    ramps = ramp_summary(r)
    assert ramps["limit_pct_per_min"] is None and ramps["held"] is None
    # the P loops move the PCC by 0.25 MW in well under a second: hundreds of %/min over 1 s
    assert ramps["largest_1s_pct_per_min"] > 100.0


def test_largest_ramp_of_a_known_series() -> None:
    # a PCC that rises linearly by 0.33 MW in 60 s (10 %/min of 3.3 MW), flat otherwise
    t = np.linspace(0.0, 120.0, 1201)
    p = np.interp(t, [0.0, 30.0, 90.0, 120.0], [2.0, 2.0, 2.33, 2.33])
    r = _flat(None)
    fake = dataclasses.replace(r, t_s=t, pcc_p_mw=p)
    assert largest_ramp_pct_per_min(fake, 1.0) == pytest.approx(10.0, rel=1e-9)
    assert largest_ramp_pct_per_min(fake, 60.0) == pytest.approx(10.0, rel=1e-9)
    assert largest_ramp_pct_per_min(fake, 200.0) is None  # longer than the run


def _flat(limit: float | None) -> SimulationResult:
    return simulate(
        load_park(),
        requests=[],
        weights=Weights.case("a"),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=0.2,
        step_s=0.1,
        ramp_limit_pct_per_min=limit,
    )


def test_bad_limit() -> None:
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(InputError, match="ramp_limit_pct_per_min"):
            _flat(bad)


def test_cli_ramp_limit(tmp_path: Path) -> None:
    js = tmp_path / "s.json"
    res = CliRunner().invoke(
        cli,
        [
            *("simulate", "--case", "b", "--t-end", "70", "--step", "0.05", "--ramp-limit", "10"),
            *("--no-figures", "--out", str(tmp_path / "o"), "--json", str(js)),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "limit 10 %/min: held" in res.output
    data = json.loads(js.read_text())
    assert data["pcc_ramp"]["held"] is True
    assert data["pcc_ramp"]["largest_60s_pct_per_min"] <= 10.0
    res = CliRunner().invoke(cli, ["simulate", "--ramp-limit", "nan", "--no-figures"])
    assert res.exit_code == 2

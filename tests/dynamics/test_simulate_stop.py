"""Cut-in and cut-out during a run (issue 12, sec. 2): a turbine whose wind leaves cut-in..cut-out
stops (output to zero along the stop ramp, blades feathered, breaker open, states held) and
restarts when the wind comes back; the rest is dispatched again each time."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli
from windcli.dispatch.problem import Weights
from windcli.dynamics.events import STOP_RAMP_S, RequestEvent, WindSchedule
from windcli.dynamics.result import SimulationResult
from windcli.dynamics.simulate import simulate
from windcli.dynamics.summary import energy_balance, summary_dict
from windcli.network.park import load_park

T_STOP, T_BACK = 10.0, 25.0
STEP = 0.02


def _wind(u: float) -> WindSchedule:
    # WT06 (index 2) sees u from 10 s to 25 s, 12 m/s before and after; the others 12 m/s
    return WindSchedule(
        np.array([0.0, T_STOP, T_BACK]),
        np.array([[12.0] * 5, [12.0, 12.0, u, 12.0, 12.0], [12.0] * 5]),
    )


@pytest.fixture(scope="module", params=[26.0, 3.0], ids=["cut-out", "cut-in"])
def stopped(request: pytest.FixtureRequest) -> SimulationResult:
    r = simulate(
        load_park(),
        requests=[RequestEvent(5.0, 2.5, 1.0)],
        weights=Weights.case("b"),
        wind=_wind(request.param),
        t_end_s=45.0,
        step_s=STEP,
    )
    assert r.success, r.message
    return r


def test_stop_ramp_breaker_and_held_states(stopped: SimulationResult) -> None:
    r = stopped
    (st,) = r.stops
    assert (st.name, st.t_stop_s, st.t_off_s, st.t_restart_s) == (
        "WT06",
        T_STOP,
        T_STOP + STOP_RAMP_S,
        T_BACK,
    )
    t, p = r.t_s, r.p_mw[:, 2]
    i0 = int(np.searchsorted(t, T_STOP))
    ramp = (t > T_STOP) & (t <= T_STOP + STOP_RAMP_S)
    # the output follows the linear stop ramp from what it gave at the stop: the P loop lags a
    # ramp of 0.1 MW/s by about its 0.2-0.3 s, 0.02-0.03 MW (measured: 3.2 % of the output at
    # 26 m/s, where the pitch is still moving, 1.6 % at 3 m/s)
    line = p[i0] * (1.0 - (t[ramp] - T_STOP) / STOP_RAMP_S)
    assert np.max(np.abs(p[ramp] - line)) <= 0.05 * p[i0]
    off = (t > T_STOP + STOP_RAMP_S + 1e-9) & (t <= T_BACK)
    assert np.all(p[off] == 0.0) and np.all(r.q_mvar[off, 2] == 0.0)
    # blades feathered (the aerodynamic brake) and the states held while the breaker is open
    assert np.all(r.pitch_deg[off, 2] > 44.0)
    assert np.ptp(r.omega_pu[off, 2]) < 1e-12


def test_the_rest_is_dispatched_again(stopped: SimulationResult) -> None:
    r = stopped
    reasons = [(a.t_s, a.reason) for a in r.requests]
    assert (T_STOP, "wind") in reasons and (T_BACK, "wind") in reasons
    during = next(a for a in r.requests if a.t_s == T_STOP)
    assert during.p_set_mw[2] == 0.0 and during.q_set_mvar[2] == 0.0
    # the other four take over what they can (at Po: 4 x 0.5685 MW cannot make 2.5 MW)
    np.testing.assert_allclose(np.delete(during.p_set_mw, 2), 0.5685, atol=1e-6)
    # while WT06 ramps down the rest ramp up with it: the PCC never rises above the request
    # (0.2 %: the loops' transients, measured 0.11 %; without the joint ramp it rose to 2.69 MW)
    # and falls to what four turbines give
    late = r.t_s > T_STOP
    assert np.max(r.pcc_p_mw[late]) <= 2.5 * 1.002
    i_off = int(np.searchsorted(r.t_s, T_BACK)) - 1
    assert r.pcc_p_mw[i_off] == pytest.approx(during.dispatch_pcc_p_mw, rel=0.01)


def test_restart_when_the_wind_returns(stopped: SimulationResult) -> None:
    r = stopped
    back = next(a for a in r.requests if a.t_s == T_BACK)
    # the paper's request is met again by the end, WT06 at its new set-point
    assert r.pcc_p_mw[-1] == pytest.approx(back.dispatch_pcc_p_mw, rel=0.01)
    assert r.p_mw[-1, 2] == pytest.approx(back.p_set_mw[2], rel=0.01)
    assert r.p_mw[-1, 2] > 0.4


def test_energy_balance_with_a_stop(stopped: SimulationResult) -> None:
    eb = energy_balance(stopped)
    running = [0, 1, 3, 4]
    # the turbines that kept running: the integrator's own rule, to its round-off
    assert np.max(np.abs(eb.error_mj[running])) < 1e-6
    # WT06: the brake's energy is counted (brake_mj), and what remains is the sampling of the
    # two discontinuities (breaker opening, restart): at most one step at the rated power
    assert eb.brake_mj is not None and eb.brake_mj[2] != 0.0
    assert abs(eb.error_mj[2]) < 2 * STEP * 0.66


def test_stopped_from_the_start(tmp_path: Path) -> None:
    wind = tmp_path / "w.csv"
    wind.write_text("t_s,WT02,WT04,WT06,WT08,WT10\n0,12,12,30,12,12\n6,12,12,12,12,12\n")
    js = tmp_path / "s.json"
    res = CliRunner().invoke(
        cli,
        [
            *("simulate", "--case", "b", "--request-at", "2", "--t-end", "12", "--step", "0.05"),
            *("--wind-file", str(wind), "--no-figures", "--out", str(tmp_path / "o")),
            *("--json", str(js)),
        ],
    )
    assert res.exit_code == 0, res.output
    data = json.loads(js.read_text())
    assert data["stops"] == [
        {"turbine": "WT06", "t_stop_s": 0.0, "t_breaker_open_s": 0.0, "t_restart_s": 6.0}
    ]
    assert data["turbines"][2]["p_final_mw"] > 0.3  # restarted and producing
    text = js.read_text()
    assert "NaN" not in text and "Infinity" not in text  # RFC 8259 JSON


def test_summary_has_no_nan_for_a_turbine_stopped_at_the_end() -> None:
    r = simulate(
        load_park(),
        requests=[RequestEvent(1.0, 2.0, 0.5)],
        weights=Weights.case("b"),
        wind=WindSchedule(np.array([0.0, 2.0]), np.array([[12.0] * 5, [12, 12, 12, 12, 30.0]])),
        t_end_s=10.0,
        step_s=0.05,
    )
    assert r.success, r.message
    s = summary_dict(r)
    assert s["stops"][0]["t_restart_s"] is None
    assert json.dumps(s, allow_nan=False)

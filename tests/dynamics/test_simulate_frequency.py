"""Frequency response (issue 12, sec. 2): with a grid frequency series the park follows its P(f)
droop (LFSM-O above 50.2 Hz, LFSM-U below 49.8 Hz, 5 % by default; ENTSO-E RfG Art. 13(2),
15(2)(c)), and the summary reports the response time and the change against the droop line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli, main
from windcli.dispatch.problem import Weights
from windcli.dynamics.events import RequestEvent, WindSchedule
from windcli.dynamics.result import SimulationResult
from windcli.dynamics.simulate import simulate
from windcli.dynamics.summary import frequency_response
from windcli.dynamics.supervisor import FrequencySchedule, LfsmSettings
from windcli.network.park import load_park

INSTALLED_MW = 5 * 0.66


@pytest.mark.parametrize(
    ("f_hz", "expected_mw"),
    [
        (50.0, 0.0),
        (50.2, 0.0),  # the threshold itself: no response yet
        (50.3, -3.3 * 0.1 / 50.0 / 0.05),  # 0.1 Hz above: 4 % of Pmax at 5 % droop
        (49.8, 0.0),
        (49.7, 3.3 * 0.1 / 50.0 / 0.05),
        (51.2, -3.3 * 1.0 / 50.0 / 0.05),  # 1 Hz: 40 % of Pmax
    ],
)
def test_droop_line(f_hz: float, expected_mw: float) -> None:
    assert LfsmSettings().delta_p_mw(f_hz, INSTALLED_MW) == pytest.approx(expected_mw, abs=1e-12)


def test_droop_parameters() -> None:
    s = LfsmSettings(o_threshold_hz=50.5, o_droop_pct=10.0)
    assert s.delta_p_mw(50.4, 100.0) == 0.0
    assert s.delta_p_mw(51.0, 100.0) == pytest.approx(-100.0 * 0.5 / 50.0 / 0.1)


@pytest.fixture(scope="module")
def lfsm_run() -> SimulationResult:
    # case b's request at 5 s (2.5 MW, deloaded: reserve for LFSM-U), then 50.3 Hz at 10 s,
    # back to 50 Hz at 20 s, 49.7 Hz at 28 s
    freq = FrequencySchedule(np.array([0.0, 10.0, 20.0, 28.0]), np.array([50.0, 50.3, 50.0, 49.7]))
    return simulate(
        load_park(),
        requests=[RequestEvent(5.0, 2.5, 1.0)],
        weights=Weights.case("b"),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=38.0,
        step_s=0.02,
        frequency=freq,
    )


def test_droop_line_followed(lfsm_run: SimulationResult) -> None:
    r = lfsm_run
    assert r.success, r.message
    fr = frequency_response(r)
    assert [e["t_s"] for e in fr] == [10.0, 20.0, 28.0]
    for e in fr:
        expected = LfsmSettings().delta_p_mw(e["f_hz"], INSTALLED_MW)
        assert e["droop_delta_p_mw"] == pytest.approx(expected)
        # the criterion: the droop line within 2 % of the installed power (measured at
        # most 0.16 %: the return to 50 Hz, where the rotor is still moving at the window's end)
        assert abs(e["error_pct_of_installed"]) <= 2.0
        # the P loops answer within a second (RfG asks for an initial delay under 2 s)
        assert e["response_time_s"] is not None and e["response_time_s"] < 2.0
    # LFSM-O lowered the PCC, LFSM-U raised it (from the reserve of the deloaded turbines)
    assert fr[0]["delivered_delta_p_mw"] < -0.1 and fr[2]["delivered_delta_p_mw"] > 0.1


def test_lfsm_u_is_limited_by_the_reserve() -> None:
    # no request: every turbine at Po, no reserve: LFSM-U cannot add anything
    r = simulate(
        load_park(),
        requests=[],
        weights=Weights.case("b"),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=8.0,
        step_s=0.05,
        frequency=FrequencySchedule(np.array([0.0, 2.0]), np.array([50.0, 49.5])),
    )
    assert r.success, r.message
    (e,) = frequency_response(r)
    assert e["droop_delta_p_mw"] > 0.3
    assert abs(e["delivered_delta_p_mw"]) < 0.01  # said in the summary, not hidden
    assert e["error_pct_of_installed"] < -9.0


def test_cli_frequency_file(tmp_path: Path) -> None:
    freq = tmp_path / "f.csv"
    freq.write_text("t_s,f_hz\n0,50\n7,50.4\n")
    js = tmp_path / "s.json"
    res = CliRunner().invoke(
        cli,
        [
            *("simulate", "--case", "b", "--t-end", "12", "--step", "0.05"),
            *("--frequency-file", str(freq), "--lfsm-o-droop", "10"),
            *("--no-figures", "--out", str(tmp_path / "o"), "--json", str(js)),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "frequency 50.400 Hz at 7 s" in res.output
    data = json.loads(js.read_text())
    (e,) = data["frequency_response"]
    assert e["droop_delta_p_mw"] == pytest.approx(-3.3 * 0.2 / 50.0 / 0.10)
    assert [r["reason"] for r in data["requests"]] == ["request", "frequency"]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("t_s,f_hz\n0,50\n5,5000\n", "a frequency in 40-60 Hz"),
        ("t_s,freq\n0,50\n", "'t_s,f_hz'"),
        ("t_s,f_hz\n1,50\n", "0 (the frequency at the start)"),
    ],
)
def test_bad_frequency_file(
    text: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    freq = tmp_path / "f.csv"
    freq.write_text(text)
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--frequency-file", str(freq), "--no-figures", "--out", str(tmp_path)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_a_request_during_over_frequency_is_reported_against_the_line() -> None:
    # 50.5 Hz from the start asks for -0.396 MW; the request at 5 s (2.5 MW) is then lowered by
    # the droop to 2.104 MW, below what the 20 % deloaded range can give (about 2.21 MW): the
    # summary says how far off the line the park stays, it does not hide the event
    r = simulate(
        load_park(),
        requests=[RequestEvent(5.0, 2.5, 1.0)],
        weights=Weights.case("b"),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=8.0,
        step_s=0.05,
        frequency=FrequencySchedule(np.array([0.0]), np.array([50.5])),
    )
    assert r.success, r.message
    fr = frequency_response(r)
    assert [(e["t_s"], round(e["f_hz"], 3)) for e in fr] == [(0.0, 50.5), (5.0, 50.5)]
    assert abs(fr[0]["error_pct_of_installed"]) < 0.5  # from Po: the line is reachable
    assert fr[1]["error_pct_of_installed"] > 2.0  # limited by the deloaded range
    assert fr[1]["response_time_s"] is None

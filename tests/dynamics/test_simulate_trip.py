"""A turbine tripping during a run: its output stops, the request is dispatched again without it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli
from windcli.core.errors import InputError
from windcli.dispatch.problem import Weights
from windcli.dynamics.events import RequestEvent, TripEvent, WindSchedule
from windcli.dynamics.simulate import simulate
from windcli.dynamics.summary import energy_balance
from windcli.network.park import load_park

PAPER = load_park()


@pytest.fixture(scope="module")
def tripped():  # type: ignore[no-untyped-def]
    return simulate(
        PAPER,
        requests=[RequestEvent(2.0, 2.5, 1.0)],
        weights=Weights.case("b"),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=8.0,
        step_s=0.02,
        trips=[TripEvent(4.0, "WT02")],
    )


def test_trip_stops_the_turbine_and_redispatches(tripped) -> None:  # type: ignore[no-untyped-def]
    r = tripped
    assert r.success, r.message
    assert [a.t_s for a in r.requests] == [2.0, 4.0]
    after = r.requests[1]
    # the tripped turbine gets nothing; the others take up what they can (all at Po: 4 x 0.5685
    # MW cannot make 2.5 MW at the grid)
    assert after.p_set_mw[0] == 0.0 and after.q_set_mvar[0] == 0.0
    np.testing.assert_allclose(after.p_set_mw[1:], 0.5685, atol=1e-6)
    late = r.t_s > 4.0 + 1e-9
    assert np.all(r.p_mw[late, 0] == 0.0) and np.all(r.q_mvar[late, 0] == 0.0)
    # before the trip WT02 was at Po (and the 0.2 kW its rotor loss at its own Q leaves of the
    # availability's reference loss at 0.28 MVAr, docs/turbine.md)
    assert r.p_mw[np.searchsorted(r.t_s, 3.9), 0] == pytest.approx(0.5685, abs=1e-3)
    # a held turbine keeps its speed and pitch
    assert np.ptp(r.omega_pu[late, 0]) < 1e-12


def test_energy_balance_holds_with_a_trip(tripped) -> None:  # type: ignore[no-untyped-def]
    eb = energy_balance(tripped)
    # the reduced model's only loss, R_r |i_r|^2, is a function of the states: the balance
    # closes to the integration's round-off
    assert np.max(np.abs(eb.error_mj)) < 1e-6


def _short_run_with(trip: TripEvent) -> None:
    simulate(
        PAPER,
        requests=[],
        weights=Weights.case("a"),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=2.0,
        step_s=0.1,
        trips=[trip],
    )


def test_bad_trips() -> None:
    with pytest.raises(InputError, match="WT99"):
        _short_run_with(TripEvent(1.0, "WT99"))
    with pytest.raises(InputError, match="trip time"):
        _short_run_with(TripEvent(5.0, "WT02"))
    res = CliRunner().invoke(cli, ["simulate", "--trip", "WT02", "--no-figures"])
    assert res.exit_code == 2


def test_cli_trip(tmp_path: Path) -> None:
    js = tmp_path / "s.json"
    res = CliRunner().invoke(
        cli,
        [
            "simulate",
            "--case",
            "b",
            "--request-at",
            "1",
            "--t-end",
            "4",
            "--step",
            "0.02",
            "--trip",
            "WT10@2",
            "--no-figures",
            "--out",
            str(tmp_path / "o"),
            "--json",
            str(js),
        ],
    )
    assert res.exit_code == 0, res.output
    data = json.loads(js.read_text())
    assert [r["t_s"] for r in data["requests"]] == [1.0, 2.0]
    assert data["turbines"][4]["p_final_mw"] == 0.0

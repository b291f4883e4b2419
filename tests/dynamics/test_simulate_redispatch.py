"""The supervisory controller re-dispatches the request in force when the wind changes."""

from __future__ import annotations

import numpy as np

from windcli.dispatch import Request, resolve_availability, solve_dispatch
from windcli.dispatch.problem import Weights
from windcli.dynamics.events import RequestEvent, WindSchedule
from windcli.dynamics.simulate import simulate
from windcli.network.park import load_park

PAPER = load_park()


def _run(redispatch: bool):  # type: ignore[no-untyped-def]
    # 12 m/s, the request at 2 s, a drop of the wind to 11 m/s at 4 s (short run: set-points,
    # not settling, are checked here; settling is tests/dynamics/test_simulate.py's subject)
    wind = WindSchedule(t_s=np.array([0.0, 4.0]), wind_ms=np.array([[12.0] * 5, [11.0] * 5]))
    return simulate(
        PAPER,
        requests=[RequestEvent(2.0, 2.3, 0.9)],
        weights=Weights.case("b"),
        wind=wind,
        t_end_s=5.0,
        step_s=0.02,
        redispatch_on_wind_change=redispatch,
    )


def test_wind_change_triggers_a_new_dispatch() -> None:
    r = _run(True)
    assert r.success, r.message
    assert [a.t_s for a in r.requests] == [2.0, 4.0]
    # the second dispatch is the request's dispatch with the 11 m/s availability (exactly: the
    # same solver on the same inputs)
    av = resolve_availability(PAPER, wind_ms=[11.0])
    ref = solve_dispatch(PAPER, Request(2.3, 0.9), Weights.case("b"), av)
    np.testing.assert_allclose(r.requests[1].p_set_mw, np.clip(ref.p_mw, 0, av.p_max_mw))
    assert np.all(r.requests[1].p_set_mw <= av.p_max_mw + 1e-9)


def test_without_redispatch_the_old_setpoints_stay() -> None:
    r = _run(False)
    assert r.success, r.message
    assert [a.t_s for a in r.requests] == [2.0]

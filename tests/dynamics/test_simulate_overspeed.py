"""A wind step beyond cut-out: the stopping rotor is braked before it runs away (issue 12 review:
12 -> 26 m/s at once ran the rotor to 1.79 pu while the pitch, at 10 deg/s, caught up)."""

from __future__ import annotations

import numpy as np
import pytest

from windcli.dispatch.problem import Weights
from windcli.dynamics.events import OVERSPEED_TRIP_PU, STOP_RAMP_S, RequestEvent, WindSchedule
from windcli.dynamics.result import SimulationResult
from windcli.dynamics.simulate import simulate
from windcli.dynamics.summary import energy_balance
from windcli.network.park import load_park

T_STOP, T_BACK, STEP = 10.0, 25.0, 0.02


def _storm(u_ms: float, model: str) -> SimulationResult:
    # WT06 (index 2) sees u_ms from 10 s to 25 s at once, 12 m/s before and after
    wind = WindSchedule(
        np.array([0.0, T_STOP, T_BACK]),
        np.array([[12.0] * 5, [12.0, 12.0, u_ms, 12.0, 12.0], [12.0] * 5]),
    )
    r = simulate(
        load_park(),
        requests=[RequestEvent(5.0, 2.5, 1.0)],
        weights=Weights.case("b"),
        wind=wind,
        t_end_s=30.0,
        step_s=STEP,
        model=model,
    )
    assert r.success, r.message
    return r


@pytest.mark.parametrize("model", ["reduced", "third-order"])
def test_a_storm_stop_stays_below_the_overspeed_trip(model: str) -> None:
    r = _storm(26.0, model)  # 1 m/s above the paper turbine's 25 m/s cut-out
    omega = r.omega_pu[:, 2]
    # braked from the stop on (measured peak 1.25 pu for both models): below the trip, and the
    # rotor back below its speed at the stop before the breaker opens
    assert omega.max() < OVERSPEED_TRIP_PU
    i_off = int(np.searchsorted(r.t_s, T_STOP + STOP_RAMP_S))
    assert omega[i_off] < omega[int(np.searchsorted(r.t_s, T_STOP))]
    # the others are not braked: their speeds stay at their references, 1.2 pu at most (the
    # pitch loop lets WT08/WT10 pass it by 1.1e-3 pu while they take over WT06's share)
    assert r.omega_pu[:, [0, 1, 3, 4]].max() < 1.2 + 5e-3
    # the brake's work is counted (brake_mj) and the energy of WT06 balances as a stop's does:
    # what remains is the sampling of the discontinuities, at most one step at the rated power
    eb = energy_balance(r)
    assert eb.brake_mj is not None and eb.brake_mj[2] > 0.0
    assert abs(eb.error_mj[2]) < 2 * STEP * 0.66
    # the running ones to the integrator's rule: round-off for the lossless reduced model; the
    # third-order model's loss and field integrals are trapezoidal rules on the 20 ms samples
    # (second order; measured 1.8e-5 MJ), as test_simulate_third_order's 2e-5 MJ at 10 ms
    tol = 1e-6 if model == "reduced" else 1e-4
    assert np.max(np.abs(eb.error_mj[[0, 1, 3, 4]])) < tol


def test_the_overspeed_trip_brakes_a_rotor_that_gets_past_it() -> None:
    # 30 m/s: even braked from the stop the reduced model's rotor passes the trip (the pitch's
    # rate limit sheds the power too slowly); the brake holds it below 1.5 pu (measured 1.49;
    # 2.29 pu at 40 m/s: the limit is the pitch rate, docs/dynamics.md)
    r = _storm(30.0, "reduced")
    assert OVERSPEED_TRIP_PU < r.omega_pu[:, 2].max() < 1.5

"""Set-points that rise (issue 12, sec. 1): after a rise, or a trip followed by re-dispatch, the
pitch moves towards its new steady state, no turbine delivers more than its available power, the
speed does not undershoot, and the PCC does not fall."""

from __future__ import annotations

import numpy as np
import pytest

from windcli.dispatch.problem import Weights
from windcli.dynamics.events import RequestEvent, TripEvent, WindSchedule
from windcli.dynamics.result import AppliedRequest, SimulationResult
from windcli.dynamics.simulate import simulate
from windcli.dynamics.supervisor import SpeedRamp
from windcli.network.park import load_park
from windcli.turbine.model import load_turbine_model
from windcli.turbine.operating import operating_points, steady_state_pitch_deg

PO_12_MW = 0.5685  # Po at 12 m/s (sec. III-A), the available power of every turbine here
T_RISE = 20.0


def _run(case: str, requests: list[RequestEvent], trips: list[TripEvent], model: str):  # type: ignore[no-untyped-def]
    return simulate(
        load_park(),
        requests=requests,
        weights=Weights.case(case),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=T_RISE + 20.0,
        step_s=0.02,
        trips=trips,
        model=model,
    )


# (case, requests, trips): the 2.5 -> 3.0 MW (3.0 MW is more than the wind allows: every
# turbine back to its optimum), a rise between two deloaded requests, and a trip followed by the
# re-dispatch of the request in force (the other four rise to Po)
SCENARIOS = {
    "rise-to-optimum": ([RequestEvent(5.0, 2.5, 1.0), RequestEvent(T_RISE, 3.0, 1.0)], []),
    "rise-deloaded": ([RequestEvent(5.0, 2.3, 1.0), RequestEvent(T_RISE, 2.6, 1.0)], []),
    "trip": ([RequestEvent(5.0, 2.5, 1.0)], [TripEvent(T_RISE, "WT06")]),
}


@pytest.fixture(
    scope="module",
    params=[
        (name, case, model)
        for name in SCENARIOS
        for case in ("a", "b")
        for model in ("reduced", "third-order")
    ],
    ids=lambda p: "-".join(p),
)
def rise(request: pytest.FixtureRequest) -> tuple[str, SimulationResult]:
    name, case, model = request.param
    reqs, trips = SCENARIOS[name]
    r = _run(case, reqs, trips, model)
    assert r.success, r.message
    return name, r


def _before_after(r: SimulationResult) -> tuple[AppliedRequest, AppliedRequest]:
    before = [a for a in r.requests if a.t_s < T_RISE][-1]
    after = next(a for a in r.requests if a.t_s >= T_RISE)
    return before, after


def _on(r: SimulationResult, name: str) -> np.ndarray:
    """The turbines still connected after the rise (a tripped turbine's states are held)."""
    return np.array([not (name == "trip" and n == "WT06") for n in r.turbine_names])


def test_pitch_moves_towards_its_new_steady_state(rise: tuple[str, SimulationResult]) -> None:
    name, r = rise
    before, after = _before_after(r)
    late, on = r.t_s >= T_RISE, _on(r, name)
    top = np.maximum(before.pitch_steady_deg, after.pitch_steady_deg)
    # the criterion: never above the larger steady state by more than 0.5 deg (the
    # defect: 12.5-13.1 deg against 2 deg; measured now at most 0.11 deg above)
    assert np.all(r.pitch_deg[late][:, on] <= top[on] + 0.5)
    # and it gets there: the new steady pitch 20 s after the rise (0.01 deg: the slow
    # speed/pitch mode leaves 2e-3 deg then, measured), the steady pitch of the set-point plus
    # the rotor loss at the turbine's own Q and V (the operating point's takes the loss at
    # the availability's reference, 0.28 MVAr and 1 pu: up to 0.08 deg apart, measured)
    model = load_turbine_model()
    assert r.rotor_loss_mw is not None
    op = operating_points(model, np.full(5, 12.0))
    at_po = after.p_set_mw >= op.po_mw - 1e-6
    p_mec = np.where(at_po, op.p_aero_mw, after.p_set_mw + r.rotor_loss_mw[-1])
    pitch = steady_state_pitch_deg(model, after.omega_ref_pu, 12.0, p_mec / model.rated_power_mw)
    assert np.allclose(r.pitch_deg[-1, on], pitch[on], atol=0.01)
    assert np.allclose(r.pitch_deg[-1, on], after.pitch_steady_deg[on], atol=0.1)


def test_no_turbine_above_its_available_power(rise: tuple[str, SimulationResult]) -> None:
    _, r = rise
    late = r.t_s >= T_RISE
    # the criterion: at most 2 % above the available power (the defect: 110 %); the
    # power reference is capped at 1.01 Po (dfig.P_AVAIL_MARGIN), the P loop's overshoot on top.
    # Po is the electrical output the dispatch counts on (the rotor loss taken off, the paper's
    # 0.5685 MW at 12 m/s; docs/turbine.md)
    assert np.max(r.p_mw[late]) <= 1.02 * PO_12_MW


def test_speed_does_not_undershoot(rise: tuple[str, SimulationResult]) -> None:
    name, r = rise
    before, after = _before_after(r)
    late, on = r.t_s >= T_RISE, _on(r, name)
    low = np.minimum(before.omega_ref_pu, after.omega_ref_pu)
    # the criterion: 0.01 pu (the defect: 1.077-1.080 against the 1.1008 pu optimum;
    # measured now: at most 7e-4 pu below, case a 2.3 -> 2.6 MW)
    assert np.all(r.omega_pu[late][:, on] >= low[on] - 0.01)
    # the new reference is reached: 20 s after the rise within 2e-3 pu (the slow speed mode on
    # the optimum curve, tau ~ 5 s, as tests/dynamics/test_simulate.py)
    assert np.allclose(r.omega_pu[-1, on], after.omega_ref_pu[on], atol=2e-3)


def test_pcc_does_not_fall(rise: tuple[str, SimulationResult]) -> None:
    name, r = rise
    i = int(np.searchsorted(r.t_s, T_RISE))  # the last sample before the rise
    late = r.t_s > T_RISE
    floor = r.pcc_p_mw[i]
    if name == "trip":  # the tripped turbine's output is lost at once; the rest may not fall
        floor -= r.p_mw[i, r.turbine_names.index("WT06")]
    # the criterion: never more than 1 % below (the defect: 3.05 -> 2.60 MW while the
    # request went up)
    assert np.min(r.pcc_p_mw[late]) >= floor - 0.01 * abs(floor)
    # and the request is met as far as the wind allows: the dispatch's PCC at the end (within
    # 1 %: measured within 0.05 %, both models)
    _, after = _before_after(r)
    assert r.pcc_p_mw[-1] == pytest.approx(after.dispatch_pcc_p_mw, rel=0.01)


def test_speed_ramp_shape() -> None:
    ramp = SpeedRamp(
        t0_s=1.0,
        omega_start_pu=np.array([1.2, 1.1, 1.0]),
        omega_target_pu=np.array([1.1, 1.1, 1.05]),
        rate_pu_s=np.array([0.01, 0.0, 0.0]),
        tau_s=2.0,
    )
    np.testing.assert_allclose(ramp.at(1.0), [1.2, 1.1, 1.05])  # rate 0: the target at once
    # linear until 0.02 pu (rate * tau) remain, at t = 1 + 8 s, then exponential
    assert ramp.at(5.0)[0] == pytest.approx(1.16)
    assert ramp.at(9.0)[0] == pytest.approx(1.12)
    assert ramp.at(11.0)[0] == pytest.approx(1.1 + 0.02 * np.exp(-1.0))
    assert np.all(np.diff([ramp.at(t)[0] for t in np.linspace(1, 40, 400)]) <= 0)
    assert ramp.at(ramp.t_end_s)[0] - 1.1 == pytest.approx(1e-9, rel=1e-6)

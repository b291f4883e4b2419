"""The supervisory controller is handed the park's dispatch as a callable (issue 12, sec. 5):
request and availability in, set-points out; windcli's dispatch (1)-(9) is the default."""

from __future__ import annotations

import numpy as np
import pytest

from windcli.core.errors import InputError
from windcli.dispatch.problem import Request, Weights
from windcli.dynamics.events import RequestEvent, TripEvent, WindSchedule
from windcli.dynamics.simulate import simulate
from windcli.dynamics.supervisor import DispatchRule, DispatchSetpoints, WindcliDispatch
from windcli.network.park import load_park
from windcli.resource.availability import Availability

PAPER = load_park()


class EqualShare:
    """Every running turbine gets the same share of the request, capped at its Po (what it
    cannot give is not passed on: the rule does not know the network's losses either)."""

    def __init__(self) -> None:
        self.calls: list[tuple[Request, Availability]] = []

    def __call__(self, request: Request, availability: Availability) -> DispatchSetpoints:
        self.calls.append((request, availability))
        on = ~availability.stopped
        n = max(int(on.sum()), 1)
        p = np.where(on, np.minimum(request.p_mw / n, availability.p_max_mw), 0.0)
        q = np.where(on, request.q_mvar / n, 0.0)
        return DispatchSetpoints(p_mw=p, q_mvar=q, status="equal share")


def _run(rule: DispatchRule | None, **kw: object):  # type: ignore[no-untyped-def]
    return simulate(
        PAPER,
        requests=kw.pop("requests", [RequestEvent(2.0, 2.0, 0.5)]),  # type: ignore[arg-type]
        weights=Weights.case("b"),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=kw.pop("t_end_s", 25.0),  # type: ignore[arg-type]
        step_s=0.02,
        dispatch=rule,
        **kw,  # type: ignore[arg-type]
    )


def test_turbines_follow_a_custom_equal_share_rule() -> None:
    rule = EqualShare()
    r = _run(rule)
    assert r.success, r.message
    assert len(rule.calls) == 1
    request, avail = rule.calls[0]
    assert (request.p_mw, request.q_mvar) == (2.0, 0.5)
    np.testing.assert_allclose(avail.p_max_mw, 0.5685, atol=1e-4)  # Po at 12 m/s (sec. III-A)
    applied = r.requests[0]
    assert applied.dispatch_status == "equal share"
    np.testing.assert_array_equal(applied.p_set_mw, 0.4)  # 2.0 MW / 5, below every Po
    np.testing.assert_array_equal(applied.q_set_mvar, 0.1)
    # every turbine settles on the rule's set-point (P and Q loops settle within ~1 s, the speed
    # within ~15 s; 1e-4 MW is 0.015 % of the 660 kW rating, far below the differences of an
    # optimal dispatch's set-points, which differ by 0.1 MW and more in case b)
    np.testing.assert_allclose(r.p_mw[-1], 0.4, atol=1e-4)
    np.testing.assert_allclose(r.q_mvar[-1], 0.1, atol=1e-4)
    # the PCC the rule left out comes from the load flow of its set-points: 2 MW less the
    # collector's losses (a few kW at this loading)
    assert 1.95 < applied.dispatch_pcc_p_mw < 2.0
    assert r.pcc_p_mw[-1] == pytest.approx(applied.dispatch_pcc_p_mw, abs=2e-3)


def test_the_default_rule_is_windclis_dispatch() -> None:
    paper = [RequestEvent(2.0, 2.5, 1.0)]  # sec. III-B: 2.5 MW, 1.0 MVAr
    default = _run(None, t_end_s=6.0, requests=paper)
    explicit = _run(WindcliDispatch(PAPER, Weights.case("b")), t_end_s=6.0, requests=paper)
    np.testing.assert_array_equal(default.requests[0].p_set_mw, explicit.requests[0].p_set_mw)
    np.testing.assert_array_equal(default.p_mw, explicit.p_mw)
    # and it is not an equal share: case b's optimum deloads WT08 and WT10 more (Fig. 11)
    assert np.ptp(default.requests[0].p_set_mw) > 0.05


def test_a_tripped_turbine_reaches_the_rule_as_stopped() -> None:
    rule = EqualShare()
    r = _run(rule, t_end_s=8.0, trips=[TripEvent(4.0, "WT04")])
    assert r.success, r.message
    assert len(rule.calls) == 2  # the request, and the re-dispatch at the trip
    avail = rule.calls[1][1]
    assert avail.stopped.tolist() == [False, True, False, False, False]
    assert avail.p_max_mw[1] == 0.0 and avail.q_max_mvar[1] == 0.0
    np.testing.assert_allclose(r.requests[1].p_set_mw, [0.5, 0.0, 0.5, 0.5, 0.5])


def test_a_rule_with_the_wrong_shape_is_refused() -> None:
    def bad(request: Request, availability: Availability) -> DispatchSetpoints:
        return DispatchSetpoints(p_mw=np.zeros(3), q_mvar=np.zeros(3))

    with pytest.raises(InputError, match="one per turbine"):
        _run(bad, t_end_s=4.0)


def test_a_failing_rule_stops_the_run_before_it_starts() -> None:
    def fails(request: Request, availability: Availability) -> DispatchSetpoints:
        z = np.zeros(5)
        return DispatchSetpoints(z, z, success=False, status="infeasible", message="no way")

    r = _run(fails, t_end_s=4.0)
    assert r.status == "dispatch_failed" and "no way" in r.message

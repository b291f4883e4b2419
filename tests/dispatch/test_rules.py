"""Today's rules (even, proportional, fixed Q shares) evaluated by the AC power flow, against the
optimum: the optimum is never worse on eq. (1) than a rule whose point respects the limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from windcli.core.errors import InputError
from windcli.dispatch import Request, Weights, resolve_availability, solve_dispatch
from windcli.dispatch.rules import RULES, apply_rule, rule_shares
from windcli.network.park import load_park

PAPER = load_park(None)


def test_rules_close_the_pcc_loop_when_the_request_is_reachable() -> None:
    av = resolve_availability(PAPER)
    for rule in RULES:
        r = apply_rule(PAPER, Request(2.3, 1.1), Weights.case("b"), av, rule)
        assert r.converged and r.request_met
        # the modelled loop's steady state: LOOP_TOL_PU = 1e-9 pu = 1e-7 MW on 100 MVA
        assert abs(r.shortfall_p_mw) < 1e-6 and abs(r.shortfall_q_mvar) < 1e-6


def test_proportional_follows_available_power() -> None:
    av = resolve_availability(PAPER, available_mw=[0.5685, 0.55, 0.5, 0.45, 0.4])
    p_share, _ = rule_shares(PAPER, av, "proportional")
    np.testing.assert_allclose(p_share, av.p_max_mw / av.p_max_mw.sum())
    r = apply_rule(PAPER, Request(2.0, 0.5), Weights.case("b"), av, "proportional")
    ratio = r.p_mw / av.p_max_mw
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)  # no turbine at a limit here
    even = apply_rule(PAPER, Request(2.0, 0.5), Weights.case("b"), av, "even")
    inside = (even.p_mw > av.p_min_mw + 1e-9) & (even.p_mw < av.p_max_mw - 1e-9)
    assert inside.sum() >= 2  # the others sit at their Pmin: the even share is below it
    np.testing.assert_allclose(even.p_mw[inside], even.p_mw[inside][0], rtol=1e-12)


def test_unknown_rule_is_bad_input() -> None:
    with pytest.raises(InputError, match="even, proportional, fixed_q"):
        rule_shares(PAPER, resolve_availability(PAPER), "greedy")


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    po=st.lists(st.floats(0.3, 0.66), min_size=5, max_size=5),
    p_factor=st.floats(0.82, 1.05),
    q_factor=st.floats(0.0, 0.45),
    case=st.sampled_from(["a", "b"]),
)
def test_the_optimum_is_never_worse_than_a_rule(po, p_factor, q_factor, case) -> None:
    """Inside the deloaded range (p_factor >= 0.82 of sum Po, above the 0.8 deload) the
    problem is well posed; any rule's point that keeps every voltage within limits is a
    feasible point of (1)-(9), so the optimum's eq. (1) is at most the rule's."""
    av = resolve_availability(PAPER, available_mw=po)
    total = float(np.sum(po))
    req, w = Request(p_factor * total, q_factor * total), Weights.case(case)
    opt = solve_dispatch(PAPER, req, w, av)
    assert opt.success, opt.message
    for rule in RULES:
        r = apply_rule(PAPER, req, w, av, rule)
        if r.converged and not r.buses_out_of_limits:
            # 1e-12 pu^2 absolute: both sides carry ~1e-15 round-off; the IPM's tolerance 1e-10
            # is relative to an objective of ~1e-7
            assert opt.objective <= r.objective + 1e-12 + 1e-8 * abs(r.objective)

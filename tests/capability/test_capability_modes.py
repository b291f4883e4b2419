"""The fixed power factor mode at the PCC (windcli/dispatch/variants/modes.py)."""

from __future__ import annotations

import pytest

from windcli.core.errors import InputError
from windcli.dispatch.problem import Weights
from windcli.dispatch.variants.modes import pf_slope
from windcli.dispatch.variants.power_factor import solve_dispatch_power_factor
from windcli.network.park import load_park
from windcli.resource.availability import resolve_availability

PARK = load_park()
AVAIL = resolve_availability(PARK)


@pytest.mark.parametrize(("pf", "sense"), [(0.95, "lagging"), (0.95, "leading"), (1.0, "lagging")])
def test_power_factor_met(pf: float, sense: str) -> None:
    r = solve_dispatch_power_factor(PARK, 2.5, pf, sense, Weights.case("b"), AVAIL)
    assert r.status.success
    # 1e-6: the equality Q_d = k P_d is met to the IPM's feasibility tolerance (1e-10 pu)
    assert r.extra["pf_achieved"] == pytest.approx(pf, abs=1e-6)
    if pf < 1.0:  # lagging: the park delivers Q; leading: it absorbs
        assert (r.pcc_q_mvar > 0) == (sense == "lagging")
    assert r.pcc_q_mvar == pytest.approx(pf_slope(pf, sense) * r.pcc_p_mw, abs=1e-8)
    # the shared KKT check holds at the point (equalities and bounds)
    assert r.kkt.satisfied(1e-8)


@pytest.mark.parametrize(("pf", "sense"), [(0.0, "lagging"), (1.2, "lagging"), (0.9, "sideways")])
def test_bad_power_factor(pf: float, sense: str) -> None:
    with pytest.raises(InputError):
        pf_slope(pf, sense)

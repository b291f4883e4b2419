"""The dispatch with P requested at the PCC and a power factor held there (the ``pf`` mode of
windcli/dispatch/variants/modes.py), with the power factor achieved in ``extra``.

A module of its own because it runs the whole dispatch (:func:`windcli.dispatch.solve.
solve_dispatch`), which itself builds the mode problems: modes.py stays below solve.py.
"""

from __future__ import annotations

import dataclasses
import math

from windcli.dispatch.problem import Request, Weights
from windcli.dispatch.result import DispatchResult
from windcli.dispatch.solve import solve_dispatch
from windcli.dispatch.variants.modes import PowerFactor
from windcli.network.park import Park
from windcli.optimize.ipm.interface import IPMOptions
from windcli.resource.availability import Availability


def solve_dispatch_power_factor(
    park: Park,
    p_request_mw: float,
    pf: float,
    sense: str,
    weights: Weights,
    availability: Availability,
    options: IPMOptions | None = None,
) -> DispatchResult:
    """The dispatch with P requested at the PCC and the power factor held there exactly.

    ``extra`` holds ``pf_target``, ``pf_sense``, ``pf_achieved`` and ``q_over_p``.
    """
    mode = PowerFactor(pf, sense)
    r = solve_dispatch(
        park, Request(p_request_mw, 0.0), weights, availability, options=options, mode=mode
    )
    pd, qd = r.pcc_p_mw, r.pcc_q_mvar
    s = math.hypot(pd, qd)
    extra = {
        "pf_target": pf,
        "pf_sense": sense,
        "pf_achieved": pd / s if s > 0 else float("nan"),
        "q_over_p": qd / pd if pd != 0 else float("nan"),
    }
    return dataclasses.replace(r, extra={**r.extra, **extra})


__all__ = ["solve_dispatch_power_factor"]

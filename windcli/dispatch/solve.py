"""Run the dispatch: build the problem (1)-(9), solve it, verify it by a power flow.

Every result is checked by an AC power flow with the dispatched turbine injections; the PCC
P and Q it gives must agree with the optimiser's (``power_flow_mismatch_pu``).
"""

from __future__ import annotations

import time

import numpy as np

from windcli.dispatch.availability import Availability
from windcli.dispatch.problem import DispatchProblem, Request, Weights
from windcli.dispatch.result import DispatchResult
from windcli.network.park import Park
from windcli.network.powerflow import solve_power_flow
from windcli.optimize.ipm import IPMOptions, IPMResult, solve_ipm

SOLVERS = ("ipm",)


def build_problem(
    park: Park, request: Request, weights: Weights, availability: Availability
) -> DispatchProblem:
    return DispatchProblem(park, request, weights, availability.p_max_mw, availability.p_min_mw)


def solve_dispatch(
    park: Park,
    request: Request,
    weights: Weights,
    availability: Availability,
    *,
    solver: str = "ipm",
    options: IPMOptions | None = None,
) -> DispatchResult:
    """Solve the paper's dispatch for ``park`` and return a verified :class:`DispatchResult`."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; expected one of {SOLVERS}")
    t0 = time.perf_counter()
    problem = build_problem(park, request, weights, availability)
    build_time = time.perf_counter() - t0
    res = solve_ipm(problem, options)
    return result_from_ipm(problem, res, build_time)


def result_from_ipm(
    problem: DispatchProblem, res: IPMResult, build_time_s: float
) -> DispatchResult:
    """Map the generic NLP solution back to the park, in MW / MVAr, and verify it."""
    park = problem.park
    lay = problem.layout
    base = park.s_mva
    x = res.x
    v = problem.voltage(x)
    pg, qg = x[lay.pg], x[lay.qg]
    # power-flow verification with the dispatched injections
    s_spec = np.zeros(park.n_bus, dtype=complex)
    np.add.at(s_spec, park.turbine_bus, pg + 1j * qg)
    pf = solve_power_flow(park, s_spec, adm=problem.adm, v0=v)
    if pf.converged and np.all(np.isfinite(x)):
        d = pf.delivered_pu
        mismatch = max(abs(d.real - x[lay.pd]), abs(d.imag - x[lay.qd]))
    else:
        mismatch = float("inf")
    nb = park.n_bus
    lam_p = np.empty(nb)
    lam_q = np.empty(nb)
    lam_p[problem.order] = res.lam_eq[:nb]
    lam_q[problem.order] = res.lam_eq[nb : 2 * nb]
    w = problem.weights
    loss = x[lay.loss]
    terms = (
        float(w.p1 * (x[lay.pd] - problem.p_total_pu) ** 2),
        float(w.p2 * (x[lay.qd] - problem.q_total_pu) ** 2),
        float(w.p3 * loss @ loss),
    )
    return DispatchResult(
        status=res.status,
        message=res.message,
        solver="ipm",
        park_name=park.name,
        s_mva=base,
        request=problem.request,
        weights=w,
        turbine_names=park.turbine_names,
        turbine_buses=park.turbine_bus_names(),
        p_mw=pg * base,
        q_mvar=qg * base,
        v_pu=np.abs(v[park.turbine_bus]),
        p_min_mw=problem.p_min_pu * base,
        p_max_mw=problem.p_max_pu * base,
        q_min_mvar=park.turbine_q_min_pu * base,
        q_max_mvar=park.turbine_q_max_pu * base,
        pcc_p_mw=float(x[lay.pd] * base),
        pcc_q_mvar=float(x[lay.qd] * base),
        objective=res.objective,
        objective_terms=terms,
        line_losses_kw=float(np.sum(loss) * base * 1e3),
        bus_names=park.bus_names,
        bus_v_pu=np.abs(v),
        bus_theta_rad=np.angle(v),
        lam_p_bus=lam_p,
        lam_q_bus=lam_q,
        iterations=res.iterations,
        build_time_s=build_time_s,
        solve_time_s=res.solve_time_s,
        residuals=res.residuals,
        power_flow_mismatch_pu=float(mismatch),
        history=res.history,
    )

"""A reserve for frequency response: the dispatch keeps R MW of headroom below the available power.

The paper's deloaded curves (17)-(23) are what make headroom possible: a turbine set below its
available power Po can rise to Po when the frequency falls. With ``reserve_mw = R`` the dispatch
(1)-(9) gets one more constraint::

    sum_i (Po_i - P_i) >= R        written as   sum_i P_i + s = sum_i Po_i - R,   s >= 0

(a slack s appended to the variable vector, so that the problem keeps equalities and bounds only
and the shared KKT checker applies). The result reports the headroom Po_i - P_i of every turbine
(where the reserve sits) and the reserve's multiplier (what one more MW of reserve costs in the
objective). :class:`ReserveProblem` wraps a :class:`~windcli.dispatch.problem.DispatchProblem`
by composition and is used the same way (its attributes are the wrapped problem's).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from windcli.core.errors import InputError
from windcli.core.types import FloatArray
from windcli.dispatch.problem import DispatchProblem, Request, Weights
from windcli.dispatch.result import DispatchResult
from windcli.dispatch.verdict import Limit
from windcli.network.forms import Pattern
from windcli.network.park import Park
from windcli.optimize.ipm.serial import IPMOptions, solve_ipm
from windcli.resource.availability import Availability


class ReserveProblem:
    """The dispatch problem with sum_i (Po_i - P_i) >= R (module docstring)."""

    def __init__(self, base: DispatchProblem, reserve_mw: float) -> None:
        s = base.park.s_mva
        room_mw = float(np.sum(base.p_max_pu - base.p_min_pu)) * s
        if not (np.isfinite(reserve_mw) and 0.0 <= reserve_mw <= room_mw + 1e-12):
            raise InputError(
                "--reserve-mw",
                "value",
                reserve_mw,
                f"a reserve in [0, {room_mw:.6g}] MW (the turbines' headroom sum(Po - Pmin))",
            )
        self.base = base
        self.reserve_mw = float(reserve_mw)
        self.cap_pu = float(np.sum(base.p_max_pu)) - reserve_mw / s  # sum P_i + slack = cap
        self._slack_max = max(self.cap_pu - float(np.sum(base.p_min_pu)), 0.0)
        self._lo = np.append(base.x_lower, 0.0)
        self._hi = np.append(base.x_upper, self._slack_max)
        self._jac: Pattern | None = None

    def __getattr__(self, name: str) -> Any:  # layout, park, voltage, power_flow, p_max_pu, ...
        return getattr(self.base, name)

    @property
    def slack_index(self) -> int:
        return self.base.n

    @property
    def n(self) -> int:
        return self.base.n + 1

    @property
    def m_eq(self) -> int:
        return self.base.m_eq + 1

    @property
    def m_ineq(self) -> int:
        return 0

    @property
    def x_lower(self) -> FloatArray:
        return self._lo

    @property
    def x_upper(self) -> FloatArray:
        return self._hi

    def _with_slack(self, x: FloatArray) -> FloatArray:
        lay = self.base.layout
        slack = float(np.clip(self.cap_pu - float(np.sum(x[lay.pg])), 0.0, self._slack_max))
        return np.append(x[: self.base.n], slack)

    def initial_point(self) -> FloatArray:
        return self._with_slack(self.base.initial_point())

    def state_from_injections(
        self, pg: FloatArray, qg: FloatArray, x: FloatArray | None = None
    ) -> FloatArray:
        xb = None if x is None else x[: self.base.n]
        return self._with_slack(self.base.state_from_injections(pg, qg, xb))

    def objective(self, x: FloatArray) -> float:
        return self.base.objective(x)

    def gradient(self, x: FloatArray) -> FloatArray:
        return np.append(self.base.gradient(x), 0.0)

    def eq_constraints(self, x: FloatArray) -> FloatArray:
        lay = self.base.layout
        row = float(np.sum(x[lay.pg])) + x[self.slack_index] - self.cap_pu
        return np.append(self.base.eq_constraints(x), row)

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        j = self.base.eq_jacobian(x)
        lay = self.base.layout
        if self._jac is None:
            jc = j.tocoo()
            cols = np.append(np.arange(lay.pg.start, lay.pg.stop), self.slack_index)
            self._jac = Pattern.from_triplets(
                np.concatenate([jc.row, np.full(cols.size, self.base.m_eq)]),
                np.concatenate([jc.col, cols]),
                (self.m_eq, self.n),
            )
            self._ones = np.ones(cols.size)
        return self._jac.matrix(np.concatenate([j.data, self._ones]))

    def ineq_constraints(self, x: FloatArray) -> FloatArray:
        return np.zeros(0)

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return sp.csr_matrix((0, self.n))

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.csr_matrix:
        h = self.base.lagrangian_hessian(x, obj_factor, lam_eq[: self.base.m_eq], lam_ineq)
        # the reserve row is linear: the Hessian gains an empty row and column for the slack
        return sp.csr_matrix(
            (h.data, h.indices, np.append(h.indptr, h.indptr[-1])), shape=(self.n, self.n)
        )


def headroom_mw(problem: ReserveProblem, x: FloatArray) -> FloatArray:
    """Po_i - P_i of every turbine at ``x`` [MW]: where the reserve sits."""
    lay, s = problem.base.layout, problem.base.park.s_mva
    return np.asarray((problem.base.p_max_pu - x[lay.pg]) * s, dtype=float)


def solve_dispatch_with_reserve(
    park: Park,
    request: Request,
    weights: Weights,
    availability: Availability,
    reserve_mw: float,
    options: IPMOptions | None = None,
) -> DispatchResult:
    """The dispatch (1)-(9) with a reserve of ``reserve_mw`` below the available power, by our
    interior point method, verified as :func:`windcli.dispatch.solve.result_from_point` does.

    ``extra`` holds ``reserve_mw``, ``headroom_mw`` (per turbine), ``reserve_total_mw``,
    ``reserve_binding`` and ``reserve_marginal`` (d objective / d R, objective pu per MW).
    """
    from windcli.dispatch.solve import judge, result_from_point

    t0 = time.perf_counter()
    base = DispatchProblem(
        park,
        request,
        weights,
        availability.p_max_mw,
        availability.p_min_mw,
        availability.q_min_mvar,
        availability.q_max_mvar,
    )
    problem = ReserveProblem(base, reserve_mw)
    build = time.perf_counter() - t0
    res = solve_ipm(problem, options)
    x = np.asarray(res.x)
    head = headroom_mw(problem, x)
    # the reserve row c = sum P + s - (sum Po - R): d f*/dR = lam (c_R = -eps means R + eps)
    lam = float(res.lam_eq[-1]) if np.size(res.lam_eq) else 0.0
    binding = bool(res.z_lower[problem.slack_index] > 1e-8) or bool(x[problem.slack_index] <= 1e-9)
    extra = {
        "reserve_mw": float(reserve_mw),
        "reserve_total_mw": float(np.sum(head)),
        "headroom_mw": {n: float(h) for n, h in zip(park.turbine_names, head, strict=True)},
        "reserve_binding": binding,
        "reserve_marginal": lam / park.s_mva,
    }
    tol = (options or IPMOptions()).tol
    result = result_from_point(problem, res, "ipm", build, extra=extra, tol=tol)  # type: ignore[arg-type]
    judged = judge(problem, result, tol)  # type: ignore[arg-type]
    v = judged.verdict
    if v is not None and binding and not v.request_met and not v.infeasible:
        # the reserve row is a constraint, not a bound: name it beside the bounds it competes with
        lim = Limit("reserve", "the park", float(reserve_mw), abs(lam) / park.s_mva)
        ranked = tuple(sorted((*v.limits, lim), key=lambda x: -(x.marginal or 0.0)))
        judged = dataclasses.replace(judged, verdict=dataclasses.replace(v, limits=ranked))
    return judged

"""Branch-flow (DistFlow) second-order cone relaxation of the dispatch: a certified lower bound.

For a radial park (a tree), Baran & Wu's branch-flow model with the angle-free relaxation of
Farivar & Low writes, per branch k from bus f to bus t with series impedance r + jx and total
charging b (half at each end):

    v_t = v_f - 2 (r P_k + x Q_k) + (r^2 + x^2) l_k              (voltage drop)
    P_k^2 + Q_k^2 <= v_f l_k                                     (relaxed: == in the AC model)
    p_i = sum_{k out of i} P_k - sum_{k into i} (P_k - r l_k)          (bus balances)
    q_i = sum_{k out of i} Q_k - sum_{k into i} (Q_k - x l_k) - v_i sum_{k at i} b_k / 2

with v = |V|^2, l = |I_series|^2, (P_k, Q_k) the power entering the series element at the from
end, and p_i + j q_i the turbine injections at bus i (at the grid bus: -(P_d + j Q_d)). The line
loss of (1) is L_k = r_k l_k, so eq. (1) stays convex:

    p1 (P_d - P_total)^2 + p2 (Q_d - Q_total)^2 + p3 sum_lines (r_k l_k)^2

Every AC-feasible dispatch is feasible here, so the optimum is a lower bound on the global optimum
of (1)-(9) (the angle limits (9) are dropped; on a tree the angles follow from the flows). Where
the cone constraints are tight at the optimum the relaxation is exact; their slack per branch,
expressed as the fictitious loss r (l - (P^2 + Q^2)/v_f), says how far it is from exact.

Solved with cvxpy + Clarabel, objective scaled like our IPM's (:mod:`windcli.optimize.scaling`).

References: M. E. Baran, F. F. Wu, IEEE Trans. Power Delivery 4(2), 1989; M. Farivar, S. H. Low,
"Branch flow model: relaxations and convexification", IEEE Trans. Power Syst. 28(3), 2013.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from windcli.core.status import TERMINATION_MESSAGES, SolverStatus
from windcli.core.types import FloatArray
from windcli.dispatch.problem import DispatchProblem
from windcli.network.park import Park
from windcli.optimize.scaling import compute_scaling

#: a branch counts as exact when its fictitious active and reactive losses are below this
#: [kW, kVAr] (transformers have r = 0 but can still absorb fictitious reactive power)
EXACT_TOL_KW = 1e-3


@dataclass(frozen=True)
class RelaxationResult:
    """Solution of the SOCP relaxation, in the park's units (MW, MVAr, pu)."""

    status: SolverStatus
    message: str
    bound: float  #: optimal value of the relaxation = lower bound on eq. (1) [pu^2]
    p_mw: FloatArray
    q_mvar: FloatArray
    v_pu: FloatArray  #: sqrt(v) per bus
    pcc_p_mw: float
    pcc_q_mvar: float
    branch_names: tuple[str, ...]
    fictitious_loss_kw: FloatArray  #: r (l - (P^2 + Q^2)/v_f) per branch: 0 where exact
    fictitious_q_kvar: FloatArray  #: x (l - (P^2 + Q^2)/v_f) per branch: 0 where exact
    cone_slack_rel: FloatArray  #: (v_f l - P^2 - Q^2) / (v_f l) per branch
    build_time_s: float
    solve_time_s: float

    @property
    def success(self) -> bool:
        return self.status.success

    @property
    def exact(self) -> bool:
        return bool(
            np.all(self.fictitious_loss_kw <= EXACT_TOL_KW)
            and np.all(np.abs(self.fictitious_q_kvar) <= EXACT_TOL_KW)
        )


def is_radial(park: Park | DispatchProblem) -> bool:
    """A tree: the branch-flow relaxation's networks (``park``, or a problem's park)."""
    if isinstance(park, DispatchProblem):
        park = park.park
    return park.n_branch == park.n_bus - 1  # connected (checked on loading) and a tree


def solve_relaxation(
    problem: DispatchProblem, tol: float = 1e-10, max_iter: int = 500
) -> RelaxationResult:
    """Solve the DistFlow SOCP relaxation of ``problem`` (a radial park); ``tol`` and
    ``max_iter`` are Clarabel's (gap and feasibility tolerances, iteration limit per pass)."""
    import cvxpy as cp

    park = problem.park
    t0 = time.perf_counter()
    nb, nl, ng = park.n_bus, park.n_branch, park.n_turbine
    empty = _empty(problem)
    if not is_radial(problem):
        return empty(
            SolverStatus.NUMERICAL_FAILURE,
            "The branch-flow relaxation needs a radial network (a tree); this park is meshed.",
            t0,
        )
    if np.any(park.branch_tap != 1.0) or np.any(park.branch_shift_rad != 0.0):
        return empty(
            SolverStatus.NUMERICAL_FAILURE,
            "The branch-flow relaxation here handles nominal-ratio branches only.",
            t0,
        )
    sf = compute_scaling(problem, problem.initial_point()).objective
    f, t = park.branch_from, park.branch_to
    r, x, b = park.branch_r_pu, park.branch_x_pu, park.branch_b_pu
    P = cp.Variable(nl)
    Q = cp.Variable(nl)
    ell = cp.Variable(nl, nonneg=True)
    v = cp.Variable(nb)
    pg = cp.Variable(ng)
    qg = cp.Variable(ng)
    pd = cp.Variable()
    qd = cp.Variable()
    import scipy.sparse as sp

    cf = sp.csr_matrix((np.ones(nl), (np.arange(nl), f)), shape=(nl, nb))
    ct = sp.csr_matrix((np.ones(nl), (np.arange(nl), t)), shape=(nl, nb))
    cg = sp.csr_matrix((np.ones(ng), (park.turbine_bus, np.arange(ng))), shape=(nb, ng))
    e_grid = np.zeros(nb)
    e_grid[park.grid_bus] = 1.0
    b_bus = np.asarray(cf.T @ (b / 2) + ct.T @ (b / 2))
    p_inj = cg @ pg - e_grid * pd
    q_inj = cg @ qg - e_grid * qd
    cons = [
        ct @ v
        == cf @ v - 2 * (cp.multiply(r, P) + cp.multiply(x, Q)) + cp.multiply(r**2 + x**2, ell),
        p_inj == cf.T @ P - ct.T @ (P - cp.multiply(r, ell)),
        q_inj == cf.T @ Q - ct.T @ (Q - cp.multiply(x, ell)) - cp.multiply(b_bus, v),
        # P^2 + Q^2 <= v_f l  as the rotated cone ||(2P, 2Q, v_f - l)|| <= v_f + l
        cp.SOC(cf @ v + ell, cp.vstack([2 * P, 2 * Q, cf @ v - ell])),
        pg >= problem.p_min_pu,
        pg <= problem.p_max_pu,
        qg >= problem.q_min_pu,
        qg <= problem.q_max_pu,
        v[park.grid_bus] == park.grid_v_pu**2,
    ]
    free = problem.free
    cons += [v[free] >= park.v_min_pu**2, v[free] <= park.v_max_pu**2]
    w = problem.weights
    lines = problem.lines
    loss = cp.multiply(r[lines], ell[lines])
    objective = (
        w.p1 * cp.square(pd - problem.p_total_pu)
        + w.p2 * cp.square(qd - problem.q_total_pu)
        + w.p3 * cp.sum_squares(loss)
    )
    scale = cp.Parameter(nonneg=True, value=sf)
    variables = [P, Q, ell, v, pg, qg, pd, qd]
    prob = cp.Problem(cp.Minimize(scale * objective), cons)
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    try:
        # Two passes: the first finds the order of magnitude of the optimum; the second solves
        # with the objective scaled to ~1 there, so that Clarabel's relative tolerances resolve
        # the loss term (~1e-7 pu^2 in the paper's case b) instead of the whole objective.
        first: tuple[str, float, list[np.ndarray | None]] | None = None
        for attempt in range(2):
            try:
                with warnings.catch_warnings():  # "may be inaccurate": the status says it
                    warnings.simplefilter("ignore")
                    prob.solve(
                        solver=cp.CLARABEL,
                        tol_gap_abs=tol,
                        tol_gap_rel=tol,
                        tol_feas=tol,
                        max_iter=max_iter,
                    )
            except cp.error.SolverError:
                if first is None:
                    raise
                prob_status, prob_value = first[0], first[1]  # keep the first pass
                for var, val in zip(variables, first[2], strict=True):
                    var.value = val
                used_scale = sf
                break
            prob_status = prob.status
            prob_value = float(prob.value) if prob.value is not None else float("nan")
            used_scale = _value(scale)
            if attempt == 1 or prob_status not in ("optimal", "optimal_inaccurate"):
                break
            value = prob_value / _value(scale)
            target = float(np.clip(1.0 / value, sf, 1e3 * sf)) if value > 0 else sf
            if abs(np.log10(target / _value(scale))) < 1:
                break  # already well scaled
            first = (prob_status, prob_value, [var.value for var in variables])
            scale.value = target
    except cp.error.SolverError as exc:
        return empty(SolverStatus.NUMERICAL_FAILURE, f"Clarabel failed: {exc}", t0)
    solve = time.perf_counter() - t1
    status = _STATUS.get(prob_status, SolverStatus.NUMERICAL_FAILURE)
    if status is not SolverStatus.OPTIMAL or pg.value is None:
        return empty(status, f"The relaxation is {prob_status} (Clarabel).", t0)
    base = park.s_mva
    pv, qv, lv, vv = (np.asarray(a.value, dtype=float) for a in (P, Q, ell, v))
    vf = vv[f]
    with np.errstate(divide="ignore", invalid="ignore"):
        exact_l = (pv**2 + qv**2) / vf
        slack_rel = np.where(vf * lv > 0, (vf * lv - pv**2 - qv**2) / (vf * lv), 0.0)
    note = " (Clarabel: optimal_inaccurate)" if prob_status == "optimal_inaccurate" else ""
    return RelaxationResult(
        status=status,
        message=TERMINATION_MESSAGES[status] + note,
        bound=prob_value / used_scale,
        p_mw=np.asarray(pg.value, dtype=float) * base,
        q_mvar=np.asarray(qg.value, dtype=float) * base,
        v_pu=np.sqrt(np.maximum(vv, 0.0)),
        pcc_p_mw=_value(pd) * base,
        pcc_q_mvar=_value(qd) * base,
        branch_names=park.branch_names,
        fictitious_loss_kw=np.maximum(r * (lv - exact_l), 0.0) * base * 1e3,
        fictitious_q_kvar=x * np.maximum(lv - exact_l, 0.0) * base * 1e3,
        cone_slack_rel=np.maximum(slack_rel, 0.0),
        build_time_s=build,
        solve_time_s=solve,
    )


_STATUS = {
    "optimal": SolverStatus.OPTIMAL,
    "optimal_inaccurate": SolverStatus.OPTIMAL,
    "infeasible": SolverStatus.INFEASIBLE,
    "infeasible_inaccurate": SolverStatus.INFEASIBLE,
    "unbounded": SolverStatus.UNBOUNDED,
    "unbounded_inaccurate": SolverStatus.UNBOUNDED,
    "user_limit": SolverStatus.ITERATION_LIMIT,
}


def _value(expr: Any) -> float:
    """A scalar cvxpy variable's or parameter's value as a float."""
    return float(np.asarray(expr.value, dtype=float))


def _empty(problem: DispatchProblem) -> Callable[[SolverStatus, str, float], RelaxationResult]:
    park = problem.park

    def make(status: SolverStatus, message: str, t0: float) -> RelaxationResult:
        nan_t = np.full(park.n_turbine, np.nan)
        return RelaxationResult(
            status=status,
            message=message,
            bound=float("nan"),
            p_mw=nan_t,
            q_mvar=nan_t.copy(),
            v_pu=np.full(park.n_bus, np.nan),
            pcc_p_mw=float("nan"),
            pcc_q_mvar=float("nan"),
            branch_names=park.branch_names,
            fictitious_loss_kw=np.full(park.n_branch, np.nan),
            fictitious_q_kvar=np.full(park.n_branch, np.nan),
            cone_slack_rel=np.full(park.n_branch, np.nan),
            build_time_s=time.perf_counter() - t0,
            solve_time_s=0.0,
        )

    return make

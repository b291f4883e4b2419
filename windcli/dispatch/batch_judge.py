"""The independent checks and the verdict of many dispatch steps at once (the sweep's hot path).

Every step of a sweep is checked as a single ``windcli dispatch`` is (docs/verdict.md): the AC
power flow at the dispatched injections must reproduce the optimiser's PCC P and Q, the shared
KKT checker (windcli/optimize/kkt.py) must find the point stationary, and the verdict names the
limits that stop the request, ranked by their multipliers. Serially that is
:func:`~windcli.dispatch.solve.result_from_outcome` then :func:`~windcli.dispatch.solve.judge`
per step, ~4-5 ms on the paper park: more than a batched solve of the step costs.
:func:`judge_batch` returns the same :class:`~windcli.dispatch.result.DispatchResult` per step
with the numerics done for all steps together:

* the verifying power flows (from each optimiser's voltages) and the power flows of the
  checker's scaling point (:meth:`~windcli.dispatch.problem.DispatchProblem.initial_point`, from
  a flat start) as :func:`~windcli.network.powerflow.solve_power_flow_batch`: per-step Newton
  iterations and stopping, shared linear solves;
* the equality residuals, Jacobians and gradients of eqs. (1)-(5) evaluated for all steps with
  the same term sums (np.bincount in the same order, so bit for bit those of the problem);
* the shared KKT check as :func:`~windcli.optimize.kkt.check_kkt_batch`: each step's active
  sets (``active_tol_for(tol)``, a fixed variable's single free-sign column), its least squares
  and its measures, with the factorisations shared;
* the verdict's active limits found for all steps at once (elementwise masks); the Limit,
  Verdict and DispatchResult objects are then made in a Python loop (no loop over turbines).

Nothing is judged differently: the status rule, the messages and the verdict are those of
:func:`~windcli.dispatch.solve.judge` (tests/test_batch_judge.py holds every field of every
step to the serial path).

Scope: plain :class:`~windcli.dispatch.problem.DispatchProblem` of an infinite-bus park (what
the sweep builds), a solver point with no ``pcc_pu`` override. Any other step (a control mode's
:class:`~windcli.dispatch.variants.modes.ModeProblem`, a problem with inequalities, a Thevenin
grid, an
outcome without a point or with non-finite entries, a relaxation's own PCC) goes through the
serial path, one step at a time, and gets exactly what the serial path gives.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from windcli.core.status import TERMINATION_MESSAGES, SolverStatus
from windcli.core.types import FloatArray
from windcli.dispatch.problem import DispatchProblem, PreparedPark
from windcli.dispatch.result import DispatchResult
from windcli.dispatch.solve import (
    _residuals_from_kkt,
    check_tolerances,
    judge,
    result_from_outcome,
)
from windcli.dispatch.solvers.base import SolverOutcome
from windcli.dispatch.verdict import (
    ACTIVE_TOL,
    MARGINAL_FLOOR,
    MET_TOL_MVAR,
    MET_TOL_MW,
    Limit,
    assess,
    infeasibility_marginals,
)
from windcli.network.powerflow import solve_power_flow_batch
from windcli.optimize.kkt import KKTBatch, active_tol_for, check_kkt_batch
from windcli.optimize.scaling import SCALE_MAX, SCALE_MIN

#: steps checked together at most; above LARGE_N variables fewer: the static-order LU's slot
#: arrays of a few hundred steps of a large park already leave the cache (measured at 40
#: turbines: 512 steps per batch cost more per step than 256)
BATCH_MAX = 1024
LARGE_N, LARGE_BATCH_MAX = 100, 256

_INFEASIBLE = (SolverStatus.LOCALLY_INFEASIBLE, SolverStatus.INFEASIBLE)


def judge_batch(
    problems: Sequence[DispatchProblem],
    outcomes: Sequence[SolverOutcome],
    solver_name: str,
    build_time_s: float | Sequence[float],
    tol: float,
    met_tol_mw: float = MET_TOL_MW,
    met_tol_mvar: float = MET_TOL_MVAR,
    *,
    initial_points: FloatArray | None = None,
) -> list[DispatchResult]:
    """The verified, judged result of every step: what
    ``judge(p, result_from_outcome(p, o, solver_name, build, tol), tol, met_tol_mw,
    met_tol_mvar)`` gives for each (problem, outcome), with the checks done in batches.

    Parameters
    ----------
    problems : sequence of DispatchProblem
        One per step, made by ``prepared.problem(...)`` of one
        :class:`~windcli.dispatch.problem.PreparedPark` (steps of several prepared parks are
        grouped by park).
    outcomes : sequence of SolverOutcome
        The solver's outcome of each step (same order).
    solver_name : str
        The solver's registered name (where an outcome does not name itself).
    build_time_s : float or sequence of float
        The problem build time, one for all steps or one per step [s].
    tol : float
        The solver's tolerance: the KKT check's tolerance (:func:`check_tolerances`) and its
        active-bound tolerance (:func:`~windcli.optimize.kkt.active_tol_for`), as
        :func:`~windcli.dispatch.solve.solve_dispatch` passes it.
    met_tol_mw, met_tol_mvar : float
        The verdict's tolerances [MW, MVAr].
    initial_points : array, shape (steps, n), optional
        Each problem's initial point, where the KKT check takes its scaling
        (:func:`~windcli.optimize.scaling.compute_scaling` at ``problem.initial_point()``):
        what :func:`~windcli.dispatch.batch.solve_dispatch_batch_starts` returns with the
        outcomes (the batched IPM's start, the serial point to ~1e-14), so that a sweep runs
        that power flow once. Computed here (a batched power flow, also the serial point to
        rounding) when not given.

    Steps outside the batched scope (module docstring) take the serial path.
    """
    if len(problems) != len(outcomes):
        raise ValueError(f"{len(problems)} problems but {len(outcomes)} outcomes")
    n_step = len(problems)
    if initial_points is not None:
        initial_points = np.asarray(initial_points, dtype=float)
        if initial_points.shape[0] != n_step:
            raise ValueError(f"{n_step} steps but {initial_points.shape[0]} initial points")
    if isinstance(build_time_s, (int, float)):
        builds = [float(build_time_s)] * n_step
    else:
        builds = [float(b) for b in build_time_s]
        if len(builds) != n_step:
            raise ValueError(f"{n_step} steps but {len(builds)} build times")
    out: list[DispatchResult | None] = [None] * n_step
    groups: dict[int, list[int]] = {}
    serial: list[int] = []
    for k, (problem, outcome) in enumerate(zip(problems, outcomes, strict=True)):
        if _batchable(problem, outcome):
            groups.setdefault(id(problem.prepared), []).append(k)
        else:
            serial.append(k)
    for key, idx in list(groups.items()):  # a point with a non-finite entry: the serial path
        finite = np.all(np.isfinite(np.array([outcomes[k].x for k in idx], dtype=float)), axis=1)
        serial.extend(k for k, ok in zip(idx, finite.tolist(), strict=True) if not ok)
        groups[key] = [k for k, ok in zip(idx, finite.tolist(), strict=True) if ok]
    for k in sorted(serial):
        problem, outcome = problems[k], outcomes[k]
        out[k] = judge(
            problem,
            result_from_outcome(problem, outcome, solver_name, builds[k], tol),
            tol,
            met_tol_mw,
            met_tol_mvar,
        )
    for idx in groups.values():
        if not idx:
            continue
        size = BATCH_MAX if problems[idx[0]].n <= LARGE_N else LARGE_BATCH_MAX
        for start in range(0, len(idx), size):
            part = idx[start : start + size]
            results = _judge_group(
                [problems[k] for k in part],
                [outcomes[k] for k in part],
                solver_name,
                [builds[k] for k in part],
                tol,
                met_tol_mw,
                met_tol_mvar,
                None if initial_points is None else initial_points[part],
            )
            for k, res in zip(part, results, strict=True):
                out[k] = res
    return [r for r in out if r is not None]


def _batchable(problem: Any, outcome: SolverOutcome) -> bool:
    """Whether a step is in the batched scope (module docstring; its point's entries are checked
    for being finite per group)."""
    if type(problem) is not DispatchProblem or problem.prepared.thevenin or problem.m_ineq:
        return False
    if outcome.x is None or outcome.pcc_pu is not None:
        return False
    return np.shape(outcome.x) == (problem.prepared.layout.n,)


# ---- eqs. (1)-(5) of many problems of one prepared park (DispatchProblem, row by row)
def _polar(pp: PreparedPark, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """|V| and angle of every bus per step (DispatchProblem._polar)."""
    lay, park = pp.layout, pp.park
    n_step, nb = x.shape[0], pp.net.n_bus
    vm = np.empty((n_step, nb))
    va = np.empty((n_step, nb))
    vm[:, pp.free], va[:, pp.free] = x[:, lay.vm], x[:, lay.va]
    vm[:, pp.slack], va[:, pp.slack] = park.grid_v_pu, park.grid_theta_rad
    return vm, va


def _eq_constraints(pp: PreparedPark, x: FloatArray) -> FloatArray:
    """DispatchProblem.eq_constraints per step."""
    lay = pp.layout
    vm, va = _polar(pp, x)
    s = pp.sbus.value(vm, va)[:, pp.order]
    gp = s.real - (pp.cg @ x[:, lay.pg].T).T
    gq = s.imag - (pp.cg @ x[:, lay.qg].T).T
    gp[:, -1] += x[:, lay.pd]
    gq[:, -1] += x[:, lay.qd]
    gl = x[:, lay.loss] - pp.loss.value(vm, va).real
    return np.concatenate([gp, gq, gl], axis=1)


def _jacobian_data(pp: PreparedPark, x: FloatArray) -> FloatArray:
    """DispatchProblem.eq_jacobian's CSR data per step (the pattern is ``pp._jac``'s)."""
    vm, va = _polar(pp, x)
    s_th, s_vm = pp.sbus.jacobian_values(vm, va)
    l_th, l_vm = pp.loss.jacobian_values(vm, va)
    s_th, s_vm = s_th[:, pp._s_keep], s_vm[:, pp._s_keep]
    l_th, l_vm = l_th[:, pp._l_keep], l_vm[:, pp._l_keep]
    const = np.broadcast_to(pp._jac_const, (x.shape[0], pp._jac_const.size))
    values = np.concatenate(
        [s_th.real, s_vm.real, s_th.imag, s_vm.imag, -l_th.real, -l_vm.real, const], axis=1
    )
    return pp._jac.data(values)


def _gradient(pp: PreparedPark, x: FloatArray, w: FloatArray, total: FloatArray) -> FloatArray:
    """DispatchProblem.gradient per step; ``w`` (steps, 3) the weights, ``total`` (steps, 2) the
    requested P, Q [pu]."""
    lay = pp.layout
    g = np.zeros_like(x)
    g[:, lay.pd] = 2.0 * w[:, 0] * (x[:, lay.pd] - total[:, 0])
    g[:, lay.qd] = 2.0 * w[:, 1] * (x[:, lay.qd] - total[:, 1])
    g[:, lay.loss] = 2.0 * w[:, 2, None] * x[:, lay.loss]
    return g


def _injections(pp: PreparedPark, pg: FloatArray, qg: FloatArray) -> npt.NDArray[np.complex128]:
    """Each bus's specified injection per step (turbines summed per bus, in turbine order)."""
    s_spec = np.zeros((pg.shape[0], pp.net.n_bus), dtype=complex)
    np.add.at(s_spec, (slice(None), pp.park.turbine_bus), pg + 1j * qg)  # type: ignore[arg-type]
    return s_spec


def _initial_points(pp: PreparedPark, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """DispatchProblem.initial_point per step: turbines mid-range, the network from a power flow
    (flat start) at those injections, or flat where it does not converge."""
    lay = pp.layout
    x = np.zeros_like(lo)
    pg = 0.5 * (lo[:, lay.pg] + hi[:, lay.pg])
    qg = 0.5 * (lo[:, lay.qg] + hi[:, lay.qg])
    x[:, lay.pg], x[:, lay.qg] = pg, qg
    pf = solve_power_flow_batch(pp.power_flow, _injections(pp, pg, qg))
    ok = pf.converged[:, None]
    x[:, lay.va] = np.where(ok, pf.theta_rad[:, pp.free], 0.0)
    x[:, lay.vm] = np.where(ok, pf.v_pu[:, pp.free], 1.0)
    vm, va = _polar(pp, x)
    s = pp.sbus.value(vm, va)
    x[:, lay.pd] = -s[:, pp.slack].real
    x[:, lay.qd] = -s[:, pp.slack].imag
    x[:, lay.loss] = pp.loss.value(vm, va).real
    return x


def _row_max(pp: PreparedPark, data: FloatArray) -> FloatArray:
    """scaling.row_max of each step's Jacobian (largest |entry| per row, 0 for an empty row)."""
    indptr = pp._jac.indptr
    out = np.zeros((data.shape[0], indptr.size - 1))
    nonempty = np.diff(indptr) > 0
    if data.shape[1]:
        out[:, nonempty] = np.maximum.reduceat(np.abs(data), indptr[:-1][nonempty], axis=1)
    return out


def _scaling(
    pp: PreparedPark,
    lo: FloatArray,
    hi: FloatArray,
    w: FloatArray,
    total: FloatArray,
    x0: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """compute_scaling(problem, problem.initial_point()) per step: the objective factor and
    the equality row factors the shared checker uses (``x0``: the initial points, when
    known)."""
    if x0 is None:
        x0 = _initial_points(pp, lo, hi)
    g0 = _gradient(pp, x0, w, total)
    gmax = np.max(np.abs(g0), axis=1) if g0.shape[1] else np.ones(x0.shape[0])
    obj = np.clip(1.0 / np.maximum(gmax, 1e-300), SCALE_MIN, SCALE_MAX)
    rows = _row_max(pp, _jacobian_data(pp, x0))
    eq = np.clip(1.0 / np.maximum(rows, 1e-300), SCALE_MIN, SCALE_MAX)
    return obj, eq


# ---- the verdict's active limits of many steps (verdict.active_limits, vectorised)
class _LimitSlots:
    """Every bound the verdict can name, in the order of verdict.active_limits: per segment
    (angle, V, P, Q) the lower bounds then the upper bounds, each in variable order."""

    def __init__(self, pp: PreparedPark) -> None:
        park, lay = pp.park, pp.layout
        base = park.s_mva
        bus_of_free = [park.bus_names[k] for k in pp.free]
        var: list[npt.NDArray[np.int64]] = []
        upper: list[npt.NDArray[np.bool_]] = []
        unit: list[FloatArray] = []
        kind: list[str] = []
        where: list[str] = []
        for sl, kind_lo, kind_hi, names, u in (
            (lay.va, "angle", "angle", bus_of_free, 1.0),
            (lay.vm, "v_min", "v_max", bus_of_free, 1.0),
            (lay.pg, "p_min", "p_max", park.turbine_names, base),
            (lay.qg, "q_min", "q_max", park.turbine_names, base),
        ):
            idx = np.arange(sl.start, sl.stop)
            for side, k in ((False, kind_lo), (True, kind_hi)):
                var.append(idx)
                upper.append(np.full(idx.size, side))
                kind.extend([k] * idx.size)
                where.extend(names)
                unit.append(np.full(idx.size, u))
        self.var = np.concatenate(var)
        self.upper = np.concatenate(upper)
        self.kind = kind
        self.where = list(where)
        self.unit = np.concatenate(unit)

    def masks(
        self, x: FloatArray, lo: FloatArray, hi: FloatArray
    ) -> tuple[npt.NDArray[np.bool_], FloatArray]:
        """Which slots are active per step, and each slot's bound in its unit."""
        v, unit, up = self.var, self.unit, self.upper
        xs, los, his = x[:, v], lo[:, v], hi[:, v]
        fixed = his - los <= ACTIVE_TOL / unit
        with np.errstate(invalid="ignore"):
            at_lo = ~fixed & np.isfinite(los) & ((xs - los) * unit <= ACTIVE_TOL)
            at_hi = ~fixed & np.isfinite(his) & ((his - xs) * unit <= ACTIVE_TOL)
        active = np.where(up, at_hi, at_lo)
        bound = np.where(up, his, los) * unit
        return active, bound


def _judge_group(
    problems: list[DispatchProblem],
    outcomes: list[SolverOutcome],
    solver_name: str,
    builds: list[float],
    tol: float,
    met_tol_mw: float,
    met_tol_mvar: float,
    x0: FloatArray | None = None,
) -> list[DispatchResult]:
    """:func:`judge_batch` for steps of one prepared park, all in the batched scope (``x0``:
    their initial points, when known)."""
    pp = problems[0].prepared
    park, lay = pp.park, pp.layout
    base = park.s_mva
    n_step = len(problems)
    x = np.array([np.asarray(o.x, dtype=float) for o in outcomes])
    lo = np.array([p.x_lower for p in problems])
    hi = np.array([p.x_upper for p in problems])
    w = np.array([p.weights.as_tuple() for p in problems])
    total = np.array([(p.p_total_pu, p.q_total_pu) for p in problems])
    # result_from_point: a variable whose bounds coincide is its bound
    fixed = lo == hi
    x = np.where(fixed, lo, x)
    # the verifying power flow from the optimiser's voltages
    vm, va = _polar(pp, x)
    v = vm * np.exp(1j * va)
    pg, qg = x[:, lay.pg], x[:, lay.qg]
    pd, qd = x[:, lay.pd], x[:, lay.qd]
    pf = solve_power_flow_batch(pp.power_flow, _injections(pp, pg, qg), v0=v)
    d = pf.delivered_pu
    mismatch = np.where(pf.converged, np.maximum(np.abs(d.real - pd), np.abs(d.imag - qd)), np.inf)
    # the shared KKT checker
    sf, cs = _scaling(pp, lo, hi, w, total, x0)
    g_unscaled = _gradient(pp, x, w, total)
    kkt: KKTBatch = check_kkt_batch(
        x,
        lo,
        hi,
        _eq_constraints(pp, x),
        g_unscaled,
        pp._jac.indptr,
        pp._jac.indices,
        _jacobian_data(pp, x),
        sf,
        cs,
        active_tol=active_tol_for(tol),
    )
    # the park's view (result_from_point), all steps at once
    nb = pp.net.n_bus
    lam = np.array(
        [
            np.zeros(p.m_eq) if o.lam_eq is None else np.asarray(o.lam_eq, float)
            for p, o in zip(problems, outcomes, strict=True)
        ]
    )
    no_lam = ~np.any(lam, axis=1)
    lam[no_lam] = kkt.lam_eq[no_lam]
    lam_p = np.empty((n_step, nb))
    lam_q = np.empty((n_step, nb))
    lam_p[:, pp.order] = lam[:, :nb]
    lam_q[:, pp.order] = lam[:, nb : 2 * nb]
    loss = x[:, lay.loss]
    terms_p = w[:, 0] * (pd - total[:, 0]) ** 2
    terms_q = w[:, 1] * (qd - total[:, 1]) ** 2
    losses_kw = np.sum(loss, axis=1) * base * 1e3
    bus_v, bus_th = np.abs(v), np.angle(v)
    tv = bus_v[:, park.turbine_bus]
    p_mw, q_mvar = pg * base, qg * base
    p_lim = lo[:, lay.pg] * base, hi[:, lay.pg] * base
    q_lim = lo[:, lay.qg] * base, hi[:, lay.qg] * base
    worst = kkt.worst
    # the verdict's marginals (objective_marginals) and active limits, all steps at once
    floor = MARGINAL_FLOOR * np.max(np.abs(g_unscaled), axis=1, initial=0.0)
    zl = np.where(np.abs(kkt.z_lower) > floor[:, None], kkt.z_lower, 0.0)
    zu = np.where(np.abs(kkt.z_upper) > floor[:, None], kkt.z_upper, 0.0)
    slots = _LimitSlots(pp)
    active, bound = slots.masks(x, lo, hi)
    marg = np.where(slots.upper, zu[:, slots.var], zl[:, slots.var])
    tols = check_tolerances(tol, base, met_tol_mw, met_tol_mvar)
    nan = float("nan")
    turbine_buses = park.turbine_bus_names()
    out = []
    for k, (problem, outcome) in enumerate(zip(problems, outcomes, strict=True)):
        name = outcome.name or solver_name
        status = outcome.status
        message = outcome.message or TERMINATION_MESSAGES[status]
        report = kkt.report(k)
        if status is SolverStatus.OPTIMAL:  # judge: the status follows the independent checks
            failed = []
            wk = float(worst[k])
            if not wk <= tols["kkt"]:
                failed.append(f"shared KKT check {wk:.1e} (tolerance {tols['kkt']:.0e})")
            mk = float(mismatch[k])
            if not mk <= tols["power_flow_pu"]:
                what = (
                    f"{mk:.1e} pu" if np.isfinite(mk) else "not available (no converged power flow)"
                )
                failed.append(
                    f"power-flow check of the PCC {what} (tolerance {tols['power_flow_pu']:.0e} pu)"
                )
            if failed:
                status = SolverStatus.INACCURATE
                message = (
                    f"{name} reports convergence, but the independent checks contradict it: "
                    + "; ".join(failed)
                    + ". Tighten --tol, or compare solvers (windcli compare)."
                )
        ok = status is SolverStatus.OPTIMAL
        infeasible = status in _INFEASIBLE
        limits: list[Limit] = []
        if ok or infeasible:
            if ok:
                m_k = marg[k]
            else:
                zli, zui = infeasibility_marginals(problem, x[k])
                m_k = np.where(slots.upper, zui[slots.var], zli[slots.var])
            idx = np.flatnonzero(active[k])
            marginal = m_k[idx]
            limits = [
                Limit(slots.kind[i], slots.where[i], b, z if fin else None)
                for i, b, z, fin in zip(
                    idx.tolist(),
                    bound[k, idx].tolist(),
                    marginal.tolist(),
                    np.isfinite(marginal).tolist(),
                    strict=True,
                )
            ]
        pcc_p, pcc_q = float(pd[k] * base), float(qd[k] * base)
        verdict = assess(
            pcc_p_mw=pcc_p if ok else nan,
            pcc_q_mvar=pcc_q if ok else nan,
            request_p_mw=problem.request.p_mw,
            request_q_mvar=problem.request.q_mvar,
            control=None,
            active=limits,
            met_tol_mw=met_tol_mw,
            met_tol_mvar=met_tol_mvar,
            loss_weight=problem.weights.p3 > 0,
            infeasible=infeasible,
            n_running=int(np.count_nonzero(problem.running)),
        )
        residuals = outcome.residuals if outcome.residuals is not None else None
        if residuals is None:
            residuals = _residuals_from_kkt(report)
        terms = (float(terms_p[k]), float(terms_q[k]), float(w[k, 2] * loss[k] @ loss[k]))
        out.append(
            DispatchResult(
                status=status,
                message=message,
                solver=name,
                park_name=park.name,
                s_mva=base,
                request=problem.request,
                weights=problem.weights,
                turbine_names=park.turbine_names,
                turbine_buses=turbine_buses,
                p_mw=p_mw[k],
                q_mvar=q_mvar[k],
                v_pu=tv[k],
                p_min_mw=p_lim[0][k],
                p_max_mw=p_lim[1][k],
                q_min_mvar=q_lim[0][k],
                q_max_mvar=q_lim[1][k],
                pcc_p_mw=pcc_p,
                pcc_q_mvar=pcc_q,
                objective=float(outcome.objective),
                objective_terms=terms,
                line_losses_kw=float(losses_kw[k]),
                bus_names=park.bus_names,
                bus_v_pu=bus_v[k],
                bus_theta_rad=bus_th[k],
                lam_p_bus=lam_p[k],
                lam_q_bus=lam_q[k],
                iterations=int(outcome.iterations),
                build_time_s=builds[k] + outcome.setup_time_s,
                solve_time_s=float(outcome.solve_time_s),
                residuals=residuals,
                power_flow_mismatch_pu=float(mismatch[k]),
                history=tuple(outcome.history or ()),
                kkt=report,
                extra=dict(outcome.extra),
                verdict=verdict,
                running=problem.running,
                check_tolerances=dict(tols),
                x=x[k].copy(),  # its own: a warm start may hand it to a solver
            )
        )
    return out

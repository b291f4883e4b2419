"""More than one start for the ``ipm`` solver: keep the best optimum, say how far apart they were.

The dispatch (1)-(9) is nonconvex: on large arrays the IPM's first answer can be a local
optimum (issue 20 item 6). :func:`best_of_starts` solves the problem again from other starts and
keeps the optimal answer of least objective (eq. (1)); ``extra["starts"]`` of the outcome
reports every start's name, status, objective and iterations and the spread of the optima
(docs/ipm.md, "More than one start"). The starts, in this order after the cold one (turbines
mid-range, :meth:`DispatchProblem.initial_point`):

1. ``share``: every turbine at the request's share of its Po (P clipped into [Pmin, Po]) and
   the request's Q split evenly (clipped into the Q box): the point an operator's flat
   set-point would give;
2. ``relaxation``: the injections of the branch-flow SOCP relaxation
   (windcli/dispatch/relaxation.py) where it applies (a radial park; not the ROWP, whose two
   substation transformers in parallel make it meshed);
3. ``random-q-K``: P at the request's share, each turbine's Q drawn uniformly from its box
   (seed K, so the runs repeat): the optima measured apart on the ROWP below sum Pmin differ in
   which turbines sit at +Qmax and which at -Qmax, and random signs sample that choice.

Every start's network state is the power flow at its injections
(:meth:`DispatchProblem.state_from_injections`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from windcli.core.status import SolverStatus
from windcli.core.types import FloatArray

if TYPE_CHECKING:  # pragma: no cover
    from windcli.dispatch.variants.variant import DispatchLike
    from windcli.optimize.ipm.interface import IPMResult


def _share_injections(problem: Any) -> tuple[FloatArray, FloatArray]:
    """(pg, qg) [pu]: the request's share of each turbine's Po, its Q split evenly, clipped."""
    p_max, p_min = np.asarray(problem.p_max_pu), np.asarray(problem.p_min_pu)
    total = float(np.sum(p_max))
    share = problem.p_total_pu / total if total > 0 else 0.0
    pg = np.clip(p_max * share, p_min, p_max)
    q_each = getattr(problem, "q_total_pu", 0.0) / max(pg.size, 1)
    qg = np.clip(np.full(pg.size, q_each), problem.q_min_pu, problem.q_max_pu)
    return pg, qg


def _relaxation_injections(problem: Any) -> tuple[FloatArray, FloatArray] | None:
    """The SOCP relaxation's (pg, qg) [pu], or None where it does not apply or fails."""
    from windcli.dispatch.problem import DispatchProblem
    from windcli.dispatch.relaxation import is_radial, solve_relaxation

    # where the socp solver applies (SOCPSolver.applies_to: no infinite bus, a tree, nominal
    # ratios; solve_relaxation refuses the last two itself)
    if not isinstance(problem, DispatchProblem) or problem.park.has_thevenin:
        return None
    if not is_radial(problem.park):
        return None
    rel = solve_relaxation(problem)
    if not rel.success:
        return None
    base = problem.park.s_mva
    return rel.p_mw / base, rel.q_mvar / base


def candidate_starts(problem: DispatchLike) -> Iterator[tuple[str, FloatArray]]:
    """The starts after the cold one, in order (module docstring), as (name, x0)."""
    pg, qg = _share_injections(problem)
    yield "share", problem.state_from_injections(pg, qg)
    rel = _relaxation_injections(problem)
    if rel is not None:
        yield "relaxation", problem.state_from_injections(*rel)
    k = 0
    while True:
        k += 1
        rng = np.random.default_rng(k)
        q_lo, q_hi = np.asarray(problem.q_min_pu), np.asarray(problem.q_max_pu)
        yield f"random-q-{k}", problem.state_from_injections(pg, rng.uniform(q_lo, q_hi))


def best_of_starts(
    problem: DispatchLike,
    first: IPMResult,
    n_starts: int,
    solve: Callable[[FloatArray], IPMResult],
) -> tuple[IPMResult, dict[str, Any]]:
    """The best of ``first`` (the cold start's result) and ``n_starts - 1`` more starts.

    Best: the optimal result of least objective (a non-optimal one is kept only where no start
    is optimal, then the first). The returned result's ``iterations`` and ``history`` are the
    kept start's; its ``solve_time_s`` is the sum over all starts (the time the answer cost).
    The report: ``n``, ``names``, ``statuses``, ``objectives``, ``iterations`` (one each),
    ``best`` (its name), ``iterations_total`` and ``spread_rel`` = (max - min) / |min| over the
    optimal objectives (0 for one optimum; NaN for none).
    """
    runs: list[tuple[str, IPMResult]] = [("cold", first)]
    for name, x0 in candidate_starts(problem):
        if len(runs) >= n_starts:
            break
        runs.append((name, solve(x0)))
    optimal = [(n, r) for n, r in runs if r.status is SolverStatus.OPTIMAL]
    best_name, best = min(optimal, key=lambda nr: nr[1].objective) if optimal else runs[0]
    f_opt = [r.objective for _, r in optimal]
    f_min = min(f_opt) if f_opt else math.nan
    spread = (
        (max(f_opt) - f_min) / abs(f_min) if f_opt and f_min != 0 else (0.0 if f_opt else math.nan)
    )
    info = {
        "n": len(runs),
        "names": [n for n, _ in runs],
        "statuses": [str(r.status) for _, r in runs],
        "objectives": [float(r.objective) for _, r in runs],
        "iterations": [int(r.iterations) for _, r in runs],
        "iterations_total": int(sum(r.iterations for _, r in runs)),
        "best": best_name,
        "spread_rel": float(spread),
    }
    total_time = float(sum(r.solve_time_s for _, r in runs))
    return dataclasses.replace(best, solve_time_s=total_time), info

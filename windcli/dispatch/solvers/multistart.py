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
   (windcli/dispatch/relaxation.py) where it applies (a radial park, parallel branches such
   as the ROWP's two substation transformers merged into one: :func:`relaxation_tree`), and
   only where the cold and share starts ended at one optimum (or none): the relaxation's solve
   is the dearest start (a Clarabel solve), and it was needed where the two cheap starts
   agreed; where they had already found two optima a random start served as well
   (docs/ipm.md "The cost of auto"). Below sum Pmin (where the Q signs are the choice) one
   start of two runs: the relaxation's point and ``rounded``, the same with each string's
   turbines all at one Q limit (the relaxation mixes "all at -Qmax" and "all at +Qmax" like
   a knapsack's fractional items: :func:`windcli.dispatch.relaxation.rounded_injections`,
   the branch and bound's first upper bound too), one SOCP for both: over 116 requests below
   sum Pmin on the ROWP the rounded run ended lower than every other start's by more than
   1e-6 on 7 (docs/ipm.md "The relaxation's start, rounded");
3. ``random-q-K``: P at the request's share, each turbine's Q drawn uniformly from its box
   (seed K, so the runs repeat): the optima measured apart on the ROWP below sum Pmin differ in
   which turbines sit at +Qmax and which at -Qmax, and random signs sample that choice.

Every start's network state is the power flow at its injections
(:meth:`DispatchProblem.state_from_injections`).

After the starts, **the swap search** (:func:`swap_search`, docs/ipm.md "Far below Pmin: the
swap search"): from each start's optimum, moves of one turbine's Q, or of two turbines' Q at once,
to the opposite end of its box (the sign choices that make the local optima apart), ranked by
a quadratic model of eq. (1) along the equalities and each tried by one power flow; an
improving move is kept and the search goes on from there; where it moved, the IPM is run once
more from its last point (``<start>+swaps`` in the report) and that answer kept if it is
better.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from windcli.core.status import SolverStatus
from windcli.core.types import FloatArray

if TYPE_CHECKING:  # pragma: no cover
    from windcli.dispatch.relaxation import RelaxationResult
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


def _relaxation(problem: Any) -> RelaxationResult | None:
    """The SOCP relaxation of ``problem``, or None where it does not apply or fails."""
    from windcli.dispatch.problem import DispatchProblem
    from windcli.dispatch.relaxation import is_radial, solve_relaxation

    # where the socp solver applies (SOCPSolver.applies_to: no infinite bus, a tree, nominal
    # ratios; solve_relaxation refuses the last two itself)
    if not isinstance(problem, DispatchProblem) or problem.park.has_thevenin:
        return None
    if not is_radial(problem.park):
        return None
    rel = solve_relaxation(problem)
    return rel if rel.success else None


def below_sum_pmin(problem: Any) -> bool:
    """Whether the request's P lies below what the turbines can come down to (sum Pmin):
    where eq. (1) burns losses by circulating Q and each choice of Q signs is a local optimum
    (docs/ipm.md "Far below Pmin"); False for a problem without those figures."""
    p_total = getattr(problem, "p_total_pu", None)
    p_min = getattr(problem, "p_min_pu", None)
    if p_total is None or p_min is None:
        return False
    return bool(p_total < float(sum(p_min)))


def _relaxation_starts(problem: Any) -> list[tuple[str, FloatArray]]:
    """The relaxation's start: its injections (``relaxation``) and, below sum Pmin (where the
    Q signs are the choice), the same with each string at one Q limit (``rounded``,
    :func:`windcli.dispatch.relaxation.rounded_injections`), as (name, x0); none where the
    relaxation does not apply or fails."""
    from windcli.dispatch.relaxation import rounded_injections

    rel = _relaxation(problem)
    if rel is None:
        return []
    base = problem.park.s_mva
    out = [("relaxation", problem.state_from_injections(rel.p_mw / base, rel.q_mvar / base))]
    rounded = rounded_injections(problem, rel) if below_sum_pmin(problem) else None
    if rounded is not None:
        out.append(("rounded", problem.state_from_injections(*rounded)))
    return out


def candidate_starts(
    problem: DispatchLike, alike: Callable[[], bool] = lambda: True
) -> Iterator[list[tuple[str, FloatArray]]]:
    """The starts after the cold one, in order (module docstring), each a list of (name, x0)
    (one point; the relaxation's two: its point and its rounding, one SOCP for both), made as
    they are asked for. ``alike`` is asked once, when the relaxation's start is next: whether
    the runs so far ended at one optimum; only then is the relaxation solved for its start,
    else the random starts follow at once (the rule and its measurements:
    :func:`best_of_starts`)."""
    pg, qg = _share_injections(problem)
    yield [("share", problem.state_from_injections(pg, qg))]
    rel = _relaxation_starts(problem) if alike() else []
    if rel:
        yield rel
    k = 0
    while True:
        k += 1
        rng = np.random.default_rng(k)
        q_lo, q_hi = np.asarray(problem.q_min_pu), np.asarray(problem.q_max_pu)
        yield [(f"random-q-{k}", problem.state_from_injections(pg, rng.uniform(q_lo, q_hi)))]


#: the swap search's limits: rounds (each one model and at most SWAP_CANDIDATES power flows,
#: one move taken; on the ROWP's requests below sum Pmin the searches from the three starts'
#: optima took 1-17 moves in all, benchmarks/bench_nonconvex.py) and the moves tried per round
SWAP_ROUNDS = 30
SWAP_CANDIDATES = 4


def _swap_moves(problem: Any, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(step, single, pair) at ``x``: each turbine's Q step to the opposite end of its box
    [pu], and the quadratic model of eq. (1)'s change for moving one turbine (``single``) or
    two (``pair``, its diagonal the singles) along the equalities (2)-(5): the network state,
    the delivered P and Q and the losses follow the Q moves to first order (the columns of
    the state, J_B^-1 J_q), the P of every turbine stays. The model: the reduced gradient with
    the multipliers of the state's rows (J_B^T lam = -grad_B f) and the reduced Hessian of the
    Lagrangian, D^T W D [NW06, sec. 18.1]."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    lay = problem.layout
    cols = np.arange(lay.n)
    qg, pg = cols[lay.qg], cols[lay.pg]
    basis = np.setdiff1d(cols, np.concatenate([pg, qg]))
    jac = sp.csc_matrix(problem.eq_jacobian(x))
    lu = spla.splu(sp.csc_matrix(jac[:, basis]))
    grad = problem.gradient(x)
    lam = -lu.solve(grad[basis], trans="T")
    d = np.zeros((lay.n, qg.size))
    d[basis] = -lu.solve(jac[:, qg].toarray())
    d[qg, np.arange(qg.size)] = 1.0
    w = sp.csr_matrix(problem.lagrangian_hessian(x, 1.0, lam, np.zeros(0)))
    g_red = d.T @ (grad + jac.T @ lam)
    h_red = d.T @ (w @ d)
    q_lo, q_hi = np.asarray(problem.q_min_pu), np.asarray(problem.q_max_pu)
    q = x[qg]
    step = np.where(q > 0.5 * (q_lo + q_hi), q_lo - q, q_hi - q)
    single = g_red * step + 0.5 * np.diag(h_red) * step**2
    pair = single[:, None] + single[None, :] + h_red * np.outer(step, step)
    np.fill_diagonal(pair, single)
    return step, single, pair


def swap_search(problem: Any, x: FloatArray) -> tuple[FloatArray, float, int]:
    """From ``x`` (an optimum), moves of one or two turbines' Q to the opposite end of their
    box while eq. (1) falls (module docstring): each round ranks every move by the quadratic
    model of :func:`_swap_moves` and tries the SWAP_CANDIDATES best with a predicted decrease,
    each at the power flow of its injections; the first that lowers eq. (1) is taken. Returns
    (x, objective, moves taken). A heuristic, not a certificate: it samples the sign choices
    next to the optimum, measured on the ROWP below sum Pmin (docs/ipm.md)."""
    lay = problem.layout
    f = float(problem.objective(x))
    moves = 0
    for _ in range(SWAP_ROUNDS):
        step, _, pair = _swap_moves(problem, x)
        q = x[lay.qg]
        taken = False
        for flat in np.argsort(pair, axis=None)[:SWAP_CANDIDATES]:
            i, j = divmod(int(flat), q.size)
            if not pair[i, j] < 0.0:
                break
            q_new = q.copy()
            q_new[i] += step[i]
            if j != i:
                q_new[j] += step[j]
            x_new = problem.state_from_injections(x[lay.pg], q_new)
            f_new = float(problem.objective(x_new))
            if f_new < f - 1e-12 * abs(f):  # more than round-off
                x, f, taken = x_new, f_new, True
                moves += 1
                break
        if not taken:
            break
    return x, f, moves


def _searchable(problem: Any) -> bool:
    """The swap search moves the turbines' Q of the base problem (eqs. (1)-(9)), not of a
    variant's extra variables."""
    from windcli.dispatch.problem import DispatchProblem

    return isinstance(problem, DispatchProblem) and problem.park.n_turbine > 1


#: two optima whose turbine injections differ by at most this [pu] (1e-5 MW on the ROWP's
#: 100 MVA base) are one optimum: the swap search (deterministic) would repeat itself from the
#: second. Starts that end at one local optimum agree far closer: the stop at tol 1e-10 and the
#: polish pin the injections to ~1e-10 pu (seen: objectives equal to 1e-12 relative)
SAME_POINT_PU = 1e-7


def _seen(problem: Any, x: FloatArray, points: list[FloatArray]) -> bool:
    """Whether ``x``'s turbine injections are within SAME_POINT_PU of one of ``points``'."""
    lay = problem.layout
    inj = np.concatenate([x[lay.pg], x[lay.qg]])
    return any(
        float(np.max(np.abs(inj - np.concatenate([y[lay.pg], y[lay.qg]])))) <= SAME_POINT_PU
        for y in points
    )


def _search_all(
    problem: Any,
    optimal: list[tuple[str, IPMResult]],
    solve: Callable[[FloatArray], IPMResult],
) -> tuple[list[tuple[str, IPMResult]], dict[str, Any]]:
    """The swap search from every optimum of ``optimal`` (in order), and the IPM once more
    from each point it moved to: the new runs, and what it cost (``swaps``, ``swap_search_s``,
    ``repeats``). An optimum already searched from (within SAME_POINT_PU), or a moved-to point
    already solved from, is skipped: the search and the IPM are deterministic, so the same
    point gives the same run (``repeats`` counts the skips)."""
    runs: list[tuple[str, IPMResult]] = []
    searched: list[FloatArray] = []
    landed: list[FloatArray] = []
    swaps, repeats, search_s = 0, 0, 0.0
    for name, res in optimal:
        x = np.asarray(res.x, dtype=float)
        if _seen(problem, x, searched):
            repeats += 1
            continue
        searched.append(x)
        t0 = time.perf_counter()
        x_s, _, moved = swap_search(problem, x)
        search_s += time.perf_counter() - t0
        if not moved:
            continue
        swaps += moved
        if _seen(problem, x_s, landed):
            repeats += 1
            continue
        landed.append(x_s)
        runs.append((f"{name}+swaps", solve(x_s)))
    return runs, {"swaps": swaps, "swap_search_s": search_s, "repeats": repeats}


def string_exchange(problem: Any, x: FloatArray) -> FloatArray | None:
    """From ``x`` (an optimum below sum Pmin), the network state of the best exchange of two
    whole strings' Q signs (``starts="thorough"``): one string mostly up (the mean of its
    turbines' (q - Qmin) / (Qmax - Qmin) above a half) all to Qmin and one mostly down all to
    Qmax, the net Q about kept; ranked by eq. (1) at each exchange's power flow (the strings:
    the vertex groups of windcli/dispatch/relaxation.py, as for the rounded start). None where
    the park is no tree or no exchange exists. The moves of :func:`swap_search` change one or
    two turbines' signs; the optima below sum Pmin mix strings (some of a string's turbines
    up, the rest down), and a whole string's move is what the rounded start samples from the
    relaxation (docs/ipm.md, "The relaxation's start, rounded": on 116 ROWP requests below
    sum Pmin one run from it lowered auto's answer on 84, by up to 6.4e-3 relative). The loop
    is over pairs of strings (at most a few dozen on an array), one power flow each."""
    from windcli.dispatch.relaxation import relaxation_tree, vertex_groups

    tree = relaxation_tree(problem.park)
    if tree is None:
        return None
    sub, groups = vertex_groups(problem.park, tree)
    lay = problem.layout
    q, pg = x[lay.qg], x[lay.pg]
    lo, hi = np.asarray(problem.q_min_pu), np.asarray(problem.q_max_pu)
    member = np.asarray(sub[groups], dtype=bool)
    up = (member @ ((q - lo) / np.maximum(hi - lo, 1e-12))) / np.maximum(member.sum(axis=1), 1)
    best: tuple[float, FloatArray] | None = None
    for i in np.flatnonzero(up > 0.5):
        for j in np.flatnonzero(up < 0.5):
            q_new = np.where(member[i], lo, np.where(member[j], hi, q))
            x_new = problem.state_from_injections(pg, q_new)
            f_new = float(problem.objective(x_new))
            if best is None or f_new < best[0]:
                best = (f_new, x_new)
    return None if best is None else best[1]


def _exchange_run(
    problem: Any,
    optimal: list[tuple[str, IPMResult]],
    solve: Callable[[FloatArray], IPMResult],
) -> list[tuple[str, IPMResult, float]]:
    """Below sum Pmin, the IPM once from :func:`string_exchange` of the best optimum so far:
    ``[("<best>+strings", its run, the time its start took)]``, or none."""
    if not optimal or not below_sum_pmin(problem):
        return []
    name, res = min(optimal, key=lambda nr: nr[1].objective)
    t0 = time.perf_counter()
    x0 = string_exchange(problem, np.asarray(res.x, dtype=float))
    made_s = time.perf_counter() - t0
    return [] if x0 is None else [(f"{name}+strings", solve(x0), made_s)]


def best_of_starts(
    problem: DispatchLike,
    first: IPMResult,
    n_starts: int,
    solve: Callable[[FloatArray], IPMResult],
    strings: bool = False,
) -> tuple[IPMResult, dict[str, Any]]:
    """The best of ``first`` (the cold start's result) and ``n_starts - 1`` more starts (the
    relaxation's start is two runs, its point and its rounding: :func:`candidate_starts`).
    With ``strings`` (``starts="thorough"``) one more run after the swap search below sum
    Pmin, from the best whole-string exchange of the best optimum (:func:`string_exchange`).

    Best: the optimal result of least objective (a non-optimal one is kept only where no start
    is optimal, then the first). The returned result's ``iterations`` and ``history`` are the
    kept start's; its ``solve_time_s`` is the sum over all starts (the time the answer cost).
    Then the swap search (:func:`swap_search`) from every start's optimum (once per distinct
    optimum, :func:`_search_all`); where it moved, one more run from its point (named
    ``<start>+swaps``), kept where it is better.
    The report: ``n``, ``names``, ``statuses``, ``objectives``, ``iterations`` (one each),
    ``best`` (its name), ``iterations_total``, ``spread_rel`` = (max - min) / |min| over the
    optimal objectives (0 for one optimum; NaN for none), ``swaps`` (the moves the search
    took), ``swap_search_s`` (its time, in the returned ``solve_time_s`` too), ``repeats``
    (searches and runs skipped as repeats), and where the time went: ``start_s`` (per run,
    making its start: the power flow, the relaxation's solve for its start and its rounding's
    power flow; 0 for the cold one, the rounding and the re-solves) and ``solve_s`` (per
    run, the IPM's).
    """
    runs: list[tuple[str, IPMResult]] = [("cold", first)]
    start_s = [0.0]

    def alike() -> bool:  # the optimal runs so far at one point (or none optimal)
        points: list[FloatArray] = []
        for _, r in runs:
            x = np.asarray(r.x, dtype=float)
            if r.status is SolverStatus.OPTIMAL and not _seen(problem, x, points):
                points.append(x)
        return len(points) <= 1

    starts = candidate_starts(problem, alike)
    for _ in range(n_starts - 1):
        t0 = time.perf_counter()
        group = next(starts)
        made_s = time.perf_counter() - t0  # the group's: its power flows (and SOCP)
        for k, (name, x0) in enumerate(group):
            start_s.append(made_s if k == 0 else 0.0)
            runs.append((name, solve(x0)))
    optimal = [(n, r) for n, r in runs if r.status is SolverStatus.OPTIMAL]
    search: dict[str, Any] = {"swaps": 0, "swap_search_s": 0.0, "repeats": 0}
    if _searchable(problem):
        # the search from every start's optimum: on the ROWP the cold start's led to IPOPT's
        # optimum where the best start's (the relaxation's) stayed 9e-4 above it
        more, search = _search_all(problem, optimal, solve)
        runs += more
        start_s += [0.0] * len(more)
        optimal += [(n, r) for n, r in more if r.status is SolverStatus.OPTIMAL]
    for name, res, made_s in _exchange_run(problem, optimal, solve) if strings else []:
        runs.append((name, res))
        start_s.append(made_s)
        if res.status is SolverStatus.OPTIMAL:
            optimal.append((name, res))
    # the first of the least (min keeps the first): a re-solve only where strictly better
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
        "swaps": int(search["swaps"]),
        "swap_search_s": float(search["swap_search_s"]),
        "repeats": int(search["repeats"]),
        "start_s": [float(t) for t in start_s],
        "solve_s": [float(r.solve_time_s) for _, r in runs],
    }
    total_time = float(sum(r.solve_time_s for _, r in runs)) + search["swap_search_s"]
    total_time += float(sum(start_s))
    return dataclasses.replace(best, solve_time_s=total_time), info

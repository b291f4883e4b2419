"""A small spatial branch and bound on the relaxation: the gap the concave part leaves.

Over its request (every turbine at Pmin) eq. (1) rewards losses: the optimum maximises a convex
function (the strings' losses) over the turbines' box, which no convex relaxation reproduces.
The relaxation (windcli/dispatch/relaxation.py) bounds each string's reactive loading by its
concave envelope over the turbines' Q vertices (``_vertex_rows``), exact where every turbine
of a string is at one limit; its optimum then mixes "the whole string at -Qmax" with "at
+Qmax" on a few strings (a knapsack's fractional items: on the ROWP's 400 MW / -150 MVAr, three
strings at q = +0.97 MVAr per turbine where AC points have +-3.29), and within the wind's
reach the turbines' P sit inside their limits where the secants are loose.

So the boxes are split. A node is a box: the P and Q limits of each turbine, narrowed from
(6)-(7), and bounds on each string's summed Q; its bound is the relaxation over it, cut at the
known objective (``solve_relaxation(node problem, upper_bound=f, vertices=True,
group_box=...)``: the flow bounds, secants and vertices are drawn over the node's box, a
string's vertices those of its box cut by the bounds on its sum). Best first: the node with
the least bound is split where the relaxation adds the most squared flow, weighted by the
edges' r + x: on a string's summed Q where its mixture of vertices lets through
sum_e (r_e + x_e)(Y_e - S_e^2) (a knapsack's fractional item), or on a turbine's P or Q with
(value - lo)(hi - value) times the r + x of the loose edges above it; at the relaxation's value,
kept a quarter of the box from its ends (every split narrows the box). A node whose bound
reaches the known objective (to the certificate's 1e-6) or whose relaxation is infeasible is
closed. The global bound is the least over the open and the closed nodes; the search stops
when it certifies the objective, at the time limit or at the node limit, and says which.
Before it, our IPM is started once from the root relaxation's strings rounded to one limit
each: a better point found lowers the cut (docs/crosscheck.md: on the ROWP the IPM's first
answer is not the best).

Every node's relaxation holds every AC point inside its box, and a split's two children cover
the parent's box: the least node bound stays a lower bound on eq. (1)'s global optimum (cf.
Belotti et al., "Branching and bounds tightening techniques for non-convex MINLP", Optim.
Methods Softw. 24(4-5), 2009: spatial branching with bounds tightened per node).
"""

from __future__ import annotations

import copy
import heapq
import math
import time
from dataclasses import dataclass

import numpy as np

from windcli.core.status import SolverStatus
from windcli.core.types import FloatArray
from windcli.dispatch.problem import DispatchProblem
from windcli.dispatch.relaxation import (
    RelaxationResult,
    relaxation_tree,
    rounded_injections,
    solve_relaxation,
    vertex_groups,
)

#: the relative gap at which a node is closed and the search stops: the certificate's
#: GAP_TOL_REL (windcli/dispatch/certificate.py)
GAP_TOL_REL = 1e-6
#: a split stays this fraction of the box away from its ends
SPLIT_MARGIN = 0.25
#: a string's mixture of vertices below this, sum_e (r + x)(Y - S^2) [pu^3], is not split on
#: its sum (1e-12: far below any figure of eq. (1) that matters, above Clarabel's round-off)
GROUP_GAP_MIN = 1e-12


@dataclass(frozen=True)
class BranchAndBoundResult:
    """The global bound the search reached [pu^2], against ``upper_bound``."""

    bound: float  #: least bound over the open and closed nodes [pu^2]
    root_bound: float  #: the relaxation's bound before any split [pu^2]
    upper_bound: float  #: eq. (1) at the known point [pu^2]
    better_objective: float  #: eq. (1) at a better point the search found [pu^2], or nan
    nodes: int  #: relaxations solved (the root included)
    open_nodes: int  #: nodes left open when it stopped
    stopped: str  #: "closed", "time limit" or "node limit", or "no bound" (the root failed)
    time_s: float  #: wall time [s]
    message: str

    @property
    def gap_rel(self) -> float:
        return (self.upper_bound - self.bound) / max(abs(self.upper_bound), 1e-14)


def branch_and_bound(
    problem: DispatchProblem,
    upper_bound: float,
    *,
    time_limit_s: float = 30.0,
    max_nodes: int = 10_000,
    tol: float = 1e-10,
    root: RelaxationResult | None = None,
    improve: bool = True,
) -> BranchAndBoundResult:
    """Raise the relaxation's bound of ``problem`` towards ``upper_bound`` (eq. (1) at a
    feasible point) by splitting the turbines' P and Q boxes and the strings' summed Q (module
    docstring), for at most ``time_limit_s`` [s] of wall time or ``max_nodes`` relaxations
    (checked before each split, which solves two); ``root``: the relaxation already solved
    with ``upper_bound`` as its cut and the vertex rows (solved here otherwise). ``improve``:
    our IPM started from the root relaxation's strings rounded to their turbines' limits
    (:func:`_rounded_start`); a better point found lowers the cut (the search's pruning) and is
    reported in ``better_objective``."""
    t0 = time.perf_counter()
    tree = relaxation_tree(problem.park)
    if root is None:
        root = solve_relaxation(problem, tol=tol, upper_bound=upper_bound, vertices=True)
    if tree is None or not root.success or root.edge_excess_pu is None:
        return BranchAndBoundResult(
            math.nan,
            math.nan,
            upper_bound,
            math.nan,
            1,
            0,
            "no bound",
            time.perf_counter() - t0,
            root.message,
        )
    sub, groups = vertex_groups(problem.park, tree)
    load_w = (tree.r + tree.x)[:, None] * sub  # edges x turbines
    ub, better = upper_bound, math.nan
    if improve:
        f_new = _rounded_start(problem, root)
        if f_new < ub - GAP_TOL_REL * abs(ub):  # better by more than the certificate resolves
            ub = better = f_new
    heap: list[tuple[float, int, FloatArray, FloatArray, RelaxationResult]] = []
    closed_min = math.inf
    nodes, stopped = 1, "closed"
    # a node's box: rows p_lo, p_hi, q_lo, q_hi per turbine [pu]
    box0 = np.stack([problem.p_min_pu, problem.p_max_pu, problem.q_min_pu, problem.q_max_pu])
    # and of each string's summed Q: rows lo, hi per group [pu]
    gbox0 = np.array([[box0[k][sub[g]].sum() for g in groups] for k in (2, 3)])
    heap.append((root.bound, 0, box0, gbox0, root))
    base = problem.park.s_mva
    while heap:
        close_at = ub - GAP_TOL_REL * abs(ub)
        if min(heap[0][0], closed_min) >= close_at:
            break
        if time.perf_counter() - t0 >= time_limit_s:
            stopped = "time limit"
            break
        if nodes >= max_nodes:
            stopped = "node limit"
            break
        bound, _, box, gbox, rel = heapq.heappop(heap)
        if bound >= close_at:
            closed_min = min(closed_min, bound)
            continue
        children = _children(rel, box, gbox, load_w, (box0, gbox0), base)
        if children is None:  # nothing left to split: the node stays as it is
            closed_min = min(closed_min, bound)
            continue
        for c_box, c_gbox in children:
            node = _boxed(problem, c_box)
            child = solve_relaxation(
                node, tol=tol, upper_bound=ub, vertices=True, group_box=(c_gbox[0], c_gbox[1])
            )
            nodes += 1
            if child.status is SolverStatus.INFEASIBLE:
                closed_min = min(closed_min, ub)  # no AC point in the box at least as good
                continue
            if not child.success or child.edge_excess_pu is None:
                closed_min = min(closed_min, bound)  # keeps its parent's bound, not split again
                continue
            b = max(child.bound, bound)  # the child's box lies in the parent's
            heapq.heappush(heap, (b, nodes, c_box, c_gbox, child))
    lb = min([closed_min, ub] + [h[0] for h in heap])
    elapsed = time.perf_counter() - t0
    gap = (upper_bound - lb) / max(abs(upper_bound), 1e-14)
    root_gap = (upper_bound - root.bound) / max(abs(upper_bound), 1e-14)
    msg = (
        f"branch and bound on the turbines' P, Q and the strings' Q: {nodes} relaxations in "
        f"{elapsed:.1f} s, {len(heap)} open, stopped: {stopped}; gap {gap:.1e} "
        f"(root {root_gap:.1e})"
    )
    if math.isfinite(better):
        msg += f"; a better point: eq. (1) = {better:.6e} pu^2"
    return BranchAndBoundResult(
        lb, root.bound, upper_bound, better, nodes, len(heap), stopped, elapsed, msg
    )


def _boxed(problem: DispatchProblem, box: FloatArray) -> DispatchProblem:
    """``problem`` with the turbines' limits (6)-(7) narrowed to a node's box (rows p_lo, p_hi,
    q_lo, q_hi [pu])."""
    node = copy.copy(problem)
    node.p_min_pu, node.p_max_pu, node.q_min_pu, node.q_max_pu = box
    return node


def _children(
    rel: RelaxationResult,
    box: FloatArray,
    gbox: FloatArray,
    load_w: FloatArray,
    roots: tuple[FloatArray, FloatArray],
    s_mva: float,
) -> list[tuple[FloatArray, FloatArray]] | None:
    """A node's two children (boxes of the turbines and of the strings' sums): a string whose
    relaxed Q mixes vertices (``group_gap_pu`` > 0) is split on its summed Q first, at the
    relaxation's sum (the knapsack's fractional item); otherwise a turbine's P or Q
    (:func:`_split`; ``s_mva``: the park's base, the results being in MW, MVAr). None when
    every box is a point."""
    # both scores are (r + x)-weighted squared flow [pu^3] the box lets the relaxation add:
    # a turbine's secant allowance (value - lo)(hi - value) on the edges above it, a string's
    # mixture of vertices sum_e (r + x)(Y_e - S_e^2)
    loose = np.asarray(rel.edge_excess_pu) > 0
    where = _split(np.stack([rel.p_mw, rel.q_mvar]) / s_mva, box, loose @ load_w, roots[0])
    gap, g_q = rel.group_gap_pu, rel.group_q_pu
    if gap is not None and g_q is not None and gap.size:
        width, width0 = gbox[1] - gbox[0], roots[1][1] - roots[1][0]
        score = np.where(width > 1e-6 * np.maximum(width0, 1e-12), gap, -1.0)
        k = int(np.argmax(score))
        if score[k] > GROUP_GAP_MIN and (where is None or score[k] >= where[3]):
            m = SPLIT_MARGIN * width[k]
            split = float(np.clip(g_q[k], gbox[0, k] + m, gbox[1, k] - m))
            lower, upper = gbox.copy(), gbox.copy()
            lower[1, k] = upper[0, k] = split
            return [(box, lower), (box, upper)]
    if where is None:
        return None
    row, i, split, _ = where
    lower, upper = box.copy(), box.copy()
    lower[row + 1, i] = upper[row, i] = split
    return [(lower, gbox), (upper, gbox)]


def _split(
    pq: FloatArray, box: FloatArray, load: FloatArray, box0: FloatArray
) -> tuple[int, int, float, float] | None:
    """The turbine's P or Q to split: (0 for P or 2 for Q, the turbine, the value, its score
    (value - lo)(hi - value) load); None when every box is a point (below 1e-6 of its width at
    the root)."""
    lo, hi = box[0::2], box[1::2]  # (P, Q) x turbines
    width, width0 = hi - lo, box0[1::2] - box0[0::2]
    inside = np.maximum((pq - lo) * (hi - pq), 0.0)
    score = np.where(width > 1e-6 * np.maximum(width0, 1e-12), inside * load, -1.0)
    k, i = np.unravel_index(int(np.argmax(score)), score.shape)
    if score[k, i] < 0:
        return None
    m = SPLIT_MARGIN * width[k, i]
    value = float(np.clip(pq[k, i], lo[k, i] + m, hi[k, i] - m))
    return 2 * int(k), int(i), value, float(score[k, i])


def _rounded_start(problem: DispatchProblem, rel: RelaxationResult) -> float:
    """eq. (1) at the IPM's optimum from the relaxation's point with each string's turbines
    all at one Q limit (:func:`windcli.dispatch.relaxation.rounded_injections`); inf where it
    does not converge."""
    from windcli.optimize.ipm.serial import solve_ipm

    start = rounded_injections(problem, rel)
    if start is None:
        return math.inf
    res = solve_ipm(problem, x0=problem.state_from_injections(*start))
    return float(res.objective) if res.status is SolverStatus.OPTIMAL else math.inf

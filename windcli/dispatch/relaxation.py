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

Solved with Clarabel, its matrices written with scipy (:mod:`windcli.dispatch.relaxation_cone`;
it was cvxpy, whose compilation was two thirds of the time), objective scaled like our IPM's
(:mod:`windcli.optimize.scaling`).

References: M. E. Baran, F. F. Wu, IEEE Trans. Power Delivery 4(2), 1989; M. Farivar, S. H. Low,
"Branch flow model: relaxations and convexification", IEEE Trans. Power Syst. 28(3), 2013.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from windcli.core.status import TERMINATION_MESSAGES, SolverStatus
from windcli.core.types import FloatArray, IntArray
from windcli.dispatch.problem import DispatchProblem
from windcli.dispatch.relaxation_cone import Affine, ConeProgram, lin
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
    #: per edge of :func:`relaxation_tree`: the cone's excess l - (P^2 + Q^2)/v_f [pu] (where
    #: :mod:`windcli.dispatch.relaxation_bnb` branches)
    edge_excess_pu: FloatArray | None = None
    #: per group of :func:`vertex_groups` (with ``vertices``; None otherwise): the turbines' Q
    #: summed [pu], and sum_e (r_e + x_e)(Y_e - S_e^2) over its edges [pu^3], what the
    #: mixture of vertices lets through (:func:`_vertex_rows`; 0 at a vertex)
    group_q_pu: FloatArray | None = None
    group_gap_pu: FloatArray | None = None

    @property
    def success(self) -> bool:
        return self.status.success

    @property
    def exact(self) -> bool:
        return bool(
            np.all(self.fictitious_loss_kw <= EXACT_TOL_KW)
            and np.all(np.abs(self.fictitious_q_kvar) <= EXACT_TOL_KW)
        )


@dataclass(frozen=True)
class RelaxationTree:
    """The park's branches as the relaxation sees them: parallel branches (the ROWP's two
    substation transformers) merged into one pi equivalent per bus pair, each edge oriented
    from the grid bus outward (``parent`` -> ``child``), edges in breadth-first order.

    Merging is exact for nominal-ratio branches: the two pi models in parallel are one pi model
    with y = sum y_k and b = sum b_k, and branch k carries the share y_k / y of the series
    current, so its loss is r_k |y_k / y|^2 l (``share_r``), linear in the edge's l.
    """

    parent: IntArray  #: per edge, the bus towards the grid
    child: IntArray  #: per edge, the bus away from it
    r: FloatArray  #: per edge [pu]
    x: FloatArray  #: per edge [pu]
    b: FloatArray  #: per edge, total charging [pu]
    edge_of: IntArray  #: per park branch, its edge
    share_r: FloatArray  #: per park branch, r_k |y_k / y|^2: its active loss per unit l [pu]
    share_x: FloatArray  #: per park branch, x_k |y_k / y|^2: its reactive loss per unit l [pu]

    @property
    def n_edge(self) -> int:
        return int(self.parent.size)


def relaxation_tree(park: Park) -> RelaxationTree | None:
    """The park's tree of distinct bus pairs (see :class:`RelaxationTree`); None when the bus
    pairs do not form a tree (a meshed park)."""
    fb, tb = park.branch_from, park.branch_to
    lo, hi = np.minimum(fb, tb), np.maximum(fb, tb)
    pairs, edge_of = np.unique(lo * park.n_bus + hi, return_inverse=True)
    edge_of = np.asarray(edge_of).ravel()
    n_edge = pairs.size
    if n_edge != park.n_bus - 1 or np.any(lo == hi):
        return None
    z = park.branch_r_pu + 1j * park.branch_x_pu
    with np.errstate(divide="ignore", invalid="ignore"):
        y_k = 1.0 / z
    y = np.zeros(n_edge, dtype=complex)
    np.add.at(y, edge_of, y_k)
    b = np.zeros(n_edge)
    np.add.at(b, edge_of, park.branch_b_pu)
    z_edge = 1.0 / y
    share = np.abs(y_k / y[edge_of]) ** 2
    a, c = pairs // park.n_bus, pairs % park.n_bus
    # orient from the grid bus outward (breadth first over the bus pairs)
    nbr: list[list[int]] = [[] for _ in range(park.n_bus)]
    for e in range(n_edge):
        nbr[int(a[e])].append(e)
        nbr[int(c[e])].append(e)
    parent = np.full(n_edge, -1)
    child = np.full(n_edge, -1)
    order: list[int] = []
    seen = np.zeros(park.n_bus, dtype=bool)
    seen[park.grid_bus] = True
    queue = [park.grid_bus]
    while queue:
        bus = queue.pop(0)
        for e in nbr[bus]:
            other = int(c[e]) if a[e] == bus else int(a[e])
            if not seen[other]:
                seen[other] = True
                parent[e], child[e] = bus, other
                order.append(e)
                queue.append(other)
    if len(order) != n_edge:
        return None  # not connected (a park file is checked on loading; kept for safety)
    perm = np.asarray(order)
    inv = np.empty(n_edge, dtype=np.int64)
    inv[perm] = np.arange(n_edge)
    return RelaxationTree(
        parent=parent[perm],
        child=child[perm],
        r=z_edge.real[perm],
        x=z_edge.imag[perm],
        b=b[perm],
        edge_of=inv[edge_of],
        share_r=park.branch_r_pu * share,
        share_x=park.branch_x_pu * share,
    )


def is_radial(park: Park | DispatchProblem) -> bool:
    """A tree of distinct bus pairs (parallel branches count once): the branch-flow
    relaxation's networks (``park``, or a problem's park)."""
    if isinstance(park, DispatchProblem):
        park = park.park
    return relaxation_tree(park) is not None


@dataclass(frozen=True)
class FlowBounds:
    """Valid bounds on each edge's flows over every AC-feasible point (bound tightening).

    At the child end of edge e (parent -> child) the series element delivers
    P_t + j Q_t = S_f - z l into the child's subtree, which balances it exactly:

        P_t = -sum_sub p_i + sum_internal r_j l_j
        Q_t = -sum_sub q_i - sum_sub b_i v_i + sum_internal x_j l_j

    (sums over the subtree's buses and over the edges inside it, b_i the half charging at bus
    i), and l_e = (P_t^2 + Q_t^2) / v_child. With the turbines' limits (6)-(7), the voltage band
    (8) and the internal edges' own bounds (leaves first) this bounds P_t, Q_t and l_e.
    """

    pt_lo: FloatArray
    pt_hi: FloatArray
    qt_lo: FloatArray
    qt_hi: FloatArray
    l_hi: FloatArray
    v_lo: FloatArray  #: per bus, v = |V|^2
    v_hi: FloatArray
    #: at the from end, P_f = P_t + r l and Q_f = Q_t + x l (at the grid bus also within what an
    #: objective cut allows, :func:`flow_bounds`' ``pd_range``, ``qd_range``)
    pf_lo: FloatArray
    pf_hi: FloatArray
    qf_lo: FloatArray
    qf_hi: FloatArray
    l_lo: FloatArray  #: the least current^2 any AC point has on the edge


def flow_bounds(
    problem: DispatchProblem,
    tree: RelaxationTree,
    pd_range: tuple[float, float] | None = None,
    qd_range: tuple[float, float] | None = None,
    rounds: int = 3,
) -> FlowBounds:
    """:class:`FlowBounds` of ``problem`` on ``tree`` (all per unit); ``pd_range``,
    ``qd_range``: intervals of the delivered P_d, Q_d that every point of interest lies in
    (from an objective cut, :func:`delivery_ranges`), which bound the grid bus's edge.

    Alternates the flows' bounds given the voltages' (leaves first) and the voltages' given the
    flows' (from the grid bus out, :func:`_voltage_bounds`), ``rounds`` times or until the
    voltage bounds stop moving."""
    park = problem.park
    v_lo = np.full(park.n_bus, park.v_min_pu**2)
    v_hi = np.full(park.n_bus, park.v_max_pu**2)
    v_lo[park.grid_bus] = v_hi[park.grid_bus] = park.grid_v_pu**2

    fb = _flows_given_voltages(problem, tree, v_lo, v_hi, pd_range, qd_range)
    for _ in range(rounds):
        v_lo2, v_hi2 = _voltage_bounds(tree, fb)
        moved = float(np.max(np.abs(v_lo2 - fb.v_lo)) + np.max(np.abs(v_hi2 - fb.v_hi)))
        fb = _flows_given_voltages(problem, tree, v_lo2, v_hi2, pd_range, qd_range)
        if moved < 1e-9:
            break
    return fb


def _voltage_bounds(tree: RelaxationTree, fb: FlowBounds) -> tuple[FloatArray, FloatArray]:
    """Bounds on v = |V|^2 from the grid bus out: the voltage drop
    v_child = v_parent - 2 (r P_f + x Q_f) + |z|^2 l over the flows' bounds, within the band (8)
    (an interval that came out empty, from round-off, keeps the band's)."""
    v_lo, v_hi = fb.v_lo.copy(), fb.v_hi.copy()
    z2 = tree.r**2 + tree.x**2
    for e in range(tree.n_edge):  # breadth-first: a parent before its children
        p, c = tree.parent[e], tree.child[e]
        rp = sorted((tree.r[e] * fb.pf_lo[e], tree.r[e] * fb.pf_hi[e]))
        xq = sorted((tree.x[e] * fb.qf_lo[e], tree.x[e] * fb.qf_hi[e]))
        drop_lo = 2 * (rp[0] + xq[0]) - z2[e] * fb.l_hi[e]
        drop_hi = 2 * (rp[1] + xq[1])
        lo, hi = max(v_lo[c], v_lo[p] - drop_hi), min(v_hi[c], v_hi[p] - drop_lo)
        if lo <= hi:
            v_lo[c], v_hi[c] = lo, hi
    return v_lo, v_hi


def _flows_given_voltages(
    problem: DispatchProblem,
    tree: RelaxationTree,
    v_lo: FloatArray,
    v_hi: FloatArray,
    pd_range: tuple[float, float] | None,
    qd_range: tuple[float, float] | None,
) -> FlowBounds:
    """The flows' bounds of :func:`flow_bounds` for the voltage bounds ``v_lo``, ``v_hi``."""
    park = problem.park
    nb, ne = park.n_bus, tree.n_edge
    b_bus = np.zeros(nb)
    np.add.at(b_bus, tree.parent, tree.b / 2)
    np.add.at(b_bus, tree.child, tree.b / 2)
    bv_lo = np.minimum(b_bus * v_lo, b_bus * v_hi)
    bv_hi = np.maximum(b_bus * v_lo, b_bus * v_hi)
    # per bus: [own turbines' sums, then accumulated over the subtree below it]
    acc = np.zeros((7, nb))
    tb = park.turbine_bus
    for row, vals in enumerate(
        (problem.p_min_pu, problem.p_max_pu, problem.q_min_pu, problem.q_max_pu)
    ):
        np.add.at(acc[row], tb, vals)
    acc[4], acc[5] = bv_lo, bv_hi
    # acc[6]: the subtree's internal losses' upper bound, r l (active); xl_lo/xl_hi reactive
    xl = np.zeros((2, nb))
    out = np.zeros((5, ne))
    for e in range(ne - 1, -1, -1):  # leaves first (reverse breadth-first order)
        c = tree.child[e]
        p_lo, p_hi, q_lo, q_hi, s_lo, s_hi, r_int = acc[:, c]
        pt_lo, pt_hi = -p_hi, -p_lo + r_int
        qt_lo, qt_hi = -q_hi - s_hi + xl[0, c], -q_lo - s_lo + xl[1, c]
        l_hi = (max(pt_lo**2, pt_hi**2) + max(qt_lo**2, qt_hi**2)) / v_lo[c]
        out[:, e] = pt_lo, pt_hi, qt_lo, qt_hi, l_hi
        p = tree.parent[e]
        acc[:, p] += acc[:, c]
        acc[6, p] += tree.r[e] * l_hi
        xl[:, p] += xl[:, c] + np.sort([0.0, tree.x[e] * l_hi])
    pt_lo, pt_hi, qt_lo, qt_hi, l_hi = out
    # the least current: l = (P_t^2 + Q_t^2) / v_t >= (min P_t^2 + min Q_t^2) / v_hi
    l_lo = (_min_square(pt_lo, pt_hi) + _min_square(qt_lo, qt_hi)) / v_hi[tree.child]
    rl = np.sort(np.stack([np.zeros(ne), tree.r * l_hi]), axis=0)  # r l's range per edge
    xl = np.sort(np.stack([np.zeros(ne), tree.x * l_hi]), axis=0)
    pf_lo, pf_hi = pt_lo + rl[0], pt_hi + rl[1]
    qf_lo, qf_hi = qt_lo + xl[0], qt_hi + xl[1]
    root = np.flatnonzero(tree.parent == park.grid_bus)
    if root.size == 1 and pd_range is not None and qd_range is not None:
        # the grid bus's balance: P_f = -P_d, Q_f = -Q_d + b_grid v_grid (v_grid fixed)
        e, vg = int(root[0]), v_lo[park.grid_bus]
        bg = b_bus[park.grid_bus] * vg
        pf_lo[e], pf_hi[e] = max(pf_lo[e], -pd_range[1]), min(pf_hi[e], -pd_range[0])
        qf_lo[e], qf_hi[e] = max(qf_lo[e], -qd_range[1] + bg), min(qf_hi[e], -qd_range[0] + bg)
        l_hi[e] = min(
            l_hi[e], (max(pf_lo[e] ** 2, pf_hi[e] ** 2) + max(qf_lo[e] ** 2, qf_hi[e] ** 2)) / vg
        )
        pt_lo[e], pt_hi[e] = (
            max(pt_lo[e], pf_lo[e] - max(rl[1, e], 0.0)),
            min(pt_hi[e], pf_hi[e] - rl[0, e]),
        )
        qt_lo[e] = max(qt_lo[e], qf_lo[e] - xl[1, e])
        qt_hi[e] = min(qt_hi[e], qf_hi[e] - xl[0, e])
    return FlowBounds(
        pt_lo, pt_hi, qt_lo, qt_hi, l_hi, v_lo, v_hi, pf_lo, pf_hi, qf_lo, qf_hi, l_lo
    )


def _min_square(lo: FloatArray, hi: FloatArray) -> FloatArray:
    """min y^2 over lo <= y <= hi."""
    return np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(lo**2, hi**2))


def delivery_ranges(
    problem: DispatchProblem, upper_bound: float
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The P_d and Q_d [pu] that eq. (1) <= ``upper_bound`` allows: p1 (P_d - P)^2 <= f and
    p2 (Q_d - Q)^2 <= f (the other terms are >= 0), widened by 1e-6 relative for round-off.
    Any point at least as good as a known feasible one (``upper_bound`` its objective), the
    global optimum among them, lies there: an optimality-based bound (Coffrin et al. 2015's
    OBBT with the objective cut, here solved in closed form). None without weights on both."""
    w = problem.weights
    if not (math.isfinite(upper_bound) and upper_bound >= 0 and w.p1 > 0 and w.p2 > 0):
        return None
    ub = upper_bound * (1 + 1e-6) + 1e-16
    # plus 1e-6 pu (100 W, 100 var on 100 MVA): an interval of ~1e-8 pu at an optimum of ~0
    # (the paper's case a) left Clarabel rows it could not factor
    dp, dq = math.sqrt(ub / w.p1) + 1e-6, math.sqrt(ub / w.p2) + 1e-6
    return (problem.p_total_pu - dp, problem.p_total_pu + dp), (
        problem.q_total_pu - dq,
        problem.q_total_pu + dq,
    )


def solve_relaxation(
    problem: DispatchProblem,
    tol: float = 1e-10,
    max_iter: int = 500,
    *,
    tighten: bool = True,
    upper_bound: float | None = None,
    vertices: bool = False,
    group_box: tuple[FloatArray, FloatArray] | None = None,
) -> RelaxationResult:
    """Solve the DistFlow SOCP relaxation of ``problem`` (a radial park); ``tol`` and
    ``max_iter`` are Clarabel's (gap and feasibility tolerances, iteration limit per pass).

    ``tighten`` adds the valid inequalities of :func:`_tightening` (bounds on each edge's flows
    and current, and the concave envelope of |S|^2 = v l over them); ``tighten=False`` is the
    plain relaxation of Farivar & Low (the figures in docs/crosscheck.md compare both).
    ``upper_bound``: eq. (1) at a known feasible point (with ``tighten``): the delivered P and
    Q are then held to what it allows (:func:`delivery_ranges`), which bounds the substation's
    edge; the result is still a lower bound on the global optimum.
    ``vertices`` (with
    ``tighten``): the strings' reactive flows bounded jointly over their turbines' vertices as
    well (:func:`_vertex_rows`; 2-9x the time on the ROWP, so
    :func:`windcli.dispatch.certificate.certify` adds them only where the relaxation without
    them leaves a gap). ``group_box``: bounds (lo, hi) [pu] on each
    group's summed Q (a branch-and-bound node's), the vertices drawn over what they leave.
    """
    import scipy.sparse as sp

    park = problem.park
    t0 = time.perf_counter()
    empty = _empty(problem)
    tree = relaxation_tree(park)
    if tree is None:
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
    nb, nl, ng = park.n_bus, tree.n_edge, park.n_turbine
    sf = compute_scaling(problem, problem.initial_point()).objective
    f, t = tree.parent, tree.child
    r, x, b = tree.r, tree.x, tree.b
    prog = ConeProgram()
    P, Q = prog.variable(nl), prog.variable(nl)
    ell = prog.variable(nl, nonneg=True)
    v = prog.variable(nb)
    pg, qg = prog.variable(ng), prog.variable(ng)
    pd, qd = prog.variable(), prog.variable()
    cf = sp.csr_matrix((np.ones(nl), (np.arange(nl), f)), shape=(nl, nb))
    ct = sp.csr_matrix((np.ones(nl), (np.arange(nl), t)), shape=(nl, nb))
    cg = sp.csr_matrix((np.ones(ng), (park.turbine_bus, np.arange(ng))), shape=(nb, ng))
    e_grid = sp.csr_matrix(([1.0], ([park.grid_bus], [0])), shape=(nb, 1))
    b_bus = np.asarray(cf.T @ (b / 2) + ct.T @ (b / 2))
    p_inj = lin(cg, pg) - lin(e_grid, pd)
    q_inj = lin(cg, qg) - lin(e_grid, qd)
    vf = lin(cf, v)
    prog.eq(lin(ct, v) - (vf - 2 * (P * r + Q * x) + ell * (r**2 + x**2)))  # voltage drop
    prog.eq(p_inj - (lin(cf.T, P) - lin(ct.T, P - ell * r)))  # bus balances
    prog.eq(q_inj - (lin(cf.T, Q) - lin(ct.T, Q - ell * x) - v * b_bus))
    # P^2 + Q^2 <= v_f l  as the rotated cone ||(2P, 2Q, v_f - l)|| <= v_f + l
    prog.cones(vf + ell, [2 * P, 2 * Q, vf - ell])
    for row in (
        pg - problem.p_min_pu,
        problem.p_max_pu - pg,
        qg - problem.q_min_pu,
        problem.q_max_pu - qg,
    ):
        prog.ge(row)
    prog.eq(v[park.grid_bus] - park.grid_v_pu**2)
    free = problem.free
    prog.ge(v[free] - park.v_min_pu**2)
    prog.ge(park.v_max_pu**2 - v[free])
    probes: list[_Probe] = []
    if tighten:
        ranges = None if upper_bound is None else delivery_ranges(problem, upper_bound)
        if ranges is not None:
            (pd_lo, pd_hi), (qd_lo, qd_hi) = ranges
            for row in (pd - pd_lo, pd_hi - pd, qd - qd_lo, qd_hi - qd):
                prog.ge(row)
        fb = flow_bounds(problem, tree, *(ranges or (None, None)))
        for row in _tightening(fb, tree, P, Q, ell, v):
            prog.ge(row)
        probes = _vertex_rows(prog, problem, tree, fb, (P, Q, ell, v, qg), group_box, vertices)
        prog.ge(v[free] - fb.v_lo[free])
        prog.ge(fb.v_hi[free] - v[free])
    w = problem.weights
    lines = problem.lines
    prog.minimise_square(w.p1, pd - problem.p_total_pu)  # eq. (1)
    prog.minimise_square(w.p2, qd - problem.q_total_pu)
    prog.minimise_square(w.p3, ell[tree.edge_of[lines]] * tree.share_r[lines])
    variables = [P, Q, ell, v, pg, qg, pd, qd]
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    guess = upper_bound if tighten else None
    prob_status, prob_value, used_scale, sol = _solve_scaled(prog, sf, tol, max_iter, guess)
    exc_text = f"Clarabel failed: {prob_status}" if prob_status.startswith("solver_error") else ""
    solve = time.perf_counter() - t1
    if vertices and tighten and prob_status not in _KEEP_VERTICES:
        # where Clarabel fails with the vertex rows, the bound without them is a bound
        rel = solve_relaxation(
            problem, tol, max_iter, tighten=True, upper_bound=upper_bound, vertices=False
        )
        why = exc_text or prob_status
        return dataclasses.replace(rel, message=f"{rel.message} (without the vertex rows: {why})")
    status = _STATUS.get(prob_status, SolverStatus.NUMERICAL_FAILURE)
    if status is not SolverStatus.OPTIMAL or sol is None:
        why = exc_text or f"The relaxation is {prob_status} (Clarabel)."
        if upper_bound is not None and tighten:
            # the cut's intervals can be too narrow for Clarabel: the bound without the cut
            # is still a bound (a weaker one), which is what the caller then gets
            rel = solve_relaxation(
                problem, tol, max_iter, tighten=True, vertices=vertices, group_box=group_box
            )
            return dataclasses.replace(rel, message=f"{rel.message} (without the cut: {why})")
        return empty(status, why, t0)
    return _solution(
        problem, tree, status, prob_status, prob_value / used_scale,
        [var.value(sol) for var in variables], probes, sol, (build, solve),
    )  # fmt: skip


def _solution(
    problem: DispatchProblem,
    tree: RelaxationTree,
    status: SolverStatus,
    prob_status: str,
    bound: float,
    variables: list[Any],
    probes: list[_Probe],
    sol: FloatArray,
    times: tuple[float, float],
) -> RelaxationResult:
    """:class:`RelaxationResult` of a solved relaxation (``variables``' values as
    solve_relaxation lists them; ``sol`` the cone program's solution, which ``probes`` are read
    at; ``times`` its build and solve times [s])."""
    park = problem.park
    P, Q, ell, v, pg, qg, pd, qd = variables
    f = tree.parent
    base = park.s_mva
    pv, qv, lv, vv = P, Q, ell, v
    vf = vv[f]
    with np.errstate(divide="ignore", invalid="ignore"):
        excess = np.maximum(lv - (pv**2 + qv**2) / vf, 0.0)[tree.edge_of]  # per park branch
        slack_rel = np.where(vf * lv > 0, (vf * lv - pv**2 - qv**2) / (vf * lv), 0.0)
    note = " (Clarabel: optimal_inaccurate)" if prob_status == "optimal_inaccurate" else ""
    return RelaxationResult(
        status=status,
        message=TERMINATION_MESSAGES[status] + note,
        bound=bound,
        p_mw=pg * base,
        q_mvar=qg * base,
        v_pu=np.sqrt(np.maximum(vv, 0.0)),
        pcc_p_mw=float(pd[0]) * base,
        pcc_q_mvar=float(qd[0]) * base,
        branch_names=park.branch_names,
        fictitious_loss_kw=tree.share_r * excess * base * 1e3,
        fictitious_q_kvar=tree.share_x * excess * base * 1e3,
        cone_slack_rel=np.maximum(slack_rel, 0.0)[tree.edge_of],
        build_time_s=times[0],
        solve_time_s=times[1],
        edge_excess_pu=np.maximum(lv - (pv**2 + qv**2) / vf, 0.0),
        group_q_pu=(gv := _group_values(probes, sol))[0],
        group_gap_pu=gv[1],
    )


def _tightening(
    fb: FlowBounds, tree: RelaxationTree, P: Affine, Q: Affine, ell: Affine, v: Affine
) -> list[Affine]:
    """Valid inequalities of the relaxation from :class:`FlowBounds` (bound tightening).

    With P_t = P - r l, Q_t = Q - x l at the child end and v_t the child's v:

    * the bounds on P_t, Q_t and l;
    * |S_t|^2 = v_t l bounded above by the concave envelope of P_t^2 + Q_t^2 over those bounds
      (the secant y^2 <= (lo + hi) y - lo hi of each), with v_t l bounded below by its
      McCormick under-estimators v_lo l and v_hi l + l_hi v_t - v_hi l_hi.

    The relaxation's cone bounds l from below only: where eq. (1) rewards losses (a park over its
    request, every turbine at Pmin) it raises l above any AC current (fictitious losses); these
    inequalities cap l by what the limits (6)-(8) allow. (Cf. Coffrin, Hijazi, Van Hentenryck,
    "Strengthening convex relaxations with bound tightening for power network optimization",
    CP 2015: the same idea on the bus injection model's W variables.) Returns rows >= 0.
    """
    r, x, f, t = tree.r, tree.x, tree.parent, tree.child
    # the child end (P_t, Q_t, v_t) and the from end (P_f = P_t + r l, Q_f = Q_t + x l, v_f):
    # |S|^2 = v l at both; at the grid bus v_f is fixed and the from end's envelope is exact
    # in v (the substation transformers carried the largest fictitious losses without it)
    ends = (
        (
            P - ell * r,
            Q - ell * x,
            t,
            fb.pt_lo,
            fb.pt_hi,
            fb.qt_lo,
            fb.qt_hi,
        ),
        (P, Q, f, fb.pf_lo, fb.pf_hi, fb.qf_lo, fb.qf_hi),
    )
    ls = np.maximum(fb.l_hi, 1e-300)
    cons: list[Affine] = [1.0 - ell * (1 / ls)]
    for p_e, q_e, bus, p_lo, p_hi, q_lo, q_hi in ends:
        cons += _envelope(
            p_e,
            q_e,
            v[bus],
            ell,
            (p_lo, p_hi, q_lo, q_hi),
            fb.v_lo[bus],
            fb.v_hi[bus],
            fb.l_hi,
            fb.l_lo,
        )
    return cons


#: what the vertex rows leave to read at the solution: per group edge its r + x, its group,
#: and the expressions Y_e, S_e and the groups' summed Q
_Probe = tuple[FloatArray, IntArray, Any, Any, Any]

#: a group of the vertex rows has at most this many turbines (2^n vertices each): the ROWP's
#: strings carry 4-7 turbines (655 A cables), so each string is one group
VERTEX_TURBINES = 8


def vertex_groups(park: Park, tree: RelaxationTree) -> tuple[np.ndarray, list[int]]:
    """Per edge, which turbines its subtree holds (edges x turbines, bool), and the groups of
    :func:`_vertex_rows`: the highest edges whose subtree holds 2..VERTEX_TURBINES turbines."""
    nb, ne = park.n_bus, tree.n_edge
    below = np.zeros((nb, park.n_turbine), dtype=bool)
    below[park.turbine_bus, np.arange(park.n_turbine)] = True
    sub = np.zeros((ne, park.n_turbine), dtype=bool)
    for e in range(ne - 1, -1, -1):  # leaves first
        sub[e] = below[tree.child[e]]
        below[tree.parent[e]] |= sub[e]
    n = sub.sum(axis=1)
    edge_into = np.full(nb, -1)
    edge_into[tree.child] = np.arange(ne)
    groups = []
    for e in range(ne):
        up = edge_into[tree.parent[e]]
        if 2 <= n[e] <= VERTEX_TURBINES and (up < 0 or n[up] > VERTEX_TURBINES):
            groups.append(e)
    return sub, groups


def rounded_injections(
    problem: DispatchProblem, rel: RelaxationResult
) -> tuple[FloatArray, FloatArray] | None:
    """(pg, qg) [pu]: the relaxation's injections with each group of :func:`vertex_groups`
    (a string of 2..VERTEX_TURBINES turbines) all at one Q limit, None where the park is no
    tree. The relaxation's strings are mixtures of "all at -Qmax" and "all at +Qmax"
    (:func:`_vertex_rows`: a knapsack's fractional items); each string's share of "all at
    +Qmax" is the mean of its turbines' (q - Qmin) / (Qmax - Qmin), and as many strings go up
    as the shares sum to, those of the largest shares (the knapsack's rounding: the
    relaxation's net reactive power kept), the rest down; a turbine in no group keeps the
    relaxation's Q, and P is the relaxation's. A start for our IPM where P lies below sum Pmin
    (the sign choice of docs/ipm.md "Far below Pmin"): the branch and bound's first upper bound
    (relaxation_bnb.py) and a start of ``starts="auto"`` (dispatch/solvers/multistart.py)."""
    tree = relaxation_tree(problem.park)
    if tree is None:
        return None
    sub, groups = vertex_groups(problem.park, tree)
    base = problem.park.s_mva
    p, q = rel.p_mw / base, rel.q_mvar / base
    lo, hi = np.asarray(problem.q_min_pu), np.asarray(problem.q_max_pu)
    if not groups:
        return p, q
    member = sub[groups].astype(float)  # groups x turbines
    share = (q - lo) / np.maximum(hi - lo, 1e-12)
    frac = (member @ share) / member.sum(axis=1)
    up = np.zeros(len(groups), dtype=bool)
    up[np.argsort(-frac)[: round(float(np.sum(frac)))]] = True
    # the groups are disjoint (each the highest edge of its size on its path)
    return p, np.where(member[up].any(axis=0), hi, np.where(member.any(axis=0), lo, q))


def _vertex_rows(
    prog: ConeProgram,
    problem: DispatchProblem,
    tree: RelaxationTree,
    fb: FlowBounds,
    variables: tuple[Affine, Affine, Affine, Affine, Affine],
    group_box: tuple[FloatArray, FloatArray] | None,
    on: bool = True,
) -> list[_Probe]:
    """The reactive flows of a string bounded jointly: a tighter upper estimate of Q_t^2.

    In a group G of turbines (a string, :func:`vertex_groups`) every edge e carries
    Q_t(e) = -S_e + rho_e, S_e the sum of its subtree's turbine Q and rho_e = -sum b v +
    sum x l its charging and internal reactive losses. Any q in the turbines' box is a convex
    combination sum_j lam_j q^(j) of its 2^n vertices, so by Jensen S_e^2 <= Y_e =
    sum_j lam_j (S_e^(j))^2 with the same lam for every edge of the string: the concave
    envelope of the string's loss over the box, where each edge's own secant
    (:func:`_tightening`) lets every edge of a string carry its largest |Q| at once (the
    turbines pulling both ways, the cables loaded as if all pulled one way). Then

        Q_t^2 = S^2 - 2 S rho + rho^2 <= Y - 2 w + secant(rho),

    w >= S rho's McCormick under-estimators, and v_t l = P_t^2 + Q_t^2 <= secant(P_t) + that,
    with v_t l's McCormick under-estimators as in :func:`_envelope`. Valid at every AC point,
    so the bound stays a bound. ``group_box``: each group's summed Q held to [lo, hi] (a
    branch-and-bound node's), the vertices then those of the box cut by it
    (:func:`string_vertices`). ``variables``: (P, Q, l, v, q_g). Adds the rows (stacked
    over the groups) and the variables lam, w to ``prog`` and returns what
    :class:`RelaxationResult`'s group fields are read from; nothing where ``on`` is False."""
    import scipy.sparse as sp

    P, Q, ell, v, qg = variables
    park = problem.park
    sub, groups = vertex_groups(park, tree)
    if not groups or not on:
        return []
    nb = park.n_bus
    b_bus = np.zeros(nb)
    np.add.at(b_bus, tree.parent, tree.b / 2)
    np.add.at(b_bus, tree.child, tree.b / 2)
    bv = np.sort(np.stack([b_bus * fb.v_lo, b_bus * fb.v_hi]), axis=0)
    xl = np.sort(np.stack([tree.x * fb.l_lo, tree.x * fb.l_hi]), axis=0)
    acc = -bv[::-1].copy()  # rho's [lo, hi] accumulated per bus over its subtree
    rho = np.zeros((2, tree.n_edge))
    for e in range(tree.n_edge - 1, -1, -1):
        rho[:, e] = acc[:, tree.child[e]]
        acc[:, tree.parent[e]] += acc[:, tree.child[e]] + xl[:, e]
    nt, kk = park.n_turbine, len(groups)
    vq, gi, yy, mm, edges, e_group, s_lo, s_hi = ([] for _ in range(8))
    a_rows, bounds, m0 = [], [], 0
    for k, g in enumerate(groups):  # the groups' matrices, stacked
        turb = np.flatnonzero(sub[g])
        q_lo, q_hi = problem.q_min_pu[turb], problem.q_max_pu[turb]
        a, b = (q_lo.sum(), q_hi.sum()) if group_box is None else (group_box[0][k], group_box[1][k])
        bounds.append((a, b, max(float(q_hi.sum() - q_lo.sum()), 1e-12)))
        a_rows.append(sub[g].astype(float))
        vert = string_vertices(q_lo, q_hi, a, b)  # none: the sum rows below are infeasible
        m = vert.shape[1]
        cols = np.arange(m0, m0 + m)
        vq.append((np.repeat(turb, m), np.tile(cols, turb.size), vert.ravel()))
        gi.append((np.full(m, k), cols, np.ones(m)))
        # the edges below g's top, g included: their turbines are some of g's
        e_k = np.flatnonzero(sub.any(axis=1) & ~(sub & ~sub[g]).any(axis=1))
        member = sub[e_k][:, turb].astype(float)  # edges x group turbines
        s_vert = member @ vert  # S_e at each vertex
        edges.append(e_k)
        e_group.append(np.full(e_k.size, k))
        yy.append((s_vert**2, cols))
        mm.append(sub[e_k].astype(float))
        s_lo.append(s_vert.min(axis=1) if m else np.zeros(e_k.size))
        s_hi.append(s_vert.max(axis=1) if m else np.zeros(e_k.size))
        m0 += m
    e_all = np.concatenate(edges)
    ne_g = e_all.size
    lam = prog.variable(max(m0, 1), nonneg=True)
    v_q = _stack(vq, (nt, max(m0, 1)))
    g_m = _stack(gi, (kk, max(m0, 1)))
    y_parts, r0 = [], 0
    for vals, cols in yy:  # (edges x vertices) blocks at their rows and columns
        ii, jj = np.indices(vals.shape).reshape(2, -1)
        y_parts.append((ii + r0, cols[jj], vals[ii, jj]))
        r0 += vals.shape[0]
    y_m = _stack(y_parts, (ne_g, max(m0, 1)))
    in_group = np.flatnonzero(np.vstack(a_rows).any(axis=0))
    qs = np.maximum(problem.q_max_pu - problem.q_min_pu, 1e-12)[in_group]
    a_m = sp.csr_matrix(np.vstack(a_rows))
    lo_s, hi_s, span = (np.array(col) for col in zip(*bounds, strict=True))
    g_sum = lin(a_m, qg)
    # each row divided by its size, as in _envelope (Clarabel's tolerances are absolute)
    prog.ge((g_sum - lo_s) * (1 / span))
    prog.ge((hi_s - g_sum) * (1 / span))
    prog.eq(lin(g_m, lam) - 1.0)
    prog.eq((qg[in_group] - lin(v_q, lam)[in_group]) * (1 / qs))
    y = lin(y_m, lam)
    s_e = lin(sp.csr_matrix(np.vstack(mm)), qg)
    s_lo_a, s_hi_a = np.concatenate(s_lo), np.concatenate(s_hi)
    r_lo, r_hi = rho[0, e_all], rho[1, e_all]
    rho_e = Q[e_all] - ell[e_all] * tree.x[e_all] + s_e
    w = prog.variable(ne_g)
    ls = np.maximum(fb.l_hi[e_all], 1e-300)
    prog.ge((w - rho_e * s_lo_a - s_e * r_lo + s_lo_a * r_lo) * (1 / ls))
    prog.ge((w - rho_e * s_hi_a - s_e * r_hi + s_hi_a * r_hi) * (1 / ls))
    p_lo, p_hi = fb.pt_lo[e_all], fb.pt_hi[e_all]
    pt = P[e_all] - ell[e_all] * tree.r[e_all]
    upper = pt * (p_lo + p_hi) - p_lo * p_hi + y - 2 * w + rho_e * (r_lo + r_hi) - r_lo * r_hi
    v_t = v[tree.child[e_all]]
    for v_b, l_b in ((fb.v_hi, fb.l_hi), (fb.v_lo, fb.l_lo)):
        vb, lb = v_b[tree.child[e_all]], l_b[e_all]
        under = ell[e_all] * vb + v_t * lb - vb * lb
        prog.ge((upper - under) * (1 / ls))
    weights = tree.r[e_all] + tree.x[e_all]
    return [(weights, np.concatenate(e_group), y, s_e, g_sum)]


def _stack(parts: list[tuple[IntArray, IntArray, FloatArray]], shape: tuple[int, int]) -> Any:
    """(rows, columns, values) triplets with global indices as one CSR matrix of ``shape``."""
    import scipy.sparse as sp

    rows, cols, vals = (np.concatenate([p[k] for p in parts]) for k in range(3))
    return sp.csr_matrix((vals, (rows.astype(np.int64), cols.astype(np.int64))), shape=shape)


def string_vertices(q_lo: FloatArray, q_hi: FloatArray, a: float, b: float) -> FloatArray:
    """The vertices (columns) of {q : q_lo <= q <= q_hi, a <= sum q <= b} [pu]: the box's
    corners with a sum inside [a, b], and the points where an edge of the box (all but one
    coordinate at a limit) crosses sum q = a or sum q = b. At most 2^n + n 2^n."""
    n = q_lo.size
    bits = (np.arange(2**n)[None, :] >> np.arange(n)[:, None]) & 1
    corners = np.where(bits == 1, q_hi[:, None], q_lo[:, None])
    tol = 1e-12 * max(1.0, float(np.max(np.abs(corners))))
    sums = corners.sum(axis=0)
    out = [corners[:, (sums >= a - tol) & (sums <= b + tol)]]
    for i in range(n):
        others = sums - corners[i]  # every corner's sum without coordinate i
        for target in (a, b):
            qi = target - others
            ok = (qi > q_lo[i] + tol) & (qi < q_hi[i] - tol)
            pts = corners[:, ok].copy()
            pts[i] = qi[ok]
            out.append(pts)
    vert = np.concatenate(out, axis=1)
    return np.unique(np.round(vert, 15), axis=1) if vert.size else vert


def _group_values(
    probes: list[_Probe], sol: FloatArray
) -> tuple[FloatArray | None, FloatArray | None]:
    """:class:`RelaxationResult`'s group fields at the solution ``sol`` (None without vertex
    rows)."""
    if not probes:
        return None, None
    w, e_group, y, s_e, g_sum = probes[0]
    total = g_sum.value(sol)
    excess = w * np.maximum(y.value(sol) - s_e.value(sol) ** 2, 0.0)
    return total, np.bincount(e_group, weights=excess, minlength=total.size).astype(float)


def _envelope(
    p: Affine,
    q: Affine,
    v_end: Affine,
    ell: Affine,
    box: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    v_lo: FloatArray,
    v_hi: FloatArray,
    l_hi: FloatArray,
    l_lo: FloatArray,
) -> list[Affine]:
    """Rows (>= 0) of :func:`_tightening` at one end of every edge: p, q within ``box`` =
    (p_lo, p_hi, q_lo, q_hi), and v l = p^2 + q^2 <= secant(p) + secant(q), with v l bounded
    below by its McCormick under-estimators v_lo l + l_lo v - v_lo l_lo and
    v_hi l + l_hi v - v_hi l_hi."""
    p_lo, p_hi, q_lo, q_hi = box
    secant = p * (p_lo + p_hi) - p_lo * p_hi + q * (q_lo + q_hi) - q_lo * q_hi
    # each row divided by its size (l_hi, the flows' range): Clarabel's feasibility tolerance
    # is absolute, and rows of ~1e-5 pu^2 (a 2 MW turbine on 100 MVA) ended optimal_inaccurate
    ls = np.maximum(l_hi, 1e-300)
    ps = np.maximum(p_hi - p_lo, 1e-12)
    qs = np.maximum(q_hi - q_lo, 1e-12)
    return [
        (p - p_lo) * (1 / ps),
        (p_hi - p) * (1 / ps),
        (q - q_lo) * (1 / qs),
        (q_hi - q) * (1 / qs),
        (secant - ell * v_hi - v_end * l_hi + v_hi * l_hi) * (1 / ls),
        (secant - ell * v_lo - v_end * l_lo + v_lo * l_lo) * (1 / ls),
    ]


def _solve_scaled(
    prog: ConeProgram, sf: float, tol: float, max_iter: int, guess: float | None = None
) -> tuple[str, float, float, FloatArray | None]:
    """Up to two passes: the first finds the order of magnitude of the optimum; the second
    solves with the objective scaled to ~1 there, so that Clarabel's relative tolerances
    resolve the loss term (~1e-7 pu^2 in the paper's case b) instead of the whole objective.
    ``guess``: a value the optimum is near [pu^2] (an objective cut's, which is above it and,
    in a branch and bound, within a few per cent of it): the first pass is then scaled by it
    and the second is needed only where the optimum is a decade off. Returns Clarabel's status
    (:data:`windcli.dispatch.relaxation_cone.CLARABEL_STATUS`), the scaled optimal value, the
    scale it was solved with and the solution (None without one)."""

    def scale_for(value: float) -> float:
        return float(np.clip(1.0 / value, sf, 1e3 * sf)) if value > 0 else sf

    first = sf if guess is None or not math.isfinite(guess) else scale_for(guess)
    status, value, sol = prog.solve(first, tol, max_iter)
    if status not in ("optimal", "optimal_inaccurate"):
        return status, value, first, sol
    target = scale_for(value / first)
    if abs(np.log10(target / first)) < 1:
        return status, value, first, sol  # already well scaled
    status2, value2, sol2 = prog.solve(target, tol, max_iter)
    if status2.startswith("solver_error"):
        return status, value, first, sol  # keep the first pass
    return status2, value2, target, sol2


#: Clarabel's statuses after which the vertex rows are kept (an infeasible node stays one)
_KEEP_VERTICES = ("optimal", "optimal_inaccurate", "infeasible", "infeasible_inaccurate")

_STATUS = {
    "optimal": SolverStatus.OPTIMAL,
    "optimal_inaccurate": SolverStatus.OPTIMAL,
    "infeasible": SolverStatus.INFEASIBLE,
    "infeasible_inaccurate": SolverStatus.INFEASIBLE,
    "unbounded": SolverStatus.UNBOUNDED,
    "unbounded_inaccurate": SolverStatus.UNBOUNDED,
    "user_limit": SolverStatus.ITERATION_LIMIT,
}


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

"""Benchmark: the branch-flow relaxation's gap, plain, tightened and cut, on one request.

Run from the repository root (the figures of docs/crosscheck.md, "Gaps before and after")::

    python benchmarks/bench_relaxation_gap.py data/rowp_regular.toml 400 -150 b 8
    python benchmarks/bench_relaxation_gap.py paper 2.4 -0.6 b - --search 20

Arguments: park (a park file, or ``paper``), P request [MW], Q request [MVAr], case (a or b),
available power per turbine Po [MW] (``-``: the park's default wind), ``--search SECONDS``:
the branch and bound's time budget (default 20; 0: none). Solves eq. (1) as the paper writes
it with our IPM and IPOPT (where installed), then the relaxation four ways: ``tighten=False``
(Farivar & Low's), tightened (bounds and envelopes), tightened with the objective cut at the
best verified objective, and that with the strings' vertex rows (``vertices=True``); then the
branch and bound (windcli/dispatch/relaxation_bnb.py) from the last. Prints each bound, its
gap to the best objective (absolute [pu^2] and relative), the largest fictitious losses and
the wall time, and the search's time per node (its wall time, the IPM's rounded start
included, over the relaxations it solved after the root). Figures, not assertions.
"""

from __future__ import annotations

import argparse
import importlib.util
import time

import numpy as np

from windcli.dispatch import Request, Weights, resolve_availability, solve_dispatch
from windcli.dispatch.problem import DispatchProblem
from windcli.dispatch.relaxation import relaxation_tree, solve_relaxation, vertex_groups
from windcli.dispatch.relaxation_bnb import branch_and_bound
from windcli.network.park import load_park


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("park")
    ap.add_argument("p_mw", type=float)
    ap.add_argument("q_mvar", type=float)
    ap.add_argument("case", choices=["a", "b"])
    ap.add_argument("po_mw")
    ap.add_argument("--search", type=float, default=20.0)
    a = ap.parse_args()
    park = load_park() if a.park == "paper" else load_park(a.park)
    po = None if a.po_mw == "-" else [float(a.po_mw)]
    av = resolve_availability(park, available_mw=po)
    w, req = Weights.case(a.case), Request(a.p_mw, a.q_mvar)
    prob = DispatchProblem(park, req, w, av.p_max_mw, av.p_min_mw, av.q_min_mvar, av.q_max_mvar)
    solvers = ["ipm"] + (["ipopt"] if importlib.util.find_spec("casadi") else [])
    objs = {}
    q_ipm = np.full(park.n_turbine, np.nan)
    for s in solvers:
        r = solve_dispatch(park, req, w, av, solver=s, objective="paper")
        objs[s] = (r.objective, r.status.value)
        q_ipm = r.q_mvar if s == "ipm" else q_ipm
        print(f"{s}: {r.status.value}, eq. (1) = {r.objective:.6e} pu^2")
    ok = [o for o, st in objs.values() if st == "optimal"]
    if not ok:
        print("no verified optimum: no gap")
        return
    best = min(ok)
    variants = {
        "plain": {"tighten": False},
        "tightened": {},
        "tightened + cut": {"upper_bound": best},
        "+ vertex rows": {"upper_bound": best, "vertices": True},
    }
    for name, kw in variants.items():
        t0 = time.perf_counter()
        rel = solve_relaxation(prob, **kw)  # type: ignore[arg-type]
        wall = time.perf_counter() - t0
        gap = best - rel.bound
        print(
            f"{name:>16}: bound {rel.bound:.6e}, gap {gap:.3e} pu^2 = "
            f"{gap / max(abs(best), 1e-14):.3e} rel; max fictitious "
            f"{np.max(rel.fictitious_loss_kw):.3g} kW, {np.max(rel.fictitious_q_kvar):.3g} kVAr; "
            f"{wall:.2f} s ({rel.message})"
        )
    _strings(prob, q_ipm, rel.q_mvar)
    if a.search > 0:
        bb = branch_and_bound(prob, best, time_limit_s=a.search, root=rel)
        per_node = bb.time_s / max(bb.nodes - 1, 1)  # the root was solved above
        print(
            f"{'branch and bound':>16}: bound {bb.bound:.6e}; {bb.message}; {per_node:.2f} s a node"
        )


def _strings(prob: DispatchProblem, q_ipm: np.ndarray, q_rel: np.ndarray) -> None:
    """Per string (a group of the vertex rows): its turbines' Q [MVAr] in our IPM's answer and
    in the last relaxation's point (docs/crosscheck.md, "What the tightened relaxation still
    leaves")."""
    park = prob.park
    tree = relaxation_tree(park)
    if tree is None:
        return
    sub, groups = vertex_groups(park, tree)
    top = {int(e): park.branch_names[k] for k, e in reversed(list(enumerate(tree.edge_of)))}
    print("strings (Q per turbine [MVAr]: ipm | relaxation):")
    for g in groups:
        t = sub[g]
        print(f"  {top[g]:>8} ({int(t.sum())}): {np.round(q_ipm[t], 2)} | {np.round(q_rel[t], 2)}")


if __name__ == "__main__":
    main()

"""Benchmark: the branch-flow relaxation's gap, plain, tightened and cut, on one request.

Run from the repository root (the figures of docs/crosscheck.md, "Gaps before and after")::

    python benchmarks/bench_relaxation_gap.py data/rowp_regular.toml 400 -150 b 8
    python benchmarks/bench_relaxation_gap.py paper 2.4 -0.6 b -

Arguments: park (a park file, or ``paper``), P request [MW], Q request [MVAr], case (a or b),
available power per turbine Po [MW] (``-``: the park's default wind). Solves eq. (1) as the
paper writes it with our IPM and IPOPT (where installed), then the relaxation three ways:
``tighten=False`` (Farivar & Low's), tightened (bounds and envelopes), and tightened with the
objective cut at the best verified objective. Prints each bound, its gap to the best objective
(absolute [pu^2] and relative), the largest fictitious losses and the wall time. Figures, not
assertions.
"""

from __future__ import annotations

import argparse
import importlib.util
import time

import numpy as np

from windcli.dispatch import Request, Weights, resolve_availability, solve_dispatch
from windcli.dispatch.problem import DispatchProblem
from windcli.dispatch.relaxation import solve_relaxation
from windcli.network.park import load_park


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("park")
    ap.add_argument("p_mw", type=float)
    ap.add_argument("q_mvar", type=float)
    ap.add_argument("case", choices=["a", "b"])
    ap.add_argument("po_mw")
    a = ap.parse_args()
    park = load_park() if a.park == "paper" else load_park(a.park)
    po = None if a.po_mw == "-" else [float(a.po_mw)]
    av = resolve_availability(park, available_mw=po)
    w, req = Weights.case(a.case), Request(a.p_mw, a.q_mvar)
    prob = DispatchProblem(park, req, w, av.p_max_mw, av.p_min_mw, av.q_min_mvar, av.q_max_mvar)
    solvers = ["ipm"] + (["ipopt"] if importlib.util.find_spec("casadi") else [])
    objs = {}
    for s in solvers:
        r = solve_dispatch(park, req, w, av, solver=s, objective="paper")
        objs[s] = (r.objective, r.status.value)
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


if __name__ == "__main__":
    main()

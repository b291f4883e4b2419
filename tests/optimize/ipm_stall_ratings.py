"""The IPM's stall on the machine capability with branch rating rows (docs/ipm.md, "Rating
rows with the machine capability"): a reproduction, not a test.

The family: the derated 2 x 4 park of tests/dispatch/test_ratings_bind.py (``_park()``, F1Z1
rated 2.3 MVA), the PCC chart's range solves (max and min P_d, Q free) with the machine
capability (six general inequalities per turbine, windcli/capability/machine.py) and the
rating rows of every rated branch (windcli/dispatch/variants/ratings.py, ``with_ratings``), at
0.95, 1.0 and 1.05 pu grid voltage, the least P_d from the chart's three starts: 12 problems.

    python tests/optimize/ipm_stall_ratings.py                    # status and iterations
    python tests/optimize/ipm_stall_ratings.py --show 0.95 hi     # one run's history
    python tests/optimize/ipm_stall_ratings.py --form inequality  # the rows as inequalities
    python tests/optimize/ipm_stall_ratings.py --ipopt            # IPOPT (CasADi) beside
    python tests/optimize/ipm_stall_ratings.py --scaled           # j's scale declared

(from the repository root, PYTHONPATH=. OPENBLAS_NUM_THREADS=1). ``--form`` chooses the rows'
form (windcli/dispatch/variants/ratings.py, "Two forms"): "auto" (the default) the one the
chart gives them (``rating_form``), "variable" the loading j with its equality and bound,
"inequality" |I|^2 / I_max^2 - 1 <= 0 (IPOPT's reference form, windcli/capability/chart_ipopt.py).
``--scaled`` has the variable form's rows declare their loadings' scales to the IPM
(``RatedDispatchProblem(..., scaled=True)``; docs/ipm.md, "Variable scaling").
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.dispatch.test_ratings_bind import _avail, _park
from windcli.capability.chart import ChartModel, _low_starts, build_chart_model
from windcli.capability.machine import machine_arrays
from windcli.dispatch.variants.ratings import RATING_FORMS, RatedDispatchProblem, rated_branches
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.serial import solve_ipm
from windcli.optimize.nlp import NonlinearProgram

V_GRID = (0.95, 1.0, 1.05)


def problems(
    form: str, scaled: bool = False
) -> list[tuple[float, str, ChartModel, NonlinearProgram, Any]]:
    """(grid voltage, name, model, problem, start) of the 12 range solves, with the rating
    rows in ``form`` ("auto": the one :func:`rating_form` gives the chart), their loadings'
    scales declared where ``scaled`` (the variable form)."""
    park = _park()
    avail = _avail(park)
    rated = [int(k) for k in rated_branches(park)]
    machine = machine_arrays(park, avail)
    out: list[tuple[float, str, ChartModel, NonlinearProgram, Any]] = []
    for v in V_GRID:
        free = build_chart_model(park, avail, v, "machine", machine)
        model = free.holding(rated)
        if form != "auto" or scaled:  # the rows asked for, in place of the chart's own
            base = RatedDispatchProblem(
                free.network, np.array(rated), "variable" if form == "auto" else form, scaled
            )
            model = dataclasses.replace(model, base=base)
        starts = [("hi", -1.0, None)] + [
            (f"lo{i}", 1.0, x0) for i, x0 in enumerate(_low_starts(model))
        ]
        for name, sense, x0 in starts:
            out.append((v, name, model, model.problem("p", sense), x0))
    return out


def _history(res: Any) -> None:
    print("  it    objective        pr       du       mu     sigma    a_p      a_d     dw  bt")
    for h in res.history:
        print(
            f"{h.iteration:4d} {h.objective: .10e} {h.primal_infeasibility:.2e} "
            f"{h.dual_infeasibility:.2e} {h.complementarity:.2e} {h.sigma:.2e} "
            f"{h.alpha_primal:.2e} {h.alpha_dual:.2e} {h.delta_w:.1e} {h.backtracks:2d} "
            f"{h.phase}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--form", choices=("auto", *RATING_FORMS), default="auto")
    ap.add_argument("--scaled", action="store_true", help="declare j's scales to the IPM")
    ap.add_argument("--max-iter", type=int, default=150)
    ap.add_argument("--show", nargs=2, metavar=("V", "NAME"), help="print this run's history")
    ap.add_argument("--ipopt", action="store_true", help="IPOPT on the same problems")
    args = ap.parse_args()
    show = None if args.show is None else (float(args.show[0]), args.show[1])
    ipopt: dict[float, Any] = {}
    for v, name, model, prob, x0 in problems(args.form, args.scaled):
        t = time.perf_counter()
        res = solve_ipm(prob, IPMOptions(max_iter=args.max_iter), x0=x0)
        dt = time.perf_counter() - t
        line = f"{v:4.2f} {name:3s} {res.status!s:18s} {res.iterations:4d} it {res.objective: .10f}"
        if args.ipopt:
            from windcli.capability.chart_ipopt import ChartIpopt

            if v not in ipopt:
                ipopt[v] = ChartIpopt(model, target="p")
            end = ipopt[v].solve(0.0, -1.0 if name == "hi" else 1.0, x0)
            p_d = float(end.x[model.base.layout.pd])
            line += f"  ipopt {end.return_status} {end.iterations} it {p_d:.10f}"
        print(f"{line}  ({dt:.2f} s)", flush=True)
        if show == (v, name):
            _history(res)


if __name__ == "__main__":
    main()

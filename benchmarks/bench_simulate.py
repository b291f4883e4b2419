"""Benchmark: wall time of ``windcli.dynamics.simulate`` for 30 s of simulated time.

Run from the repository root::

    python benchmarks/bench_simulate.py [--sizes 50 200] [--step 0.01] [--t-end 30]
        [--models reduced third-order]

Parks: the paper's (5 turbines, case b, 2.5 MW / 1.0 MVAr at 5 s) and generated parks
(``generate_park_doc(n_feeders, per_feeder)``, 10 turbines per feeder, 12 m/s everywhere, request
0.88 sum(Po) MW and 0.2 MVAr per turbine at 5 s, case b). Reported: the wall time of the whole
simulate call (the dispatch and the initial power flow included) and of the dispatch alone, the
step, Newton iterations and Jacobian factorisations, and the time per turbine and simulated
second, for each turbine model (``windcli simulate --dfig``). Written to
benchmarks/results/simulate.json. A figure, not an assertion.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from windcli.dispatch import Request, Weights, resolve_availability, solve_dispatch
from windcli.dynamics.simulate import MODELS, RequestEvent, WindSchedule, simulate
from windcli.network.generate import generate_park_doc
from windcli.network.park import Park, load_park, park_from_dict

PO_12_MW = 0.5685  # Po at 12 m/s (sec. III-A)


def case(
    park: Park, request: RequestEvent, step: float, t_end: float, model: str
) -> dict[str, object]:
    w = Weights.case("b")
    t0 = time.perf_counter()
    solve_dispatch(park, Request(request.p_mw, request.q_mvar), w, resolve_availability(park))
    t_dispatch = time.perf_counter() - t0
    r = simulate(
        park,
        requests=[request],
        weights=w,
        wind=WindSchedule.constant([12.0], park.n_turbine),
        t_end_s=t_end,
        step_s=step,
        model=model,
    )
    return {
        "park": park.name,
        "model": model,
        "turbines": park.n_turbine,
        "buses": park.n_bus,
        "status": r.status,
        "step_s": step,
        "t_end_s": t_end,
        "steps": int(r.t_s.size - 1),
        "wall_time_s": r.wall_time_s,
        "dispatch_time_s": t_dispatch,
        "newton_iterations": r.newton_iterations,
        "factorizations": r.factorizations,
        "us_per_turbine_per_step": 1e6 * r.wall_time_s / park.n_turbine / max(r.t_s.size - 1, 1),
        "pcc_final_mw": float(r.pcc_p_mw[-1]),
        "pcc_request_mw": request.p_mw,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[50, 200])
    ap.add_argument("--step", type=float, default=0.01)
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--models", nargs="*", default=list(MODELS), choices=MODELS)
    args = ap.parse_args()
    rows = []
    for model in args.models:
        rows.append(case(load_park(), RequestEvent(5.0, 2.5, 1.0), args.step, args.t_end, model))
        for n in args.sizes:
            doc = generate_park_doc(max(1, n // 10), min(n, 10), name=f"generated-{n}")
            src = f"generate_park_doc({max(1, n // 10)}, {min(n, 10)})"
            park = park_from_dict(doc, source=src)
            nt = park.n_turbine
            req = RequestEvent(5.0, 0.88 * nt * PO_12_MW, 0.2 * nt)
            rows.append(case(park, req, args.step, args.t_end, model))
    table = Table(title=f"windcli simulate: {args.t_end:g} s simulated, step {args.step:g} s")
    for col in (
        "park",
        "model",
        "turbines",
        "status",
        "wall (s)",
        "dispatch (s)",
        "Newton",
        "LU",
        "us/turbine/step",
    ):
        table.add_column(col, justify="left" if col in ("park", "model", "status") else "right")
    for r in rows:
        table.add_row(
            str(r["park"]),
            str(r["model"]),
            str(r["turbines"]),
            str(r["status"]),
            f"{r['wall_time_s']:.3f}",
            f"{r['dispatch_time_s']:.3f}",
            str(r["newton_iterations"]),
            str(r["factorizations"]),
            f"{r['us_per_turbine_per_step']:.1f}",
        )
    Console().print(table)
    out = Path(__file__).parent / "results" / "simulate.json"
    out.parent.mkdir(exist_ok=True)
    meta = {
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "machine": platform.machine(),
        "platform": platform.platform(),
    }
    out.write_text(json.dumps({"meta": meta, "runs": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()

"""Benchmark: the PCC P-Q chart by our interior point method against IPOPT, point for point.

Run from the repository root::

    python benchmarks/bench_capability.py [--points 50] [--sizes 5 200] [--q-capability box]

For the paper's park (5 turbines, 12 m/s) and a generated park of 200 turbines (20 radial feeders
of 10, every turbine available 0.5685 MW), at grid voltages 0.95, 1.0 and 1.05 pu, the chart at
``--points`` PCC powers across the deliverable range (the two ends are the range solves
themselves, so the points between them are the ones timed). Each point is two problems
(least and largest PCC Q with the PCC P fixed), each solved from the same starts by both
solvers: the previous point's solution (warm), the heuristic fill and the problem's initial point
(cold); the best is kept (docs/capability.md, "Local optima").

* ours: :func:`windcli.capability.chart.capability_chart`, the solve times of every start
  (``solve_ipm`` including its own set-up per call);
* IPOPT: :class:`windcli.capability.chart_ipopt.ChartIpopt` (one CasADi build per voltage, not
  timed per point; its build time is reported apart), the IPOPT calls of every start.

Both are timed in the same run on the same points. The table gives, per park and voltage, the
time per point (both ends, all starts) of each solver, their ratio, the iterations per point and
the largest difference between the two charts [MVAr]. Results go to
benchmarks/results/capability.json. A figure, not an assertion.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from windcli.capability.chart import STARTS, build_chart_model, capability_chart
from windcli.network.generate import generate_park_doc
from windcli.network.park import load_park, park_from_dict
from windcli.resource.availability import resolve_availability

VOLTAGES = (0.95, 1.0, 1.05)


def park_for(size: int) -> tuple[Any, Any, str]:
    if size == 5:
        park = load_park()
        return park, resolve_availability(park), "paper 5"
    if size % 10:
        raise SystemExit("generated parks come in feeders of 10 turbines")
    park = park_from_dict(generate_park_doc(size // 10, 10))
    return park, resolve_availability(park, available_mw=[0.5685]), f"generated {size}"


def ipopt_chart(
    model: Any,
    chart_points: list[Any],
    loss: tuple[float, float, float, float],
    x_ends: tuple[Any, Any],
) -> dict[str, Any]:
    """IPOPT on the chart's interior points with the same starts and the same continuation as
    ours: q_min upwards from the least P, q_max downwards from the largest."""
    from windcli.capability.chart_ipopt import ChartIpopt

    t0 = time.perf_counter()
    ip = ChartIpopt(model)
    build = time.perf_counter() - t0
    p_lo, p_hi, loss_lo, loss_hi = loss
    s = model.base.park.s_mva
    q: dict[tuple[int, float], float] = {}
    t_total, its = 0.0, 0
    idx = list(range(len(chart_points)))
    for sense, order, x_prev in ((+1.0, idx, x_ends[0]), (-1.0, idx[::-1], x_ends[1])):
        for i in order:
            pt = chart_points[i]
            frac = (pt.p_mw - p_lo) / (p_hi - p_lo)
            p_inj = (1 - frac) * loss_lo + frac * loss_hi + pt.p_mw / s
            starts = []
            for name in STARTS:
                if name == "warm":
                    starts.append(x_prev)
                elif name == "cold":
                    starts.append(None)
                else:
                    starts.append(model.heuristic_start(p_inj, sense, far_first=sense > 0))
            best, n_it, dt = ip.solve_best(pt.p_mw, sense, starts)
            t_total += dt
            its += n_it
            if best.status.success:
                x_prev = best.x
            q[(i, sense)] = best.q_mvar if best.status.success else np.nan
    pairs = [(q[(i, 1.0)], q[(i, -1.0)]) for i in idx]
    return {"build_s": build, "solve_s": t_total, "iterations": its, "q": pairs}


def run(size: int, n_points: int, q_capability: str) -> list[dict[str, Any]]:
    park, avail, label = park_for(size)
    rows = []
    for v in VOLTAGES:
        t0 = time.perf_counter()
        chart = capability_chart(park, avail, (v,), n_points=n_points, q_capability=q_capability)
        wall = time.perf_counter() - t0
        inner = [p for p in chart.points[1:-1] if p.delivered]
        r = chart.ranges[0]
        model = build_chart_model(park, avail, v, q_capability)
        lay = model.base.layout
        # the losses at the two range ends, for the heuristic fill (as capability_chart does)
        from windcli.capability.chart import p_range

        rs = p_range(model)
        assert rs.x_low is not None and rs.x_high is not None
        loss = (
            float(r.p_min_mw),
            float(r.p_max_mw),
            float(rs.x_low[lay.pg].sum() - rs.x_low[lay.pd]),
            float(rs.x_high[lay.pg].sum() - rs.x_high[lay.pd]),
        )
        ref = ipopt_chart(model, inner, loss, (rs.x_low, rs.x_high))
        ours_s = sum(p.solve_time_s for p in inner)
        ours_it = sum(p.iterations for p in inner)
        dq = [
            max(abs(p.q_min_mvar - a), abs(p.q_max_mvar - b))
            for p, (a, b) in zip(inner, ref["q"], strict=True)
        ]
        n = max(len(inner), 1)
        rows.append(
            {
                "park": label,
                "n_turbine": park.n_turbine,
                "v_grid_pu": v,
                "q_capability": q_capability,
                "points_timed": len(inner),
                "ours_s_per_point": ours_s / n,
                "ipopt_s_per_point": ref["solve_s"] / n,
                "ratio_ours_over_ipopt": ours_s / ref["solve_s"] if ref["solve_s"] else None,
                "ours_iterations_per_point": ours_it / n,
                "ipopt_iterations_per_point": ref["iterations"] / n,
                "ipopt_build_s": ref["build_s"],
                "ours_chart_wall_s": wall,
                "max_abs_dq_mvar": float(np.nanmax(dq)) if dq else None,
                "median_abs_dq_mvar": float(np.nanmedian(dq)) if dq else None,
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=50)
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 200])
    ap.add_argument("--q-capability", choices=["box", "machine"], default="box")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/capability.json"))
    args = ap.parse_args(argv)
    try:
        import casadi  # noqa: F401
    except ImportError:
        print("IPOPT reference needs casadi: pip install 'windcli[reference]'", file=sys.stderr)
        return 1
    rows: list[dict[str, Any]] = []
    for size in args.sizes:
        rows.extend(run(size, args.points, args.q_capability))
    console = Console()
    t = Table(title=f"PCC chart, {args.points} points per voltage, starts {STARTS}")
    for c in (
        "park",
        "V (pu)",
        "points",
        "ours s/pt",
        "IPOPT s/pt",
        "ours/IPOPT",
        "ours it/pt",
        "IPOPT it/pt",
        "max |dQ| MVAr",
    ):
        t.add_column(c, justify="left" if c == "park" else "right")
    for r in rows:
        t.add_row(
            r["park"],
            f"{r['v_grid_pu']:g}",
            str(r["points_timed"]),
            f"{r['ours_s_per_point']:.4f}",
            f"{r['ipopt_s_per_point']:.4f}",
            f"{r['ratio_ours_over_ipopt']:.2f}",
            f"{r['ours_iterations_per_point']:.1f}",
            f"{r['ipopt_iterations_per_point']:.1f}",
            f"{r['max_abs_dq_mvar']:.2e}",
        )
    console.print(t)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    note = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "load_1min": os.getloadavg()[0],
    }
    args.out.write_text(json.dumps({"machine": note, "rows": rows}, indent=2))
    console.print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

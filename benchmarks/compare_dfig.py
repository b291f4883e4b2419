"""The three DFIG models on the paper's cut in output (Figs. 7-14): differences and cost.

Runs case a or b (2.5 MW / 1.0 MVAr at 5 s, 12 m/s) with ``--dfig reduced``, ``third-order``
and ``fifth-order`` at several steps and prints, against the fifth-order model at the finest step
(the reference), the largest differences of P, Q (turbines and PCC) and speed over the run, the
wall time and the Newton iterations. Figures, not assertions (docs/dynamics.md quotes them).

    python benchmarks/compare_dfig.py [--case b] [--t-end 30] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from windcli.dispatch.problem import Weights
from windcli.dynamics.events import RequestEvent, WindSchedule
from windcli.dynamics.result import SimulationResult
from windcli.dynamics.simulate import simulate
from windcli.network.park import load_park

RUNS = (
    ("reduced", 0.01),
    ("third-order", 0.01),
    ("third-order", 0.001),
    ("fifth-order", 0.02),
    ("fifth-order", 0.01),
    ("fifth-order", 0.005),
    ("fifth-order", 0.002),
    ("fifth-order", 0.001),
    ("fifth-order", 0.0005),
)


def run(case: str, model: str, step_s: float, t_end_s: float) -> tuple[SimulationResult, float]:
    t0 = time.perf_counter()
    r = simulate(
        load_park(),
        requests=[RequestEvent(5.0, 2.5, 1.0)],
        weights=Weights.case(case),
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=t_end_s,
        step_s=step_s,
        model=model,
    )
    return r, time.perf_counter() - t0


def on_grid(r: SimulationResult, ref: SimulationResult, attr: str) -> np.ndarray:
    """``attr`` of ``r`` interpolated onto the reference's sample times."""
    y = getattr(r, attr)
    if y.ndim == 1:
        return np.interp(ref.t_s, r.t_s, y)
    return np.stack([np.interp(ref.t_s, r.t_s, y[:, i]) for i in range(y.shape[1])], axis=1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="b")
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    results = [(m, h, *run(args.case, m, h, args.t_end)) for m, h in RUNS]
    ref = results[-1][2]
    rows = []
    late = ref.t_s >= 5.0
    print(f"case {args.case}, {args.t_end:g} s; reference: fifth-order at {RUNS[-1][1]:g} s")
    print("model         step_s   wall_s  newton  max|dP|kW max|dQ|kVAr max|dw|pu  PCC dP kW")
    for model, h, r, wall in results:
        d = {
            a: float(np.max(np.abs(on_grid(r, ref, a)[late] - getattr(ref, a)[late])))
            for a in ("p_mw", "q_mvar", "omega_pu", "pcc_p_mw")
        }
        row = {
            "model": model,
            "step_s": h,
            "status": r.status,
            "wall_s": wall,
            "newton_iterations": r.newton_iterations,
            "max_dp_kw": 1e3 * d["p_mw"],
            "max_dq_kvar": 1e3 * d["q_mvar"],
            "max_domega_pu": d["omega_pu"],
            "max_dpcc_kw": 1e3 * d["pcc_p_mw"],
            "p_final_mw": r.p_mw[-1].tolist(),
        }
        rows.append(row)
        print(
            f"{model:12s} {h:7.4f} {wall:8.2f} {r.newton_iterations:7d} {row['max_dp_kw']:9.3f} "
            f"{row['max_dq_kvar']:11.3f} {row['max_domega_pu']:10.2e} {row['max_dpcc_kw']:9.3f}"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

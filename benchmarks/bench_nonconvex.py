"""Benchmark: the IPM's nonconvex rule and the swap search on a large park, against IPOPT.

Run from the repository root::

    python benchmarks/bench_nonconvex.py [--park data/rowp_regular.toml] [--requests 14]
        [--seed 0 [1 ...]] [--rounds 1] [--json rows.json]

The requests are those of ``bench_dispatch.py --park`` (the real-parks issue's two and
``--requests`` random ones, per ``--seed``: availability 2-10 MW per turbine, P from 0.2 to 1.2
of sum Po, Q of both signs up to 0.4 P; case b). Per request, from the same x0: ``solve_ipm``
with the options the dispatch gives it, without and with ``IPMOptions.nonconvex_monotone``
(docs/ipm.md "Far below Pmin"), and IPOPT (CasADi), ``--rounds`` alternated rounds each (median
times); then once the ``ipm`` solver with ``starts="auto"`` (its starts, the nonconvex rule and
the swap search: what ``windcli dispatch`` runs) and once with ``starts=1`` (one start and the
search). The table: iterations, the objective relative to IPOPT's, the solve times (auto's split
into making its starts, the relaxation's SOCP among them, its IPM runs and its search, from its
report); at the end the sums and counts (``starts=1``'s only there) and where auto's time went
on the requests below sum Pmin (docs/ipm.md "The cost of auto"), and there, per start, on how
many requests it won (its run or its ``+swaps`` re-solve within WIN_REL of the least optimum of
auto's runs; ties counted for each). A figure, not an assertion: the machine is shared, so times
are only meaningful as ratios within one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich import box
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_dispatch import park_requests

from windcli.dispatch import DispatchProblem, Request, Weights, resolve_availability
from windcli.dispatch.solvers import SolveOptions, get_solver
from windcli.dispatch.solvers.ipopt import solve_ipopt
from windcli.network.park import load_park
from windcli.optimize.ipm.serial import solve_ipm

ROOT = Path(__file__).resolve().parents[1]
#: a start "won" where its best optimal run is within this of the least (relative): the
#: starts that end at one optimum agree to ~1e-12 (multistart.py, SAME_POINT_PU), distinct
#: local optima below sum Pmin were measured 3.8e-4 apart and more
WIN_REL = 1e-9


def winners(rep: dict[str, Any]) -> list[str]:
    """The starts of auto's report whose run (or ``+swaps`` re-solve) ended optimal within
    WIN_REL of the least optimum (``cold`` alone for a report-less single start)."""
    names = rep.get("names", ["cold"])
    best: dict[str, float] = {}
    for name, status, f in zip(
        names, rep.get("statuses", ["optimal"]), rep.get("objectives", [0.0]), strict=True
    ):
        if status == "optimal":
            base = name.removesuffix("+swaps")
            best[base] = min(best.get(base, np.inf), f)
    if not best:
        return []
    f_min = min(best.values())
    return [n for n, f in best.items() if f <= f_min + WIN_REL * abs(f_min)]


def _timed(fn: Any) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def study(path: Path, n: int, seeds: list[int], rounds: int) -> list[dict[str, Any]]:
    park = load_park(path)
    ipm = get_solver("ipm")
    rows = []
    requests = [(s, *r) for s in seeds for r in park_requests(park.n_turbine, n, s)]
    for seed, a, p, q in requests:
        av = resolve_availability(park, available_mw=[a])
        prob = DispatchProblem(park, Request(p, q), Weights.case("b"), av.p_max_mw, av.p_min_mw)
        x0 = prob.initial_point()
        off = ipm.ipm_options(SolveOptions(), prob.n + prob.m_eq)  # type: ignore[attr-defined]
        on = dataclasses.replace(off, nonconvex_monotone=True)
        t_off, t_on, t_ref = [], [], []
        for _ in range(rounds):  # alternated: off, on, IPOPT, off, ...
            r_off, t = _timed(functools.partial(solve_ipm, prob, off, x0=x0))
            t_off.append(t)
            r_on, t = _timed(functools.partial(solve_ipm, prob, on, x0=x0))
            t_on.append(t)
            ref = solve_ipopt(prob, x0=x0)
            t_ref.append(ref.solve_time_s)
        auto_opts = SolveOptions(extras={"starts": "auto"})
        auto, t_auto = _timed(functools.partial(ipm.solve, prob, auto_opts))
        one_opts = SolveOptions(extras={"starts": 1})  # one start, the swap search below Pmin
        one, t_one = _timed(functools.partial(ipm.solve, prob, one_opts))
        rep = auto.extra.get("starts", {})
        f_ref = ref.objective
        rows.append(
            {
                "seed": seed,
                "available_mw": a,
                "request_mw": p,
                "request_mvar": q,
                "below_pmin": bool(prob.p_total_pu < float(np.sum(prob.p_min_pu))),
                "it_off": r_off.iterations,
                "it_on": r_on.iterations,
                "it_ipopt": ref.iterations,
                "status_on": str(r_on.status),
                "status_ipopt": str(ref.status),
                "rel_off": (r_off.objective - f_ref) / abs(f_ref),
                "rel_on": (r_on.objective - f_ref) / abs(f_ref),
                "rel_auto": (auto.objective - f_ref) / abs(f_ref),
                "rel_one": (one.objective - f_ref) / abs(f_ref),
                "t_one_s": t_one,
                "auto_runs": rep.get("n", 1),
                "auto_best": rep.get("best", "cold"),
                "auto_winners": winners(rep),
                "swaps": rep.get("swaps", 0),
                "swap_search_s": rep.get("swap_search_s", 0.0),
                # where auto's time went: making the starts (the relaxation's solve among
                # them), the IPM runs, the search (the rest: the solver's own overhead)
                "auto_starts_s": sum(rep.get("start_s", [0.0])),
                "auto_ipm_s": sum(rep.get("solve_s", [auto.solve_time_s])),
                "repeats": rep.get("repeats", 0),
                "t_off_s": statistics.median(t_off),
                "t_on_s": statistics.median(t_on),
                "t_ipopt_s": statistics.median(t_ref),
                "t_auto_s": t_auto,
            }
        )
    return rows


def render(rows: list[dict[str, Any]], name: str, console: Console) -> None:
    table = Table(
        title=f"{name}, case b: solve_ipm without / with the nonconvex rule, IPOPT, and the "
        "ipm solver's starts=auto (with the swap search)",
        box=box.MARKDOWN,
        caption="df/f = (ours - IPOPT) / IPOPT objective; times: median of alternated rounds "
        "(auto: one run, every start and the search)",
    )
    cols = ["seed", "Po MW", "P MW", "Q MVAr", "<Pmin", "it off", "it on", "IPOPT it", "df/f off"]
    cols += ["df/f on", "auto df/f", "runs", "best", "swaps", "off ms", "on ms", "IPOPT ms"]
    cols += ["auto ms", "starts ms", "IPM ms", "search ms"]
    for col in cols:
        table.add_column(col, justify="right", no_wrap=True)
    for r in rows:
        table.add_row(
            str(r["seed"]),
            f"{r['available_mw']:.3f}",
            f"{r['request_mw']:.1f}",
            f"{r['request_mvar']:.1f}",
            "yes" if r["below_pmin"] else "",
            str(r["it_off"]),
            str(r["it_on"]),
            str(r["it_ipopt"]),
            f"{r['rel_off']:+.1e}",
            f"{r['rel_on']:+.1e}",
            f"{r['rel_auto']:+.1e}",
            str(r["auto_runs"]),
            str(r["auto_best"]),
            str(r["swaps"]),
            f"{1e3 * r['t_off_s']:.0f}",
            f"{1e3 * r['t_on_s']:.0f}",
            f"{1e3 * r['t_ipopt_s']:.0f}",
            f"{1e3 * r['t_auto_s']:.0f}",
            f"{1e3 * r['auto_starts_s']:.0f}",
            f"{1e3 * r['auto_ipm_s']:.0f}",
            f"{1e3 * r['swap_search_s']:.0f}",
        )
    console.print(table)
    below = [r for r in rows if r["below_pmin"]]
    med = statistics.median
    console.print(
        f"iterations off / on / IPOPT: {sum(r['it_off'] for r in rows)} / "
        f"{sum(r['it_on'] for r in rows)} / {sum(r['it_ipopt'] for r in rows)} "
        f"(below sum Pmin {sum(r['it_off'] for r in below)} / "
        f"{sum(r['it_on'] for r in below)} / {sum(r['it_ipopt'] for r in below)}); "
        f"above IPOPT's iterations off / on: "
        f"{sum(r['it_off'] > r['it_ipopt'] for r in rows)} / "
        f"{sum(r['it_on'] > r['it_ipopt'] for r in rows)} of {len(rows)}; "
        f"objective above IPOPT's by > 1e-6 off / on / auto: "
        f"{sum(r['rel_off'] > 1e-6 for r in rows)} / {sum(r['rel_on'] > 1e-6 for r in rows)}"
        f" / {sum(r['rel_auto'] > 1e-6 for r in rows)}, starts=1 (the search below Pmin) "
        f"{sum(r['rel_one'] > 1e-6 for r in rows)}; median solve time ratio to IPOPT's "
        f"off / on / auto / starts=1: {med(r['t_off_s'] / r['t_ipopt_s'] for r in rows):.2f} / "
        f"{med(r['t_on_s'] / r['t_ipopt_s'] for r in rows):.2f} / "
        f"{med(r['t_auto_s'] / r['t_ipopt_s'] for r in rows):.2f} / "
        f"{med(r['t_one_s'] / r['t_ipopt_s'] for r in rows):.2f}",
        highlight=False,
    )
    t_auto = sum(r["t_auto_s"] for r in below)
    if not below or t_auto <= 0:
        return
    wins: dict[str, int] = {}
    for r in below:
        for name in r["auto_winners"]:
            wins[name] = wins.get(name, 0) + 1
    console.print(
        f"below sum Pmin ({len(below)} requests): auto above IPOPT's by > 1e-6 on "
        f"{sum(r['rel_auto'] > 1e-6 for r in below)}, below it by > 1e-6 on "
        f"{sum(r['rel_auto'] < -1e-6 for r in below)}; median solve time / IPOPT's, auto: "
        f"{med(r['t_auto_s'] / r['t_ipopt_s'] for r in below):.2f}; won (within {WIN_REL:.0e} "
        "of auto's best, ties for each): "
        + ", ".join(f"{k} {v}" for k, v in sorted(wins.items(), key=lambda kv: -kv[1])),
        highlight=False,
    )
    parts = {
        "making the starts (the relaxation's among them)": sum(r["auto_starts_s"] for r in below),
        "the IPM runs": sum(r["auto_ipm_s"] for r in below),
        "the swap search": sum(r["swap_search_s"] for r in below),
    }
    parts["the rest"] = t_auto - sum(parts.values())
    console.print(
        f"auto below sum Pmin ({len(below)} requests): {1e3 * t_auto:.0f} ms, of which "
        + ", ".join(f"{k} {1e3 * v:.0f} ms ({100 * v / t_auto:.0f} %)" for k, v in parts.items())
        + f"; IPM runs {sum(r['auto_runs'] for r in below)}, repeats skipped "
        f"{sum(r['repeats'] for r in below)}",
        highlight=False,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--park", type=Path, default=ROOT / "data" / "rowp_regular.toml")
    parser.add_argument("--requests", type=int, default=14, help="random requests")
    parser.add_argument("--seed", type=int, nargs="+", default=[0], help="one or more seeds")
    parser.add_argument("--rounds", type=int, default=1, help="alternated rounds")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args(argv)
    console = Console(width=None if sys.stdout.isatty() else 250)
    rows = study(args.park, args.requests, args.seed, args.rounds)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    render(rows, str(args.park), console)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark: the PCC P-Q chart by our interior point method against an IPOPT chart.

Run from the repository root::

    python benchmarks/bench_capability.py [--park FILE] [--points 50] [--v-grid 1.0]
        [--rounds 3] [--q-capability box] [--ratings enforce] [--no-process] [--cli]
        [--baseline DIR]

One park (default the paper's, 12 m/s; ``--park FILE`` with ``--available MW`` or ``--wind``),
the chart at ``--points`` PCC powers across the deliverable range at each ``--v-grid`` voltage,
by three solvers:

* ``batched``: :func:`windcli.capability.chart.capability_chart` as the command runs it (the
  range solves of every grid voltage in one batched IPM call, every interior point's ends in
  another, from the heuristic fill and the cold start);
* ``serial``: the same with ``batched=False`` (each end alone, warm along the curve, then the
  heuristic fill, then cold: the chart before the batch);
* ``ipopt``: the same chart by IPOPT through CasADi (:class:`~windcli.capability.chart_ipopt.
  ChartIpopt`, one build per voltage and target, counted): the range solves from the same
  starts as ours, the interior points from the serial chart's starts (warm along the curve,
  heuristic fill, cold), the best of each end kept.

Two measures, each over ``--rounds`` rounds in which the solvers alternate (the order reversed
every other round) and reported as medians with their ratio to IPOPT's, and as the median over
rounds of each round's own ratio ("per round": in process / whole process; the two runs of a
round are close in time, so a load that drifts between rounds moves both), and the whole
processes' CPU time (user + system, medians; less moved by other sessions' load):

* in process: the wall time of the chart (its range solves and every end) after a warm-up run;
* whole processes (unless ``--no-process``): ``python benchmarks/bench_capability.py --worker
  SOLVER ...`` timed from outside, imports, park loading and model building included, the
  chart written as JSON; with ``--cli`` also the command ``windcli capability --json`` (which
  also writes the CSV; ``cli``, with ``--no-figure``) and the command as it runs by default,
  drawing the figure (``cli-figure``). With
  ``--baseline DIR`` (a folder holding an earlier commit's ``windcli/``, e.g. ``git archive
  COMMIT windcli | tar -x -C DIR`` and the compiled kernel copied in) also the batched worker
  and, with ``--cli``, the command with those sources (``batched@base``, ``cli@base``), in the
  same alternated rounds: before and after a change measured under one load. Bytecode is
  cached (in a temporary folder) as for an installed package, after an uncounted first round.

``--ratings`` (default ``enforce``, as the command): a park's branch ratings held by every
chart (ours by constraint generation, IPOPT's with the rows of every rated branch), or not
(``ignore``); an earlier commit's sources (``--baseline``) that have no ratings in the chart run
without them.

``--compare REF.json NEW.json``: two ``windcli capability --json`` charts of the same points
row by row (each end not worse than the reference's by more than 1e-6 MVAr, every point still
delivered and within its ratings), nothing timed.

The ratios are to IPOPT's chart; without ``ipopt`` in ``--solvers``, to the baseline's batched
worker (``--baseline`` needed: before and after a change, the in-process times then without a
ratio). The largest difference between the charts [MVAr] is reported (batched against serial and
against IPOPT). Results go to benchmarks/results/capability.json. A figure, not an assertion.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

SOLVERS = ("batched", "serial", "ipopt")

#: the whole processes besides the solvers' workers: the command with ``--no-figure`` (what an
#: IPOPT chart's process is compared with: neither draws), the command as it runs by default
#: (drawing the figure), and (with ``--baseline DIR``) the batched worker and the command with
#: the windcli sources of DIR (an earlier commit's, which has no ``--no-figure``: it draws)
COMMANDS = ("cli", "cli-figure")
BASELINE = ("batched@base", "cli@base")


def _load(args: argparse.Namespace) -> tuple[Any, Any]:
    from windcli.network.park import load_park
    from windcli.resource.availability import resolve_availability

    park = load_park(args.park) if args.park else load_park()
    if args.available is not None:
        return park, resolve_availability(park, available_mw=[args.available])
    return park, resolve_availability(park, wind_ms=[args.wind])


def ipopt_chart(
    park: Any,
    avail: Any,
    v_grid: tuple[float, ...],
    n_points: int,
    q_capability: str,
    ratings: str = "enforce",
) -> list[tuple[float, float, float, float]]:
    """The chart by IPOPT: rows (v, P, q_min, q_max) [pu, MW, MVAr], NaN where it failed;
    ``ratings="enforce"``: the rows of every rated branch in every problem."""
    from windcli.capability.chart import STARTS, build_chart_model
    from windcli.capability.chart_ipopt import ChartIpopt

    rows: list[tuple[float, float, float, float]] = []
    for v in v_grid:
        model = build_chart_model(park, avail, v, q_capability)
        base, lay, s = model.base, model.base.layout, park.s_mva
        rng = ChartIpopt(model, target="p", ratings=ratings)
        hi = rng.solve(0.0, -1.0)
        p_low = float(np.sum(base.p_min_pu))
        lo = None  # the least P_d from three starts, kept as p_range keeps it
        for x0 in (
            None,
            model.heuristic_start(p_low, +1.0, far_first=True),
            model.heuristic_start(p_low, -1.0, far_first=True),
        ):
            e = rng.solve(0.0, +1.0, x0)
            if lo is None or (
                e.status.success and (not lo.status.success or e.x[lay.pd] < lo.x[lay.pd])
            ):
                lo = e
        assert lo is not None
        if not (hi.status.success and lo.status.success):
            continue
        p_lo, p_hi = float(lo.x[lay.pd] * s), float(hi.x[lay.pd] * s)
        loss_lo = float(lo.x[lay.pg].sum() - lo.x[lay.pd])
        loss_hi = float(hi.x[lay.pg].sum() - hi.x[lay.pd])
        ps = np.linspace(p_lo, p_hi, n_points)[1:-1]
        ip = ChartIpopt(model, ratings=ratings)
        q: dict[tuple[int, float], float] = {}
        idx = list(range(ps.size))
        for sense, order, x_prev in ((+1.0, idx, lo.x), (-1.0, idx[::-1], hi.x)):
            for i in order:
                frac = (ps[i] - p_lo) / (p_hi - p_lo)
                p_inj = (1 - frac) * loss_lo + frac * loss_hi + ps[i] / s
                starts: list[Any] = []
                for name in STARTS:
                    if name == "warm":
                        starts.append(x_prev)
                    elif name == "cold":
                        starts.append(None)
                    else:
                        starts.append(model.heuristic_start(p_inj, sense, far_first=sense > 0))
                best, _, _ = ip.solve_best(float(ps[i]), sense, starts)
                if best.status.success:
                    x_prev = best.x
                q[(i, sense)] = best.q_mvar if best.status.success else np.nan
        q_end_lo, q_end_hi = float(lo.x[lay.qd] * s), float(hi.x[lay.qd] * s)
        rows.append((v, p_lo, q_end_lo, q_end_lo))
        rows.extend((v, float(ps[i]), q[(i, 1.0)], q[(i, -1.0)]) for i in idx)
        rows.append((v, p_hi, q_end_hi, q_end_hi))
    return rows


def chart_rows(
    solver: str,
    park: Any,
    avail: Any,
    v_grid: tuple[float, ...],
    n: int,
    q_capability: str,
    ratings: str = "enforce",
) -> list[tuple[float, float, float, float]]:
    """The chart by ``solver``: rows (v, P, q_min, q_max)."""
    if solver == "ipopt":
        return ipopt_chart(park, avail, v_grid, n, q_capability, ratings)
    import inspect

    from windcli.capability.chart import capability_chart

    kw: dict[str, Any] = {}
    if "ratings" in inspect.signature(capability_chart).parameters:  # not in a baseline's
        kw["ratings"] = ratings
    ch = capability_chart(
        park,
        avail,
        v_grid,
        n_points=n,
        q_capability=q_capability,
        batched=solver == "batched",
        **kw,
    )
    nan = float("nan")
    return [
        (
            p.v_grid_pu,
            p.p_mw,
            nan if p.q_min_mvar is None else p.q_min_mvar,
            nan if p.q_max_mvar is None else p.q_max_mvar,
        )
        for p in ch.points
    ]


def _worker(args: argparse.Namespace) -> int:
    """One whole process: load, build, solve, write the chart as JSON."""
    park, avail = _load(args)
    v_grid = tuple(args.v_grid)
    rows = chart_rows(
        args.worker, park, avail, v_grid, args.points, args.q_capability, args.ratings
    )
    Path(args.out).write_text(json.dumps(rows))
    return 0


def _max_dq(a: list[Any], b: list[Any]) -> float | None:
    if len(a) != len(b):
        return None
    x, y = np.array(a, dtype=float), np.array(b, dtype=float)
    return float(np.nanmax(np.abs(x[:, 2:] - y[:, 2:])))


def _flags(args: argparse.Namespace) -> list[str]:
    out = ["--points", str(args.points), "--q-capability", args.q_capability]
    out += ["--ratings", args.ratings]
    out += ["--v-grid", *(str(v) for v in args.v_grid)]
    if args.park:
        out += ["--park", args.park]
    if args.available is not None:
        out += ["--available", str(args.available)]
    else:
        out += ["--wind", str(args.wind)]
    return out


def _timed(cmd: list[str], pycache: str, source: str | None = None) -> tuple[float, float]:
    """Wall time and CPU time (user + system) of one process: the CPU time is moved less than
    the wall time by the other sessions on a shared machine (they take the cores, not the
    process's work), though cache and memory contention still move it. Bytecode is cached in
    ``pycache`` (outside the source tree), whatever PYTHONDONTWRITEBYTECODE says, as an
    installed package has its .pyc files: without it every process compiles windcli's sources
    again (0.4 s of the paper park's process in a profile), which is not what a user's process
    pays. ``source``: the folder whose windcli the process imports (first on PYTHONPATH;
    default this environment's)."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPYCACHEPREFIX": pycache}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if source is not None:
        env["PYTHONPATH"] = os.pathsep.join([source, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _baseline_has(folder: str | None, flag: str) -> bool:
    """Whether the baseline's command line knows ``flag`` (its windcli/cli sources name it)."""
    if folder is None:
        return False
    files = (Path(folder) / "windcli" / "cli").glob("*.py")
    return any(flag in f.read_text(encoding="utf-8") for f in files)


def whole_processes(
    args: argparse.Namespace, solvers: list[str]
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Each process's wall and CPU times [s] per round."""
    times: dict[str, list[float]] = {s: [] for s in solvers}
    cpus: dict[str, list[float]] = {s: [] for s in solvers}
    with tempfile.TemporaryDirectory() as tmp:
        pycache = os.path.join(tmp, "pycache")
        # round 0 fills the bytecode cache and is not counted
        for r in range(args.rounds + 1):
            order = solvers if r % 2 == 0 else solvers[::-1]
            for solver in order:
                out = os.path.join(tmp, f"{solver}.json")
                kind, _, at = solver.partition("@")
                if kind.startswith("cli"):
                    code = (
                        "import sys; from windcli.cli import main; sys.argv[0] = 'windcli'; main()"
                    )
                    # -P: not the working folder first on sys.path (its windcli/ would shadow
                    # the baseline's)
                    cmd = [sys.executable, "-P", "-c", code, "capability"]
                    cmd += ["--points", str(args.points)]
                    cmd += ["--v-grid", ",".join(str(v) for v in args.v_grid)]
                    cmd += ["--q-capability", args.q_capability, "--json", out, "--out", tmp]
                    if args.park:
                        cmd += ["--park", args.park]
                    if args.available is not None:
                        cmd += ["--available", str(args.available)]
                    else:
                        cmd += ["--wind", str(args.wind)]
                    # a baseline older than --no-figure drew the figure always, one older
                    # than the chart's ratings had none
                    here = at != "base"
                    if kind == "cli" and (here or _baseline_has(args.baseline, "no-figure")):
                        cmd.append("--no-figure")
                    if here or _baseline_has(args.baseline, "--ratings"):
                        cmd += ["--ratings", args.ratings]
                else:
                    cmd = [sys.executable, __file__, "--worker", kind, "--out", out]
                    cmd += _flags(args)
                dt, cpu = _timed(cmd, pycache, args.baseline if at == "base" else None)
                if r > 0:
                    times[solver].append(dt)
                    cpus[solver].append(cpu)
    return times, cpus


def in_process(
    args: argparse.Namespace, park: Any, avail: Any
) -> tuple[dict[str, list[float]], dict[str, list[Any]]]:
    v_grid = tuple(args.v_grid)
    n, q_cap, solvers = args.points, args.q_capability, list(args.solvers)
    charts: dict[str, list[Any]] = {}
    times: dict[str, list[float]] = {s: [] for s in solvers}
    # round 0 is a warm-up (imports, first calls), not counted unless it is the only one
    for r in range(args.rounds + (1 if args.rounds > 1 else 0)):
        order = solvers if r % 2 == 0 else solvers[::-1]
        for solver in order:
            t0 = time.perf_counter()
            charts[solver] = chart_rows(solver, park, avail, v_grid, n, q_cap, args.ratings)
            if r > 0 or args.rounds == 1:
                times[solver].append(time.perf_counter() - t0)
    return times, charts


#: an end is worse than the reference's by more than this [MVAr] plus COMPARE_REL of |Q|: the
#: IPM stops at 1e-10 in pu of 100 MVA, so one optimum is found again to about 1e-8 MVAr
COMPARE_ABS_MVAR, COMPARE_REL = 1e-6, 1e-9
#: the chart's own test of a rating (RATING_TOL 1e-7 of it) [%]
COMPARE_RATING_PCT = 100.0 * (1.0 + 1e-7)


def compare_charts(ref_path: str, new_path: str) -> int:
    """Two ``windcli capability --json`` charts of the same points, row by row: each end's Q
    against the reference's (a q_min above it, a q_max below it, is worse), whether each point
    is delivered in both, each end's most loaded branch within its rating, the ranges. Prints
    every worse end and a summary; returns 1 where an end is worse, a point no longer
    delivered or over a rating, else 0."""
    import math

    a, b = (json.loads(Path(f).read_text(encoding="utf-8")) for f in (ref_path, new_path))
    if len(a["points"]) != len(b["points"]):
        print("the charts have different points")
        return 1
    worse = better = same = lost = over = 0
    max_worse = max_better = max_abs = 0.0
    for pa, pb in zip(a["points"], b["points"], strict=True):
        at = f"v={pa['v_grid_pu']} p={pa['p_mw']:.4f}"
        if (pa["q_min_mvar"] is None) != (pb["q_min_mvar"] is None):
            lost += pb["q_min_mvar"] is None
            print(f"delivered differs at {at}: {pb.get('reason')}")
            continue
        if pa["q_min_mvar"] is None:
            continue
        for key, sign in (("q_min_mvar", 1.0), ("q_max_mvar", -1.0)):
            d = sign * (pb[key] - pa[key])  # > 0: the new end is worse
            max_abs = max(max_abs, abs(d))
            if d > COMPARE_ABS_MVAR + COMPARE_REL * abs(pa[key]):
                worse, max_worse = worse + 1, max(max_worse, d)
                print(f"WORSE {key} at {at}: {pa[key]:.9f} -> {pb[key]:.9f}")
            elif -d > COMPARE_ABS_MVAR + COMPARE_REL * abs(pa[key]):
                better, max_better = better + 1, max(max_better, -d)
            else:
                same += 1
        for key in ("max_loading_pct_q_min", "max_loading_pct_q_max"):
            pct = pb.get(key)
            if isinstance(pct, float) and not math.isnan(pct) and pct > COMPARE_RATING_PCT:
                over += 1
                print(f"OVER {key} at {at}: {pct} %")
    for ra, rb in zip(a["ranges"], b["ranges"], strict=True):
        for k, va in ra.items():
            if isinstance(va, float) and abs(va - rb[k]) > 1e-6:
                print(f"range {k} differs: {va} -> {rb[k]}")
    print(
        f"ends: {same} the same, {better} better (by up to {max_better:.3g} MVAr), {worse} "
        f"worse (by up to {max_worse:.3g} MVAr); largest |dQ| {max_abs:.3g} MVAr; points no "
        f"longer delivered {lost}; ends over a rating {over}"
    )
    return 1 if worse or lost or over else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--park", default=None, help="park file (default: the paper's park)")
    ap.add_argument("--wind", type=float, default=12.0)
    ap.add_argument("--available", type=float, default=None, help="Po of every turbine [MW]")
    ap.add_argument("--points", type=int, default=50)
    ap.add_argument("--v-grid", type=float, nargs="+", default=[1.0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--q-capability", choices=["box", "machine"], default="box")
    ap.add_argument(
        "--ratings",
        choices=["enforce", "ignore"],
        default="enforce",
        help="the park's branch ratings held by every chart (the command's default) or not",
    )
    ap.add_argument("--solvers", nargs="+", choices=SOLVERS, default=list(SOLVERS))
    ap.add_argument("--no-process", action="store_true", help="in-process times only")
    ap.add_argument("--cli", action="store_true", help="also time the whole command")
    ap.add_argument(
        "--baseline",
        default=None,
        help="a folder holding an earlier commit's windcli/ (git archive): also time its "
        "batched worker and, with --cli, its command, in the same alternated rounds",
    )
    ap.add_argument("--worker", choices=SOLVERS, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", default="benchmarks/results/capability.json")
    ap.add_argument(
        "--compare",
        nargs=2,
        metavar=("REF_JSON", "NEW_JSON"),
        default=None,
        help="compare two `windcli capability --json` charts row by row and exit",
    )
    args = ap.parse_args(argv)
    if args.compare:
        return compare_charts(*args.compare)
    if args.worker:
        return _worker(args)
    try:
        import casadi  # noqa: F401
    except ImportError:
        print("IPOPT reference needs casadi: pip install 'windcli[reference]'", file=sys.stderr)
        return 1
    # the reference of the ratios: IPOPT's chart, or without it the baseline's batched worker
    # (before and after one change, under one load)
    ref = "ipopt" if "ipopt" in args.solvers else "batched@base"
    if ref == "batched@base" and (args.baseline is None or args.no_process):
        ap.error("--solvers: the ratios need ipopt, or --baseline DIR and whole processes")
    load_start = os.getloadavg()[0]
    park, avail = _load(args)
    t_in, charts = in_process(args, park, avail)
    procs = list(args.solvers) + (list(COMMANDS) if args.cli else [])
    if args.baseline:
        procs += [b for b in BASELINE if args.cli or not b.startswith("cli")]
    t_proc, c_proc = ({}, {}) if args.no_process else whole_processes(args, procs)
    med = {k: statistics.median(v) for k, v in t_in.items()}
    med_p = {k: statistics.median(v) for k, v in t_proc.items()}
    med_c = {k: statistics.median(v) for k, v in c_proc.items()}

    def round_ratios(t: dict[str, list[float]]) -> dict[str, float]:
        """The median over rounds of each round's ratio to the reference (the two runs of a
        round are close in time, so a load that drifts between rounds moves both)."""
        if ref not in t:
            return {}
        return {
            k: statistics.median(a / b for a, b in zip(v, t[ref], strict=True))
            for k, v in t.items()
        }

    rr, rr_p = round_ratios(t_in), (round_ratios(t_proc) if t_proc else {})
    from rich.console import Console
    from rich.table import Table

    console = Console()
    title = (
        f"PCC chart of {park.name} ({park.n_turbine} turbines), {args.points} points at "
        f"{', '.join(f'{v:g}' for v in args.v_grid)} pu; medians of {args.rounds} rounds"
    )
    t = Table(title=title)
    per = f"/ {ref}"
    cols = ("solver", "in process s", per, "whole process s", per, "per round")
    for c in (*cols, "process CPU s", per):
        t.add_column(c, justify="left" if c == "solver" else "right")
    for s in procs:
        a = med.get(s)
        b = med_p.get(s)
        u = med_c.get(s)
        t.add_row(
            s,
            "" if a is None else f"{a:.3f}",
            "" if a is None or ref not in med else f"{a / med[ref]:.2f}",
            "" if b is None else f"{b:.3f}",
            "" if b is None else f"{b / med_p[ref]:.2f}",
            " / ".join(f"{d[s]:.2f}" for d in (rr, rr_p) if s in d),
            "" if u is None else f"{u:.3f}",
            "" if u is None else f"{u / med_c[ref]:.2f}",
        )
    console.print(t)
    dq_serial = _max_dq(charts["batched"], charts["serial"]) if "serial" in charts else None
    dq_ipopt = (
        _max_dq(charts["batched"], charts["ipopt"]) if {"batched", "ipopt"} <= set(charts) else None
    )
    console.print(f"max |dQ| batched-serial {dq_serial} MVAr, batched-IPOPT {dq_ipopt} MVAr")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    note = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "load_1min_start": load_start,
        "load_1min": os.getloadavg()[0],
    }
    result = {
        "machine": note,
        "park": park.name,
        "n_turbine": park.n_turbine,
        "points": args.points,
        "v_grid_pu": args.v_grid,
        "q_capability": args.q_capability,
        "ratings": args.ratings,
        "rounds": args.rounds,
        "ratios_to": ref,
        "in_process_s": t_in,
        "whole_process_s": t_proc,
        "median_in_process_s": med,
        "median_whole_process_s": med_p,
        "whole_process_cpu_s": c_proc,
        "median_whole_process_cpu_s": med_c,
        "median_round_ratio_in_process": rr,
        "median_round_ratio_whole_process": rr_p,
        "max_abs_dq_batched_serial_mvar": dq_serial,
        "max_abs_dq_batched_ipopt_mvar": dq_ipopt,
    }
    out.write_text(json.dumps(result, indent=2))
    console.print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark: the batched IPM's cost per iteration against the number of blocks (issue 22).

Run from the repository root::

    python benchmarks/bench_batch_fixed.py [--parks rowp paper] [--blocks 1 2 4 16 64 256]
                                           [--rounds 5] [--baseline DIR] [--profile K]

For each park (``rowp``: data/rowp_regular.toml, 74 turbines, K of 896 rows, BatchLDL; ``paper``:
the paper's park, the null-space path) one dispatch step of benchmarks/bench_sweep.py's series
(its first: requests at 90 % of the available power, Q = 0.2 P; case b) is copied into k blocks,
so that every block takes the same iterations (a block's numbers do not depend on the others'),
and ``solve_batch_ipm`` is timed with the options the registry's ``ipm`` gives it: the problem's
build and its batched initial point are outside the timer. The cost of an iteration is the
solve's wall time over its iterations; a least-squares line over k gives the fixed part (the
intercept) and the part per block (the slope). Each k is run ``--rounds`` times, alternated
with the baseline where there is one, medians reported.

``--baseline DIR``: a folder holding an earlier commit's ``windcli/`` (``git archive COMMIT
windcli | tar -x -C DIR``, its compiled ``_batch_ldl`` copied in beside its _batch_ldl.c, or
none: then the baseline runs on this tree's kernel, whose older entry points are unchanged).
Its ``windcli/optimize/ipm`` package is imported under another name (its imports of itself
renamed), the rest of windcli shared, so that before and after run in one process, in
alternated order, on the same problem objects; the ratios new/baseline per round, medians.

``--profile K``: only the split of an iteration of K blocks by the driver's named steps
(exclusive wall time of ``_active_blocks``, ``_factorise``, ``_corrector_rhs``, ``_direction``,
``_steps``, ``_line_search``, ``_safeguards``, ``_take_steps``, of the problem's evaluations and of
the kernel's calls), timed by wrapping them (the wrappers' own cost is in the figures).

Results go to benchmarks/results/batch_fixed.json. Figures, not assertions; the machine is
shared, so read the ratios of one round, not the times.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import shutil
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sweep import machine_note, make_series

from windcli.dispatch.batch import BatchDispatchProblem
from windcli.dispatch.problem import PreparedPark, Request, Weights
from windcli.dispatch.solvers import SolveOptions, get_solver
from windcli.network.park import load_park
from windcli.optimize.ipm import batched, linalg
from windcli.resource.availability import resolve_availability

RESULTS = Path(__file__).resolve().parent / "results" / "batch_fixed.json"
ROOT = Path(__file__).resolve().parent.parent
PARKS = {"rowp": ROOT / "data" / "rowp_regular.toml", "paper": None}
BASE_NAME = "_baseline_ipm"


def one_step(name: str) -> tuple[PreparedPark, Request, Any]:
    """The park's prepared model and the first step of bench_sweep's series."""
    park = load_park(PARKS[name])
    data = make_series(park, 1, seed=0)
    av = resolve_availability(park, wind_ms=list(data["wind"][0]))
    return PreparedPark(park), Request(float(data["p"][0]), float(data["q"][0])), av


def load_baseline(folder: str) -> Any:
    """The baseline's batched module: its windcli/optimize/ipm copied as package BASE_NAME
    with its imports of itself renamed (the rest of windcli is this tree's)."""
    src = Path(folder) / "windcli" / "optimize" / "ipm"
    tmp = Path(tempfile.mkdtemp(prefix="bench_batch_fixed_"))
    dst = tmp / BASE_NAME
    shutil.copytree(src, dst)
    if not list(dst.glob("_batch_ldl*.so")) and not list(dst.glob("_batch_ldl*.pyd")):
        for so in Path(linalg.__file__).parent.glob("_batch_ldl*.so"):
            shutil.copy(so, dst)
    for py in dst.glob("*.py"):
        py.write_text(py.read_text().replace("windcli.optimize.ipm", BASE_NAME))
    sys.path.insert(0, str(tmp))
    return importlib.import_module(f"{BASE_NAME}.batched")


def timed_solve(solve: Callable[..., Any], problem: Any, opt: Any) -> tuple[float, int]:
    """(wall time per iteration, iterations) of one batched solve."""
    t0 = time.perf_counter()
    res = solve(problem, opt)
    wall = time.perf_counter() - t0
    its = int(np.max(res.iterations))
    return wall / max(its, 1), its


def fit(ks: list[int], t: list[float]) -> tuple[float, float]:
    """(fixed, per block) of the least-squares line t = fixed + per_block k."""
    slope, intercept = np.polyfit(np.asarray(ks, dtype=float), np.asarray(t), 1)
    return float(intercept), float(slope)


def per_block_count(name: str, blocks: list[int], rounds: int, base: Any) -> dict[str, Any]:
    """The per-iteration cost at each k, this tree's and the baseline's, alternated."""
    prepared, req, av = one_step(name)
    solvers = {"new": batched.solve_batch_ipm}
    if base is not None:
        solvers["base"] = base.solve_batch_ipm
    rows = []
    for k in blocks:
        problem = BatchDispatchProblem.from_steps(prepared, Weights.case("b"), [req] * k, [av] * k)
        problem.initial_point()  # built before the timer
        opt = get_solver("ipm").ipm_options(SolveOptions(), problem.n + problem.m)  # type: ignore[attr-defined]
        for s in solvers.values():  # warm-up: structures, plans, caches
            s(problem, opt)
        got: dict[str, list[float]] = defaultdict(list)
        its: dict[str, int] = {}
        n_rounds = rounds if k <= 64 else max(1, min(rounds, 3))
        for r in range(n_rounds):
            order = list(solvers) if r % 2 == 0 else list(solvers)[::-1]
            for key in order:
                t, its[key] = timed_solve(solvers[key], problem, opt)
                got[key].append(t)
        row: dict[str, Any] = {"k": k, "iterations": its}
        for key, ts in got.items():
            row[f"{key}_ms_per_iteration"] = 1e3 * float(np.median(ts))
        if base is not None:
            row["ratio_new_base"] = float(np.median(np.array(got["new"]) / np.array(got["base"])))
        rows.append(row)
        print(f"{name} k={k:4d} " + " ".join(f"{a}={b}" for a, b in row.items() if a != "k"))
    out: dict[str, Any] = {"rows": rows}
    for key in solvers:
        fixed, slope = fit(blocks, [r[f"{key}_ms_per_iteration"] for r in rows])
        out[f"{key}_fixed_ms"], out[f"{key}_per_block_ms"] = fixed, slope
        small = [b for b in blocks if b <= 16]
        if len(small) >= 2:
            fs, ss = fit(small, [r[f"{key}_ms_per_iteration"] for r in rows if r["k"] <= 16])
            out[f"{key}_fixed_ms_k_le_16"], out[f"{key}_per_block_ms_k_le_16"] = fs, ss
    print(f"{name}: " + ", ".join(f"{a} {b:.3f}" for a, b in out.items() if a != "rows"))
    return out


@contextlib.contextmanager
def step_timers(table: dict[str, float]) -> Iterator[None]:
    """Exclusive wall time of the driver's steps, the problem's evaluations and the kernel's
    calls, added to ``table`` while the block runs."""
    stack: list[float] = []  # the time spent in callees, per open frame

    def wrap(fn: Callable[..., Any], key: str) -> Callable[..., Any]:
        def timed(*args: Any, **kw: Any) -> Any:
            stack.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                dt = time.perf_counter() - t0
                inner = stack.pop()
                table[key] += dt - inner
                if stack:
                    stack[-1] += dt

        return timed

    saved: list[tuple[Any, str, Any]] = []

    def patch(obj: Any, attr: str, key: str) -> None:
        saved.append((obj, attr, getattr(obj, attr)))
        setattr(obj, attr, wrap(getattr(obj, attr), key))

    for step in (
        "_active_blocks", "_factorise", "_corrector_rhs", "_direction", "_steps",
        "_line_search", "_safeguards", "_take_steps", "_reference", "_monotone_target",
        "_second_order_correction",
    ):  # fmt: skip
        patch(batched, step, step)
    for meth in ("objective", "eq_constraints", "gradient", "eq_jacobian", "lagrangian_hessian"):
        patch(BatchDispatchProblem, meth, f"problem.{meth}")
    kern = linalg._kernel
    if kern is not None:

        class Timed:
            def __getattr__(self, name: str) -> Any:
                return wrap(getattr(kern, name), f"kernel.{name}")

        linalg._kernel = Timed()
    try:
        yield
    finally:
        linalg._kernel = kern
        for obj, attr, fn in reversed(saved):
            setattr(obj, attr, fn)


def profile(name: str, k: int, rounds: int) -> dict[str, Any]:
    """The split of an iteration of k blocks by step (microseconds per iteration)."""
    prepared, req, av = one_step(name)
    table: dict[str, float] = defaultdict(float)
    its = 0
    wall = 0.0
    for r in range(rounds + 1):
        problem = BatchDispatchProblem.from_steps(prepared, Weights.case("b"), [req] * k, [av] * k)
        problem.initial_point()
        opt = get_solver("ipm").ipm_options(SolveOptions(), problem.n + problem.m)  # type: ignore[attr-defined]
        if r == 0:  # warm-up, not counted
            batched.solve_batch_ipm(problem, opt)
            continue
        with step_timers(table):
            t0 = time.perf_counter()
            res = batched.solve_batch_ipm(problem, opt)
            wall += time.perf_counter() - t0
        its += int(np.max(res.iterations))
    split = {key: 1e6 * v / its for key, v in sorted(table.items(), key=lambda kv: -kv[1])}
    split["the rest (solve_batch_ipm, start, result, numpy outside the steps)"] = (
        1e6 * wall / its - sum(split.values())
    )
    print(f"{name}, k = {k}: {1e6 * wall / its:.0f} us per iteration ({its // rounds} iterations)")
    for key, us in split.items():
        print(f"  {key:60s} {us:8.0f} us")
    return {"k": k, "us_per_iteration": 1e6 * wall / its, "split_us": split}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--parks", nargs="+", choices=list(PARKS), default=list(PARKS))
    ap.add_argument("--blocks", type=int, nargs="+", default=[1, 2, 4, 16, 64, 256])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--baseline", default=None)
    ap.add_argument("--profile", type=int, default=None, metavar="K")
    args = ap.parse_args()
    out: dict[str, Any] = {"machine": machine_note(), "ldl_path": linalg.ldl_path()}
    if args.profile is not None:
        out["profile"] = {p: profile(p, args.profile, args.rounds) for p in args.parks}
    else:
        base = load_baseline(args.baseline) if args.baseline else None
        out["baseline"] = args.baseline
        out["parks"] = {p: per_block_count(p, args.blocks, args.rounds, base) for p in args.parks}
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    print(f"written to {RESULTS}")


if __name__ == "__main__":
    main()

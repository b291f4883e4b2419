"""Benchmark: windcli sweep over a time series against IPOPT (CasADi) built once and warm-started.

Run from the repository root::

    python benchmarks/bench_sweep.py [--steps 2000] [--warm-steps 500] [--year-steps 5256]
                                      [--repeat 3]

On the same machine and in the same run, for the paper's park and a generated 40-turbine park
(``windcli park generate --feeders 4 --per-feeder 10``), over one series of 10-minute steps
(seeded: per-turbine winds from an AR(1) process around a slowly drifting mean, requests at 90 %
of the available power with every tenth step at 110 %, Q at 0.2 P; case b):

(a) ``windcli.api.sweep`` with one worker (its defaults: every step cold, a chunk's steps solved
    together by the batched IPM), writing its chunk files and outputs to a temporary folder
    (series parsing, availability through the turbine model, the problems from the prepared
    park, the solve, the shared KKT check, the verifying power flow, the verdict and the files):
    steps/s, and the summary's ``solver_counts`` (the batched steps solved again alone, what the
    batched least-loss passes settled and the steps they left to the serial path), and the
    batched IPM's mean iterations per block of each kind of solve (the dispatch, the least-loss
    passes: ``batched_iterations``, counted by wrapping ``solve_batch_ipm``); the first
    ``--serial-steps`` steps again with ``batch=False`` (one solve after the other: steps/s,
    and how far its rows are from the batched ones); the first ``--warm-steps`` steps again
    with ``warm_start=True``: mean iterations of the steps that tried a warm start (every step
    but the first of a chunk; a warm row's iterations include its discarded attempts) against
    the same steps cold (and of the steps that used it), and how far the warm rows' set-points
    move from the cold ones;
(b) IPOPT through CasADi built once for the park and weights (the request a parameter, the
    bounds per step), warm-started primal and dual from the previous step (IPOPT's
    ``warm_start_init_point``), at the same tolerance (``tol`` 1e-10, the options of
    windcli.dispatch.solvers.ipopt), over the same steps: steps/s of the loop (per-step bounds and
    the IPOPT call; no checks), and its optima against ours;
(c) ``windcli.api.sweep`` with 2 worker processes on the same series (paper park), and a year
    of 10-minute steps (52,560) on the paper park with 2 workers: run on ``--year-steps`` steps
    of such a year and extrapolated (said so in the output) unless ``--year-steps 52560``.

(a) is timed after a 20-step sweep on a generated 2 x 3 park (not counted: what a process pays
once, importing pandas and pyarrow and the first calls, as importing CasADi is not in (b)).

(a) and (b) run ``--repeat`` times (default 3), alternated, on each park: the machine is shared
and its speed drifts by 20-30 % over minutes, so a ratio compares the runs of one round and the
figure is the median of the rounds' ratios (the steps/s reported are the median runs').

Ratios are (a)/(b) and (c)/(b) steps/s and warm/cold mean iterations (same steps). Results go to
benchmarks/results/sweep.json. Figures, not assertions: nothing fails on a slow run.

``--profile N`` runs only this: ``windcli.api.sweep`` on the first N steps of (a)'s ROWP series
in this process, with CPU timers (``time.process_time``) around its parts (the batched IPM by
kind of solve with its iterations a block, BatchLDL's factorisations and refined solves, the
polish, the batched checks, the least-loss answers, the chunks' batched solves; the rest is the
series, the availability and the output files), and how many steps lie below sum Pmin; to
benchmarks/results/sweep_profile.json (docs/scale.md, "Where a ROWP sweep's time goes").
``--ipopt-series CSV`` runs only (a) and (b), ``--repeat`` times alternated, on a ROWP series
file of ``windcli series`` (one ``wind_ms`` column: the issue's measured series), to
benchmarks/results/sweep_series.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from windcli import api
from windcli.dispatch.problem import PreparedPark, Request, Weights
from windcli.network.generate import generate_park_doc
from windcli.network.park import Park, load_park, park_from_dict
from windcli.optimize.ipm.linalg import ldl_path
from windcli.resource.availability import resolve_availability, turbine_power_curve_mw
from windcli.sweep.engine import CHUNK_STEPS

RESULTS = Path(__file__).resolve().parent / "results" / "sweep.json"
PROFILE = RESULTS.with_name("sweep_profile.json")
SERIES = RESULTS.with_name("sweep_series.json")
YEAR_STEPS = 52_560
TOL = 1e-10


def make_series(park: Park, n: int, seed: int) -> dict[str, np.ndarray]:
    """A seeded series of ``n`` 10-minute steps for ``park`` (module docstring)."""
    rng = np.random.default_rng(seed)
    nt = park.n_turbine
    mean = np.clip(9.5 + np.cumsum(rng.normal(0.0, 0.08, n)), 5.0, 16.0)
    wind = np.empty((n, nt))
    dev = rng.normal(0.0, 0.5, nt)
    for k in range(n):  # AR(1) per turbine around the park's mean
        dev = 0.9 * dev + rng.normal(0.0, 0.2, nt)
        wind[k] = np.clip(mean[k] + dev, 3.5, 24.0)
    wind = np.round(wind, 3)
    po = np.array([turbine_power_curve_mw(park, w)[0].sum() for w in wind])
    factor = np.where(np.arange(n) % 10 == 9, 1.10, 0.90)
    p = np.round(factor * po, 4)
    q = np.round(0.2 * p, 4)
    return {"t": 600.0 * np.arange(n), "p": p, "q": q, "wind": wind}


def write_series(park: Park, data: dict[str, np.ndarray], path: Path, n: int) -> Path:
    """The first ``n`` steps of ``data`` as a sweep series CSV (per-turbine wind columns)."""
    with path.open("w", encoding="utf-8") as fh:
        fh.write(
            "time,p_request_mw,q_request_mvar,"
            + ",".join(f"wind_ms:{name}" for name in park.turbine_names)
            + "\n"
        )
        for k in range(n):
            fh.write(
                f"{data['t'][k]:g},{data['p'][k]:.4f},{data['q'][k]:.4f},"
                + ",".join(f"{v:.3f}" for v in data["wind"][k])
                + "\n"
            )
    return path


@contextmanager
def counted_batched_solves() -> Iterator[dict[str, list[int]]]:
    """The batched IPM's iterations per block, by kind of solve: the dispatch ("dispatch") and
    each least-loss pass ("least_loss_<hold>_<cold|warm>": pass 1 is injections cold, pass 2
    delivery, pass 3 injections warm), counted by wrapping ``solve_batch_ipm`` (this process's
    solves only: with one worker, every solve of the sweep)."""
    import windcli.optimize.ipm.batched as batched

    counts: dict[str, list[int]] = {}
    solve = batched.solve_batch_ipm

    def counting(problem: Any, options: Any = None, warm_start: Any = None) -> Any:
        res = solve(problem, options, warm_start)
        hold = getattr(problem, "_hold", None)
        kind = (
            "dispatch"
            if hold is None
            else f"least_loss_{hold}_{'cold' if warm_start is None else 'warm'}"
        )
        its = counts.setdefault(kind, [0, 0])
        its[0] += int(np.sum(res.iterations))
        its[1] += int(problem.batch_size)
        return res

    batched.solve_batch_ipm = counting  # type: ignore[assignment]
    try:
        yield counts
    finally:
        batched.solve_batch_ipm = solve  # type: ignore[assignment]


def run_windcli(
    path: Path, park: Park, workers: int, warm: bool = False, batch: bool = True
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as out, counted_batched_solves() as counts:
        t0 = time.perf_counter()
        s = api.sweep(
            path,
            park,
            case="b",
            out_dir=out,
            workers=workers,
            warm_start=warm,
            tol=TOL,
            batch=batch,
        )
        wall = time.perf_counter() - t0
    frame = s.to_frame()
    ok = frame["status"] == "optimal"
    warm_rows = ok & frame["warm_start"]
    return {
        "steps": len(frame),
        "wall_s": wall,
        "steps_per_s": len(frame) / wall,
        "optimal": int(ok.sum()),
        "not_met": int((~frame["request_met"]).sum()),
        "mean_iterations": float(frame.loc[ok, "iterations"].mean()),
        "mean_iterations_warm": float(frame.loc[warm_rows, "iterations"].mean())
        if warm_rows.any()
        else None,
        "warm_started": int(frame["warm_start"].sum()),
        # the steps of a batch solved again alone and what the least-loss passes settled
        # (windcli/dispatch/batch_least_loss.py)
        "solver_counts": s.summary.extra.get("solver_counts", {}),
        # the batched IPM's mean iterations per block and the blocks, by kind of solve
        "batched_iterations": {
            k: {"mean": its / max(blocks, 1), "blocks": blocks}
            for k, (its, blocks) in sorted(counts.items())
        },
        "objective": frame["objective"].to_numpy(),
        "frame": frame,
    }


def run_ipopt(park: Park, data: dict[str, np.ndarray], n: int) -> dict[str, Any]:
    """(b): one CasADi nlpsol for the park and the weights, the request as a parameter, warm
    started primal and dual from the step before."""
    import casadi as cs

    from windcli.dispatch.solvers.ipopt import _objective_scale, build_casadi_nlp

    weights = Weights.case("b")
    prepared = PreparedPark(park)

    def problem(k: int) -> Any:
        av = resolve_availability(park, wind_ms=list(data["wind"][k]))
        return prepared.problem(
            Request(float(data["p"][k]), float(data["q"][k])),
            weights,
            av.p_max_mw,
            av.p_min_mw,
            av.q_min_mvar,
            av.q_max_mvar,
        )

    t_build = time.perf_counter()
    first = problem(0)
    lay = first.layout
    xs, _, gs = build_casadi_nlp(first)
    par = cs.SX.sym("p", 2)  # P_total, Q_total [pu]
    loss = xs[lay.loss]
    fs = (
        weights.p1 * (xs[lay.pd] - par[0]) ** 2
        + weights.p2 * (xs[lay.qd] - par[1]) ** 2
        + weights.p3 * cs.sumsqr(loss)
    )
    x0 = first.initial_point()
    common = {
        "print_level": 0,
        "sb": "yes",
        "tol": TOL,
        "max_iter": 500,
        "obj_scaling_factor": _objective_scale(first, x0),
        "mu_strategy": "adaptive",
        "mu_min": min(1e-11, 1e-6 * TOL),
        "bound_relax_factor": 1e-12,
    }
    nlp = {"x": xs, "p": par, "f": fs, "g": gs}
    cold = cs.nlpsol("cold", "ipopt", nlp, {"print_time": False, "ipopt": common})
    warm_opts = {
        **common,
        "warm_start_init_point": "yes",
        "warm_start_bound_push": 1e-9,
        "warm_start_bound_frac": 1e-9,
        "warm_start_slack_bound_push": 1e-9,
        "warm_start_slack_bound_frac": 1e-9,
        "warm_start_mult_bound_push": 1e-9,
        "mu_init": 1e-6,
    }
    warm = cs.nlpsol("warm", "ipopt", nlp, {"print_time": False, "ipopt": warm_opts})
    build_s = time.perf_counter() - t_build
    base = park.s_mva
    objective = np.full(n, np.nan)
    iterations = np.zeros(n, dtype=int)
    statuses: list[str] = []
    prev: dict[str, Any] | None = None
    t0 = time.perf_counter()
    for k in range(n):
        pb = first if k == 0 else problem(k)
        args = {
            "lbx": pb.x_lower,
            "ubx": pb.x_upper,
            "lbg": 0.0,
            "ubg": 0.0,
            "p": [data["p"][k] / base, data["q"][k] / base],
        }
        if prev is None:
            sol = cold(x0=pb.initial_point(), **args)
            stats = cold.stats()
        else:
            sol = warm(x0=prev["x"], lam_x0=prev["lam_x"], lam_g0=prev["lam_g"], **args)
            stats = warm.stats()
            if not stats["success"]:  # a failed warm start: the step again cold
                sol = cold(x0=pb.initial_point(), **args)
                stats = cold.stats()
        statuses.append(str(stats["return_status"]))
        iterations[k] = int(stats["iter_count"])
        if stats["success"]:
            objective[k] = float(sol["f"])
            prev = sol
        else:
            prev = None
    wall = time.perf_counter() - t0
    return {
        "steps": n,
        "build_s": build_s,
        "wall_s": wall,
        "steps_per_s": n / wall,
        "succeeded": int(sum(s == "Solve_Succeeded" for s in statuses)),
        "mean_iterations": float(iterations[1:].mean()) if n > 1 else float(iterations.mean()),
        "objective": objective,
    }


def median_run(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The run of median steps/s (the lower middle one of an even number)."""
    ranked = sorted(runs, key=lambda r: r["steps_per_s"])
    return ranked[(len(ranked) - 1) // 2]


def objective_diffs(ours: np.ndarray, ipopt: np.ndarray) -> dict[str, float]:
    """Ours against IPOPT's optimum: the largest absolute difference [pu^2], the largest
    relative one over the steps whose objective exceeds 1e-6 pu^2 (below it, where the request
    is met to ~1e-3 pu, a relative figure measures round-off, not the optimum), and on how many
    steps each is above the other by more than 1e-6 relative."""
    ok = np.isfinite(ours) & np.isfinite(ipopt)
    o, i = ours[ok], ipopt[ok]
    d = np.abs(o - i)
    big = np.abs(i) > 1e-6
    return {
        "objective_vs_ipopt_max_abs_pu2": float(d.max()) if d.size else float("nan"),
        "objective_vs_ipopt_max_rel_above_1e-6": float(np.max(d[big] / np.abs(i[big])))
        if big.any()
        else float("nan"),
        "ours_above_ipopt_steps": int(np.sum(o > i * (1 + 1e-6) + 1e-14)),
        "ipopt_above_ours_steps": int(np.sum(i > o * (1 + 1e-6) + 1e-14)),
    }


def machine_note() -> dict[str, Any]:
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    try:
        load = os.getloadavg()
    except OSError:
        load = (float("nan"),) * 3
    return {
        "nproc": affinity if affinity is not None else os.cpu_count(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "system": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "load_average_at_start": list(load),
    }


def _strip(run: dict[str, Any]) -> dict[str, Any]:
    """A run's figures for the results file (not its objective values nor its frame)."""
    return {k: v for k, v in run.items() if k not in ("objective", "frame")}


def alternated_rounds(
    name: str, park: Park, data: Any, path: Path, steps: int, repeat: int
) -> tuple[dict[str, Any], dict[str, Any], list[tuple[dict[str, Any], dict[str, Any]]]]:
    """(a) and (b) alternated ``repeat`` times: the machine is shared and its speed drifts over
    minutes; a round's ratio compares runs a minute apart, the median of the rounds' ratios is
    the figure (each round's figures are in the results). The median runs and the rounds."""
    rounds: list[tuple[dict[str, Any], dict[str, Any]]] = []
    for r in range(repeat):
        a_r = run_windcli(path, park, 1)
        b_r = run_ipopt(park, data, steps)
        rounds.append((a_r, b_r))
        print(
            f"[{name}] round {r + 1}: (a) windcli 1 worker {a_r['steps_per_s']:.1f} "
            f"steps/s, (b) IPOPT warm {b_r['steps_per_s']:.1f} steps/s, ratio "
            f"{a_r['steps_per_s'] / b_r['steps_per_s']:.2f}"
        )
    a = median_run([ar for ar, _ in rounds])
    b = median_run([br for _, br in rounds])
    return a, b, rounds


def serial_prefix(
    name: str, park: Park, data: Any, tmpd: Path, a: dict[str, Any], n_ser: int
) -> tuple[dict[str, Any], float, bool]:
    """The first ``n_ser`` steps one by one (--no-batch): the run, the largest set-point
    difference from the batched rows and whether every status is the same."""
    ser_path = write_series(park, data, tmpd / f"{name}-serial.csv", n_ser)
    a1 = run_windcli(ser_path, park, 1, batch=False)
    print(f"[{name}] (a) windcli 1 worker, --no-batch: {a1['steps_per_s']:.1f} steps/s")
    f1, fb = a1["frame"], a["frame"].iloc[:n_ser]
    setpoint_cols = [c for c in f1.columns if c.startswith(("p_mw:", "q_mvar:"))]
    batch_vs_serial = float(
        np.nanmax(np.abs(f1[setpoint_cols].to_numpy() - fb[setpoint_cols].to_numpy()))
    )
    same_status = bool((f1["status"].to_numpy() == fb["status"].to_numpy()).all())
    return a1, batch_vs_serial, same_status


def warm_prefix(
    name: str, park: Park, warm_path: Path, a: dict[str, Any], n_warm: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The first ``n_warm`` steps warm-started: the run, and its iterations and set-points
    against the cold rows of the same steps."""
    aw = run_windcli(warm_path, park, 1, warm=True)
    fw, fc = aw["frame"], a["frame"].iloc[:n_warm]
    # every step that tried a warm start: not the first of its chunk, the step before optimal
    # (a warm row's iterations count its discarded attempts too)
    k = np.arange(len(fw))
    prev_ok = np.concatenate([[False], (fw["status"] == "optimal").to_numpy()[:-1]])
    tried = (k % CHUNK_STEPS != 0) & prev_ok
    used = fw["warm_start"].to_numpy()
    its_w = float(fw.loc[tried, "iterations"].mean())
    its_c = float(fc.loc[tried, "iterations"].mean())
    its_w_used = float(fw.loc[used, "iterations"].mean())
    its_c_used = float(fc.loc[used, "iterations"].mean())
    print(
        f"[{name}] (a) first {n_warm} steps, the {int(tried.sum())} that tried a warm "
        f"start: warm {its_w:.2f} its, cold {its_c:.2f} ({int(used.sum())} used it: "
        f"warm {its_w_used:.2f}, cold {its_c_used:.2f})"
    )
    # warm vs cold rows on the same steps: how far the warm start moves the answers
    pcols = [c for c in fw.columns if c.startswith("p_mw:")]
    qcols = [c for c in fw.columns if c.startswith("q_mvar:")]
    figures = {
        "warm_tried_steps": int(tried.sum()),
        "warm_used_steps": int(used.sum()),
        "warm_iterations_same_steps": its_w,
        "cold_iterations_same_steps": its_c,
        "warm_over_cold_iterations": its_w / its_c,
        "warm_over_cold_iterations_used_steps": its_w_used / its_c_used,
        "warm_vs_cold_max_abs_p_mw": float(
            np.nanmax(np.abs(fw[pcols].to_numpy() - fc[pcols].to_numpy()))
        ),
        "warm_vs_cold_max_abs_q_mvar": float(
            np.nanmax(np.abs(fw[qcols].to_numpy() - fc[qcols].to_numpy()))
        ),
    }
    return aw, figures


def two_workers_and_year(
    name: str, park: Park, path: Path, tmpd: Path, b: dict[str, Any], year_steps: int
) -> dict[str, Any]:
    """(c): the same series on 2 worker processes, and a year of 10-minute steps on 2 workers
    (``year_steps`` of it measured, the rest extrapolated and said so)."""
    c = run_windcli(path, park, 2)
    print(f"[{name}] (c) windcli 2 workers: {c['steps_per_s']:.1f} steps/s")
    ny = min(year_steps, YEAR_STEPS)
    ypath = write_series(park, make_series(park, ny, 11), tmpd / "year.csv", ny)
    y = run_windcli(ypath, park, 2)
    year_s = y["wall_s"] * YEAR_STEPS / ny
    how = f"extrapolated from {ny} steps" if ny < YEAR_STEPS else "measured"
    print(f"[{name}] (c) year, 2 workers: {year_s / 60:.1f} min ({how})")
    return {
        "c_windcli_2_workers": _strip(c),
        "ratio_c_over_b": c["steps_per_s"] / b["steps_per_s"],
        "year_2_workers": {
            "measured_steps": ny,
            "measured_wall_s": y["wall_s"],
            "steps_per_s": y["steps_per_s"],
            "year_wall_s": year_s,
            "extrapolated": ny < YEAR_STEPS,
        },
    }


def bench_park(name: str, args: argparse.Namespace, tmpd: Path) -> dict[str, Any]:
    """Every measurement of one park, as the results file's row."""
    if name == "rowp":  # the IEA Wind 740-10-MW reference plant (74 turbines, 66 kV)
        park = load_park(str(Path(__file__).parents[1] / "data" / "rowp_regular.toml"))
    else:
        park = (
            load_park(None)
            if name == "paper"
            else park_from_dict(generate_park_doc(4, 10, preset="paper"))
        )
    data = make_series(park, args.steps, 7)
    path = write_series(park, data, tmpd / f"{name}.csv", args.steps)
    n_warm = min(args.warm_steps, args.steps)  # the same first steps, warm-started
    warm_path = write_series(park, data, tmpd / f"{name}-warm.csv", n_warm)
    a, b, rounds = alternated_rounds(name, park, data, path, args.steps, args.repeat)
    ratios = [ar["steps_per_s"] / br["steps_per_s"] for ar, br in rounds]
    print(
        f"[{name}] (a) windcli 1 worker: {a['steps_per_s']:.1f} steps/s, (b) IPOPT warm: "
        f"{b['steps_per_s']:.1f} steps/s (medians of {args.repeat}); ratio, median of "
        f"the rounds: {float(np.median(ratios)):.2f}"
    )
    per_kind = ", ".join(
        f"{k} {v['mean']:.2f} ({v['blocks']} blocks)" for k, v in a["batched_iterations"].items()
    )
    print(f"[{name}] (a) batched IPM iterations a block: {per_kind}")
    a1, batch_vs_serial, same_status = serial_prefix(
        name, park, data, tmpd, a, min(args.serial_steps, args.steps)
    )
    aw, warm = warm_prefix(name, park, warm_path, a, n_warm)
    row: dict[str, Any] = {
        "turbines": park.n_turbine,
        "a_windcli_1_worker": _strip(a),
        "a_serial_prefix": _strip(a1),
        "batch_vs_serial_max_abs_setpoint_mw_mvar": batch_vs_serial,
        "batch_vs_serial_same_status": same_status,
        "ratio_a_serial_over_b": a1["steps_per_s"] / b["steps_per_s"],
        "a_warm_prefix": _strip(aw),
        "b_ipopt_warm": {k: v for k, v in b.items() if k != "objective"},
        "ratio_a_over_b": float(np.median(ratios)),
        "ratio_a_over_b_rounds": ratios,
        "a_steps_per_s_rounds": [ar["steps_per_s"] for ar, _ in rounds],
        "b_steps_per_s_rounds": [br["steps_per_s"] for _, br in rounds],
        **{k: v for k, v in warm.items() if not k.startswith("warm_vs_cold")},
        **objective_diffs(a["objective"], b["objective"]),
        **{k: v for k, v in warm.items() if k.startswith("warm_vs_cold")},
    }
    if name == "paper":
        row.update(two_workers_and_year(name, park, path, tmpd, b, args.year_steps))
    return row


@contextmanager
def timed_parts() -> Iterator[dict[str, list[float]]]:
    """CPU time (``time.process_time``) and calls of the parts of a sweep, by wrapping them in
    this process: the batched IPM by kind of solve (as :func:`counted_batched_solves`, with
    its iterations per block), and inside it BatchLDL's factorisations and refined solves and
    the polish; the batched checks of the dispatch and of the least-loss points; the
    least-loss answers; the chunk's whole batched solve (``StepSolver.solve_batch``)."""
    import windcli.dispatch.batch_judge as bj
    import windcli.dispatch.batch_least_loss as bll
    import windcli.optimize.ipm.batched as batched
    import windcli.optimize.ipm.linalg as linalg
    import windcli.optimize.ipm.polish as polish
    import windcli.sweep.engine as engine

    parts: dict[str, list[float]] = {}  # name: [seconds, calls, iterations, blocks, largest]
    saved: list[tuple[Any, str, Any]] = []

    def wrap(owner: Any, attr: str, name: Any) -> None:
        f = getattr(owner, attr)
        saved.append((owner, attr, f))

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.process_time()
            out = f(*args, **kwargs)
            key = name(*args, **kwargs) if callable(name) else name
            row = parts.setdefault(key, [0.0, 0, 0, 0, 0])
            row[0] += time.process_time() - t0
            row[1] += 1
            if hasattr(out, "iterations") and key.startswith("ipm"):
                its = np.asarray(out.iterations)
                row[2] += int(its.sum())
                row[3] += its.size
                row[4] = max(row[4], int(its.max(initial=0)))
            return out

        setattr(owner, attr, timed)

    def kind(problem: Any, options: Any = None, warm_start: Any = None) -> str:
        hold = getattr(problem, "_hold", None)
        if hold is None:
            return "ipm: the dispatch"
        return f"ipm: least-loss {hold} {'cold' if warm_start is None else 'warm'}"

    wrap(batched, "solve_batch_ipm", kind)
    wrap(linalg.BatchLDL, "solve", "  BatchLDL refined solves")
    wrap(linalg.BatchLDL, "factorise_with", "  BatchLDL factorisations")
    wrap(polish, "polish_batch_result", "  the polish")
    wrap(bj, "judge_batch", "checks: the dispatch")
    wrap(bll, "judge_batch", "checks: least-loss points")
    wrap(bll, "least_loss_answer", "least-loss answers (least_loss_answer)")
    wrap(engine.StepSolver, "solve_batch", "StepSolver.solve_batch (all of the above)")
    try:
        yield parts
    finally:
        for owner, attr, f in reversed(saved):
            setattr(owner, attr, f)


def profile_rowp(steps: int, tmpd: Path, series: Path | None = None) -> dict[str, Any]:
    """``--profile N``: where the time of ``api.sweep`` goes on N steps of the ROWP series of
    (a), or on the series file ``series`` (``--profile-series``, all its steps), in one process
    after a 10-step sweep of the same park (imports and first calls), timed by
    :func:`timed_parts`; and how many steps of (a)'s series lie below sum Pmin."""
    park = load_park(str(Path(__file__).parents[1] / "data" / "rowp_regular.toml"))
    data = make_series(park, steps, 7)
    path = series or write_series(park, data, tmpd / "rowp-profile.csv", steps)
    run_windcli(write_series(park, data, tmpd / "rowp-first.csv", 10), park, 1)
    with tempfile.TemporaryDirectory() as out, timed_parts() as parts:
        c0 = time.process_time()
        s = api.sweep(path, park, case="b", out_dir=out, workers=1, tol=TOL)
        cpu = time.process_time() - c0
    sum_pmin = np.array(
        [resolve_availability(park, wind_ms=list(w)).p_min_mw.sum() for w in data["wind"]]
    )
    below = int(np.sum(data["p"] < sum_pmin)) if series is None else None
    steps = len(s.to_frame())
    print(f"[rowp] profile of api.sweep on {steps} steps of {path.name}: {cpu:.2f} s CPU")
    for key in sorted(parts):
        sec, calls, its, blocks, top = parts[key]
        extra = (
            f", {its / blocks:.2f} iterations a block (largest {top}, {blocks} blocks)"
            if blocks
            else ""
        )
        print(f"  {key:44s} {sec:7.3f} s {100 * sec / cpu:5.1f} %  {calls} calls" + extra)
    counts = s.summary.extra.get("solver_counts", {})
    where = "not counted (a series file)" if below is None else f"{below} of {steps}"
    print(f"  steps below sum Pmin: {where}; solver_counts {counts}")
    return {
        "steps": steps,
        "cpu_s": cpu,
        "parts": {
            k: dict(zip(("cpu_s", "calls", "iterations", "blocks", "largest"), v, strict=True))
            for k, v in parts.items()
        },
        "below_sum_pmin": below,
        "solver_counts": counts,
    }


def series_rounds(path: Path, repeat: int) -> dict[str, Any]:
    """``--ipopt-series CSV``: (a) and (b) alternated ``repeat`` times on a ROWP series file
    with one ``wind_ms`` column (a P set-point, a limit or both, as ``windcli series`` writes
    them; (b) tracks each step's P as the sweep does, ``Request.of``): the issue's measured
    series (docs/scale.md)."""
    import pandas as pd

    park = load_park(str(Path(__file__).parents[1] / "data" / "rowp_regular.toml"))
    frame = pd.read_csv(path)
    n = len(frame)
    nan = pd.Series(np.nan, index=frame.index)
    setp, lim = frame.get("p_request_mw", nan), frame.get("p_limit_mw", nan)
    p = np.array(
        [
            Request.of(None if np.isnan(a) else a, 0.0, None if np.isnan(b) else b).p_mw
            for a, b in zip(setp, lim, strict=True)
        ]
    )
    wind = np.repeat(frame["wind_ms"].to_numpy(dtype=float)[:, None], park.n_turbine, axis=1)
    data = {"p": p, "q": frame["q_request_mvar"].to_numpy(dtype=float), "wind": wind}
    run_windcli(path, park, 1)  # imports and first calls, not counted
    a, b, rounds = alternated_rounds("rowp-series", park, data, path, n, repeat)
    ratios = [ar["steps_per_s"] / br["steps_per_s"] for ar, br in rounds]
    print(
        f"[rowp-series] {path.name}, {n} steps: ratio (a)/(b), median of the rounds "
        f"{float(np.median(ratios)):.2f}; solver_counts {a['solver_counts']}"
    )
    return {
        "series": str(path),
        "steps": n,
        "ratio_a_over_b": float(np.median(ratios)),
        "ratio_a_over_b_rounds": ratios,
        "a_steps_per_s_rounds": [ar["steps_per_s"] for ar, _ in rounds],
        "b_steps_per_s_rounds": [br["steps_per_s"] for _, br in rounds],
        "b_mean_iterations": b["mean_iterations"],
        "a_windcli_1_worker": _strip(a),
        **objective_diffs(a["objective"], b["objective"]),
    }


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--warm-steps", type=int, default=500)
    ap.add_argument(
        "--serial-steps", type=int, default=400, help="steps of the one-by-one run (--no-batch)"
    )
    ap.add_argument("--year-steps", type=int, default=5256, help="steps of the year run (c)")
    ap.add_argument("--parks", nargs="+", default=["paper", "gen40"], help="paper, gen40, rowp")
    ap.add_argument(
        "--ipopt-series",
        type=Path,
        default=None,
        metavar="CSV",
        help="only (a) and (b) alternated on this ROWP series file (one wind_ms column)",
    )
    ap.add_argument(
        "--profile-series",
        type=Path,
        default=None,
        metavar="CSV",
        help="with --profile: this ROWP series file instead of (a)'s",
    )
    ap.add_argument(
        "--profile",
        type=int,
        default=0,
        metavar="N",
        help="only the CPU time of the parts of a ROWP sweep of N steps (docs/scale.md)",
    )
    ap.add_argument(
        "--repeat",
        type=int,
        default=3,
        help="rounds of (a) then (b) per park, alternated; the ratio is the median of the rounds'",
    )
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat: expected >= 1")
    for flag, v in (("--serial-steps", args.serial_steps), ("--warm-steps", args.warm_steps)):
        if v < 2:
            ap.error(f"{flag}: expected >= 2 steps, got {v}")
    return args


def main() -> None:
    args = parse_args()
    note = machine_note()
    # BatchLDL's path (40 turbines): the compiled kernel or numpy (not built); the same floats
    out: dict[str, Any] = {
        "machine": note,
        "steps": args.steps,
        "ldl_path": ldl_path(),
        "parks": {},
    }
    print(f"machine: {note}")
    print(f"BatchLDL path: {ldl_path()}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)  # a fresh clone has no results/ yet
    if args.ipopt_series:
        out["rowp_series"] = series_rounds(args.ipopt_series, args.repeat)
        SERIES.write_text(json.dumps(out, indent=2, default=float) + "\n", encoding="utf-8")
        print(f"wrote {SERIES}")
        return
    if args.profile:
        with tempfile.TemporaryDirectory() as tmp:
            out["profile_rowp"] = profile_rowp(args.profile, Path(tmp), args.profile_series)
        PROFILE.write_text(json.dumps(out, indent=2, default=float) + "\n", encoding="utf-8")
        print(f"wrote {PROFILE}")
        return
    with tempfile.TemporaryDirectory() as tmp:
        tmpd = Path(tmp)
        # One short sweep on another park first, so that what a process pays once (importing
        # pandas and pyarrow for the chunk files, numpy's and scipy's first calls) is not
        # counted in (a), as importing CasADi is not counted in (b); nothing of the measured
        # parks is prepared or cached by it (measured: the paper park's 2000 steps 2.8 s as the
        # first sweep of the process, 2.3 s after this).
        spare = park_from_dict(generate_park_doc(2, 3, preset="paper"))
        warmup = time.perf_counter()
        run_windcli(
            write_series(spare, make_series(spare, 20, 3), tmpd / "warmup.csv", 20), spare, 1
        )
        out["warmup_sweep_s"] = time.perf_counter() - warmup
        print(f"warm-up sweep (2 x 3 park, 20 steps, not counted): {out['warmup_sweep_s']:.2f} s")
        for name in args.parks:
            row = bench_park(name, args, tmpd)
            out["parks"][name] = row
            print(json.dumps(row, indent=2, default=float))
    RESULTS.write_text(json.dumps(out, indent=2, default=float) + "\n", encoding="utf-8")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()

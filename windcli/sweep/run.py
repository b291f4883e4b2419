"""Run a sweep: check the inputs, cut the series, run the chunks (here, in processes or on
Dask), write each chunk as it finishes, then the table and the summary."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windcli.core.errors import InputError
from windcli.core.status import SolverStatus
from windcli.dispatch.problem import Weights
from windcli.dispatch.verdict import OUTCOMES
from windcli.network.park import Park
from windcli.sweep.engine import (
    CHUNK_STEPS,
    ChunkRows,
    SweepSettings,
    SweepSpec,
    cut,
    make_token,
)
from windcli.sweep.series import Series
from windcli.sweep.store import SweepStore, chunk_frame


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep delivered, in energy over the series' time steps and in counts.

    Energies integrate each step's power over its duration (:attr:`Series.step_hours`).
    Delivered energy, deviation and losses count the steps with a point (optimal); the
    requested energy counts every step. ``deviation_mwh`` = delivered - requested over the steps
    with a point (signed), ``abs_deviation_mwh`` the sum of |shortfall| x duration.
    """

    n_step: int
    n_optimal: int
    n_not_optimal: int
    n_not_met: int
    statuses: dict[str, int]
    #: per quantity ("p", "q"): steps met, short and over (the verdict's outcomes)
    outcomes: dict[str, dict[str, int]]
    #: P short of / over its target, integrated over the steps with a point [MWh, >= 0]
    energy_short_mwh: float
    energy_over_mwh: float
    energy_requested_mwh: float
    energy_delivered_mwh: float
    deviation_mwh: float
    abs_deviation_mwh: float
    reactive_requested_mvarh: float
    reactive_delivered_mvarh: float
    losses_mwh: float
    mean_iterations: float
    mean_iterations_warm: float | None
    mean_iterations_cold: float | None
    warm_started: int
    #: how this run went (not part of the rows)
    computed_steps: int
    resumed_steps: int
    wall_time_s: float
    steps_per_s: float
    workers: int
    scheduler: str | None
    chunk_steps: int
    not_optimal_times: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)
    #: the most loaded rated branch over the sweep: its largest loading [% of its rating], the
    #: branch and the step's time (None, "", "" where the park rates none)
    max_loading_pct: float | None = None
    max_loading_branch: str = ""
    max_loading_time: str = ""

    def to_dict(self) -> dict[str, Any]:
        def fin(v: float | None) -> float | None:
            return None if v is None or not np.isfinite(v) else float(v)

        return {
            "steps": self.n_step,
            "optimal": self.n_optimal,
            "not_optimal": self.n_not_optimal,
            "not_met": self.n_not_met,
            "statuses": dict(self.statuses),
            "outcomes": {k: dict(v) for k, v in self.outcomes.items()},
            "energy_short_mwh": fin(self.energy_short_mwh),
            "energy_over_mwh": fin(self.energy_over_mwh),
            "energy_requested_mwh": fin(self.energy_requested_mwh),
            "energy_delivered_mwh": fin(self.energy_delivered_mwh),
            "deviation_mwh": fin(self.deviation_mwh),
            "abs_deviation_mwh": fin(self.abs_deviation_mwh),
            "reactive_requested_mvarh": fin(self.reactive_requested_mvarh),
            "reactive_delivered_mvarh": fin(self.reactive_delivered_mvarh),
            "losses_mwh": fin(self.losses_mwh),
            "mean_iterations": fin(self.mean_iterations),
            "mean_iterations_warm": fin(self.mean_iterations_warm),
            "mean_iterations_cold": fin(self.mean_iterations_cold),
            "warm_started": self.warm_started,
            "not_optimal_times": list(self.not_optimal_times[:100]),
            "max_loading": {
                "pct": fin(self.max_loading_pct),
                "branch": self.max_loading_branch,
                "time": self.max_loading_time,
            },
            "run": {
                "computed_steps": self.computed_steps,
                "resumed_steps": self.resumed_steps,
                "wall_time_s": self.wall_time_s,
                "steps_per_s": fin(self.steps_per_s),
                "workers": self.workers,
                "scheduler": self.scheduler,
                "chunk_steps": self.chunk_steps,
                **self.extra,
            },
        }


def summarize(frame: Any, hours: np.ndarray, **run: Any) -> SweepSummary:
    """The :class:`SweepSummary` of a table of rows (``run``: the run's own figures)."""
    status = frame["status"].to_numpy()
    ok = status == SolverStatus.OPTIMAL.value
    its = frame["iterations"].to_numpy(dtype=float)
    warm = frame["warm_start"].to_numpy(dtype=bool)
    met = frame["request_met"].to_numpy(dtype=bool)
    pp = np.where(ok, frame["pcc_p_mw"].to_numpy(dtype=float), 0.0)
    pq = np.where(ok, frame["pcc_q_mvar"].to_numpy(dtype=float), 0.0)
    loss = np.where(ok, frame["losses_kw"].to_numpy(dtype=float), 0.0)
    # the P each step tracked (a set-point, a limit or the lower of both)
    preq = frame["p_request_mw"].to_numpy(dtype=float)
    if "p_limit_mw" in frame:
        preq = np.fmin(preq, frame["p_limit_mw"].to_numpy(dtype=float))
    qreq = frame["q_request_mvar"].to_numpy(dtype=float)
    outcomes = {
        k: {o: int(np.sum(frame[f"{k}_outcome"].to_numpy() == o)) for o in OUTCOMES}
        for k in ("p", "q")
    }
    dev = np.where(ok, pp - preq, 0.0)
    p_short = ok & (frame["p_outcome"].to_numpy() == "short")
    p_over = ok & (frame["p_outcome"].to_numpy() == "over")
    values, counts = np.unique(status, return_counts=True)
    times = frame["time"].astype(str).to_numpy()
    cold_ok = ok & ~warm
    loading: dict[str, Any] = {}
    if "max_loading_pct" in frame:
        pct = np.where(ok, frame["max_loading_pct"].to_numpy(dtype=float), np.nan)
        if np.isfinite(pct).any():
            k = int(np.nanargmax(pct))
            loading = {
                "max_loading_pct": float(pct[k]),
                "max_loading_branch": str(frame["max_loading_branch"].iloc[k]),
                "max_loading_time": str(times[k]),
            }
    return SweepSummary(
        n_step=len(frame),
        n_optimal=int(ok.sum()),
        n_not_optimal=int((~ok).sum()),
        n_not_met=int((~met).sum()),
        statuses={str(v): int(c) for v, c in zip(values, counts, strict=True)},
        outcomes=outcomes,
        energy_short_mwh=float((np.where(p_short, -dev, 0.0)) @ hours),
        energy_over_mwh=float((np.where(p_over, dev, 0.0)) @ hours),
        energy_requested_mwh=float(preq @ hours),
        energy_delivered_mwh=float(pp @ hours),
        deviation_mwh=float(((pp - preq) * ok) @ hours),
        abs_deviation_mwh=float((np.abs(pp - preq) * ok) @ hours),
        reactive_requested_mvarh=float(qreq @ hours),
        reactive_delivered_mvarh=float(pq @ hours),
        losses_mwh=float(loss @ hours) / 1e3,
        mean_iterations=float(its[ok].mean()) if ok.any() else float("nan"),
        mean_iterations_warm=float(its[ok & warm].mean()) if (ok & warm).any() else None,
        mean_iterations_cold=float(its[cold_ok].mean()) if cold_ok.any() else None,
        warm_started=int(warm.sum()),
        not_optimal_times=tuple(times[~ok]),
        **loading,
        **run,
    )


@dataclass(frozen=True)
class SweepRun:
    """The rows (a pandas DataFrame, columns as :func:`~windcli.sweep.store.chunk_frame`), the
    summary, and the files written (none for a sweep kept in memory)."""

    frame: Any
    summary: SweepSummary
    files: tuple[Path, ...] = ()


@dataclass(frozen=True)
class RunOptions:
    """How a sweep or a fleet runs, not what each step solves (that is the spec's): where the
    rows go (``out_dir``; None: in memory), ``workers`` (processes, or a Dask LocalCluster's
    workers with ``scheduler="local"``), ``scheduler`` (a Dask scheduler address), ``resume``
    (continue the run in ``out_dir``), ``chunk_steps`` (the unit of work, output and warm
    starts) and the progress callbacks ``on_start(total_steps, steps_already_done)``,
    ``on_chunk(steps_in_chunk, total_done)`` and ``on_step(step_index)`` (serial runs only).
    Bad values are bad input naming the Python parameter, raised on construction (before any
    work)."""

    out_dir: str | Path | None = None
    workers: int = 1
    scheduler: str | None = None
    resume: bool = False
    chunk_steps: int = CHUNK_STEPS
    on_step: Callable[[int], None] | None = None
    on_chunk: Callable[[int, int], None] | None = None
    on_start: Callable[[int, int], None] | None = None

    def __post_init__(self) -> None:
        w, c = self.workers, self.chunk_steps
        if not isinstance(w, int) or isinstance(w, bool) or w < 1:
            raise InputError("workers", "value", w, "a whole number of processes >= 1")
        if not isinstance(c, int) or isinstance(c, bool) or c < 1:
            raise InputError("chunk_steps", "value", c, "a whole number of steps >= 1")
        if self.resume and self.out_dir is None:
            raise InputError("resume", "value", True, "an out_dir to resume from")
        if self.scheduler is not None and not str(self.scheduler).strip():
            raise InputError(
                "scheduler", "value", self.scheduler, "'local' or a Dask scheduler address"
            )


@dataclass
class _ParkSweep:
    """One park's part of a run: its spec and chunks, the chunks still to compute, where its
    rows go (a :class:`SweepStore` or frames in memory), and how many were computed now."""

    park: Park
    series: Series
    spec: SweepSpec
    chunks: list[Any]
    todo: list[Any]
    store: SweepStore | None
    resumed_steps: int
    chunk_steps: int
    frames: dict[int, Any] = field(default_factory=dict)
    computed: int = 0
    #: the computed chunks' solver counts summed (ChunkRows.stats: steps solved alone, the
    #: least-loss passes'); in the summary's "run"
    stats: dict[str, float] = field(default_factory=dict)

    def write(self, rows: ChunkRows) -> None:
        """A finished chunk's rows: written as a chunk file, or kept."""
        s = self.series
        frame = chunk_frame(
            rows, s.time, s.p_request_mw, s.q_request_mvar, self.park.turbine_names, s.p_limit_mw
        )
        if self.store is not None:
            self.store.write_chunk(rows.index, frame)
        # kept too, so that finish does not read the chunk files it wrote back (0.2 s of a
        # 2000-step ROWP sweep's 10 s)
        self.frames[rows.index] = frame
        self.computed += rows.n_step
        for key, value in rows.stats.items():
            self.stats[key] = self.stats.get(key, 0.0) + value

    def _counts(self) -> dict[str, Any]:
        """The solver counts of the computed chunks, for the summary's "run" (none without)."""
        return {"solver_counts": {k: int(v) for k, v in self.stats.items()}} if self.stats else {}

    def finish(self, solve_wall_s: float, t_start: float, **run: Any) -> SweepRun:
        """The table, its summary and the files of this park."""
        if self.store is not None:
            frame = self.store.read_chunks(len(self.chunks), self.frames)
        else:
            import pandas as pd

            frame = pd.concat([self.frames[i] for i in range(len(self.chunks))], ignore_index=True)
        summary = summarize(
            frame,
            self.series.step_hours,
            computed_steps=self.computed,
            resumed_steps=self.resumed_steps,
            wall_time_s=time.perf_counter() - t_start,
            steps_per_s=(
                self.computed / solve_wall_s if solve_wall_s > 0 and self.computed else float("nan")
            ),
            chunk_steps=self.chunk_steps,
            **{**run, "extra": {**run.get("extra", {}), **self._counts()}},
        )
        files: tuple[Path, ...] = ()
        if self.store is not None:
            files = tuple(self.store.finish(frame, summary.to_dict()))
        return SweepRun(frame, summary, files)


def _prepare(
    park: Park,
    series: Series,
    weights: Weights,
    settings: SweepSettings,
    out_dir: str | Path | None,
    resume: bool,
    chunk_steps: int,
    out_name: str = "out_dir",
) -> _ParkSweep:
    """Cut one park's series into chunks and open its output folder (the chunks already
    written there are not recomputed with ``resume``)."""
    spec = SweepSpec(park, weights, settings, series.kind)
    limit = series.p_limit_mw
    arrays = (series.time, series.p_request_mw, series.q_request_mvar, series.values)
    token = make_token(spec, arrays if limit is None else (*arrays, limit), chunk_steps)
    spec = SweepSpec(park, weights, settings, series.kind, token)
    chunks = cut(series.p_request_mw, series.q_request_mvar, series.values, chunk_steps, limit)
    store = SweepStore(out_dir, out_name) if out_dir is not None else None
    done: set[int] = set()
    if store is not None:
        manifest = {
            "token": token,
            "n_step": series.n_step,
            "n_chunks": len(chunks),
            "chunk_steps": chunk_steps,
            "series": series.source,
            "park": park.source,
        }
        done = store.open(manifest, resume)
    todo = [c for c in chunks if c.index not in done]
    resumed = sum(c.n_step for c in chunks if c.index in done)
    return _ParkSweep(park, series, spec, chunks, todo, store, resumed, chunk_steps)


def _execute(parts: dict[str, _ParkSweep], run: RunOptions) -> dict[str, Any]:
    """Every part's chunks on one pool of workers (:mod:`windcli.sweep.scale`); each finished
    chunk is written to its part as it comes. Returns what the cluster reported."""
    specs = {k: part.spec for k, part in parts.items()}
    jobs = [(k, c) for k, part in parts.items() for c in part.todo]
    total_done = sum(part.resumed_steps for part in parts.values())

    def on_done(key: str, rows: ChunkRows) -> None:
        nonlocal total_done
        parts[key].write(rows)
        total_done += rows.n_step
        if run.on_chunk is not None:
            run.on_chunk(rows.n_step, total_done)

    workers, scheduler = run.workers, run.scheduler
    if scheduler is not None:
        from windcli.sweep.scale import run_dask

        return run_dask(specs, jobs, on_done, scheduler, workers)
    if workers > 1 and len(jobs) > 1:
        from windcli.sweep.scale import run_processes

        run_processes(specs, jobs, on_done, min(workers, len(jobs)))
    else:
        from windcli.sweep.scale import run_serial

        run_serial(specs, jobs, on_done, run.on_step)
    return {}


def _run_parts(
    parts: dict[str, _ParkSweep], run: RunOptions, t_start: float
) -> tuple[dict[str, SweepRun], float, dict[str, Any]]:
    """The run of prepared parts (one park's sweep or a fleet's): progress at the start, every
    chunk on the workers, each part's table and summary. Returns (runs by part, the solve's
    wall time [s], what the cluster reported)."""
    if run.on_start is not None:
        run.on_start(
            sum(p.series.n_step for p in parts.values()),
            sum(p.resumed_steps for p in parts.values()),
        )
    t_solve = time.perf_counter()
    extra = _execute(parts, run)
    solve_wall = time.perf_counter() - t_solve
    runs = {
        k: p.finish(solve_wall, t_start, workers=run.workers, scheduler=run.scheduler, extra=extra)
        for k, p in parts.items()
    }
    return runs, solve_wall, extra


def run_sweep(
    park: Park,
    series: Series,
    weights: Weights,
    settings: SweepSettings,
    run: RunOptions | None = None,
) -> SweepRun:
    """Run the sweep of ``series`` on ``park`` (module docstring) as ``run`` says (default:
    :class:`RunOptions`'s, in memory, one process): the parts of :func:`run_fleet` for one
    park, its rows and summary written to ``run.out_dir`` itself."""
    run = RunOptions() if run is None else run
    t_start = time.perf_counter()
    part = _prepare(park, series, weights, settings, run.out_dir, run.resume, run.chunk_steps)
    runs, _, _ = _run_parts({"": part}, run, t_start)
    return runs[""]


@dataclass(frozen=True)
class FleetMember:
    """One park of a fleet: its name (its output folder), park, series and settings."""

    name: str
    park: Park
    series: Series
    weights: Weights
    settings: SweepSettings


@dataclass(frozen=True)
class FleetRun:
    """Each park's :class:`SweepRun` by name, and how the whole run went."""

    runs: dict[str, SweepRun]
    wall_time_s: float
    steps_per_s: float
    workers: int
    scheduler: str | None
    extra: dict[str, Any] = field(default_factory=dict)
    files: tuple[Path, ...] = ()

    @property
    def n_step(self) -> int:
        return sum(r.summary.n_step for r in self.runs.values())

    @property
    def n_not_optimal(self) -> int:
        return sum(r.summary.n_not_optimal for r in self.runs.values())

    @property
    def n_not_met(self) -> int:
        return sum(r.summary.n_not_met for r in self.runs.values())

    def to_dict(self) -> dict[str, Any]:
        def total(key: str) -> float | None:
            values = [r.summary.to_dict()[key] for r in self.runs.values()]
            return None if any(v is None for v in values) else float(sum(values))

        return {
            "parks": {k: r.summary.to_dict() for k, r in self.runs.items()},
            "steps": self.n_step,
            "not_optimal": self.n_not_optimal,
            "not_met": self.n_not_met,
            "energy_requested_mwh": total("energy_requested_mwh"),
            "energy_delivered_mwh": total("energy_delivered_mwh"),
            "losses_mwh": total("losses_mwh"),
            "run": {
                "wall_time_s": self.wall_time_s,
                "steps_per_s": self.steps_per_s if np.isfinite(self.steps_per_s) else None,
                "workers": self.workers,
                "scheduler": self.scheduler,
                **self.extra,
            },
        }


#: the fleet's own summary file in the output folder (beside one folder per park)
FLEET_SUMMARY = "fleet.json"


def run_fleet(members: list[FleetMember], run: RunOptions | None = None) -> FleetRun:
    """The sweeps of several parks in one run: every park's chunks share the workers (or the
    Dask cluster), and each park's rows are those of its own :func:`run_sweep` (the same
    spec, chunks and engine), written to ``out_dir/NAME`` with its own summary; the fleet's
    totals go to ``out_dir/fleet.json``."""
    run = RunOptions() if run is None else run
    names = [m.name for m in members]
    if not members or len(set(names)) != len(names):
        raise InputError("fleet", "names", names, "one or more parks, each with its own name")
    t_start = time.perf_counter()
    out_dir = run.out_dir
    parts = {
        m.name: _prepare(
            m.park,
            m.series,
            m.weights,
            m.settings,
            None if out_dir is None else Path(out_dir) / m.name,
            run.resume,
            run.chunk_steps,
            f"fleet park {m.name!r}",
        )
        for m in members
    }
    runs, solve_wall, extra = _run_parts(parts, run, t_start)
    computed = sum(p.computed for p in parts.values())
    fleet = FleetRun(
        runs,
        time.perf_counter() - t_start,
        computed / solve_wall if solve_wall > 0 and computed else float("nan"),
        run.workers,
        run.scheduler,
        extra,
    )
    if out_dir is None:
        return fleet
    from windcli.core.io import write_json_atomic

    path = write_json_atomic(Path(out_dir) / FLEET_SUMMARY, fleet.to_dict())
    files = (*(f for r in runs.values() for f in r.files), path)
    return dataclasses.replace(fleet, files=files)

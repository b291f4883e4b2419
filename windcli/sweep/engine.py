"""The sweep's engine: a series cut into contiguous chunks, each chunk solved step after step.

One chunk is the unit of work everywhere (serially, in worker processes, on a Dask cluster) and
of output (one chunk file, written whole): the same chunks give the same rows whoever runs them.
With ``warm_start``, each step after the first of a chunk starts from the step before
(``warm_start`` in its row); the first step of a chunk always starts cold, so no chunk depends on
another. By default every step starts cold, as a single dispatch does.

Each step is the dispatch ``windcli dispatch`` runs on the same inputs: the same availability
(:func:`~windcli.resource.availability.resolve_availability`, from the wind through the turbine
model or from the available power), the same problem (1)-(9), the same checks and verdict
(:func:`~windcli.dispatch.solve.judge`). A step whose solve fails, or raises, is a row with its
status and no set-points; the sweep goes on.

With variants (``SweepSettings.variant``: the deload search, start/stop, the machine capability,
a control mode, the wind direction; the options of ``windcli dispatch``) a step that needs one is
dispatched by the same serial code as ``windcli dispatch``
(:func:`~windcli.capability.variants.dispatch_variant`); the steps whose plain dispatch is already
what the variant gives (the searches run only below the deloaded range or where the request is
not met) keep the batched path. A mode or the machine capability changes every step: those
sweeps run step by step.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import pickle
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from windcli.core.status import SolverStatus
from windcli.core.types import FloatArray
from windcli.dispatch.options import DispatchOptions
from windcli.dispatch.problem import Request, Weights
from windcli.dispatch.result import DispatchResult
from windcli.dispatch.verdict import MET_TOL_MVAR, MET_TOL_MW
from windcli.network.park import Park
from windcli.resource.availability import Availability, park_fleet, resolve_availability
from windcli.sweep.allocator import tune_allocator

#: steps per chunk by default: a day of 10-minute steps. One cold start per chunk; at most this
#: many steps per worker are recomputed after an interruption
CHUNK_STEPS = 144


@dataclass(frozen=True)
class SweepSettings:
    """How every step is solved (the options of ``windcli dispatch``)."""

    solver: str = "ipm"  #: a registered solver (windcli.dispatch.solvers.REGISTRY)
    tol: float = 1e-10
    max_iter: int | None = None  #: None: the solver's own default
    time_limit_s: float | None = None
    qp_solver: str | None = None
    met_tol_mw: float = MET_TOL_MW
    met_tol_mvar: float = MET_TOL_MVAR
    #: start each step from the previous step's solution within a chunk (our IPM only: its
    #: active-set phase, else the cold solve). Off by default: measured on
    #: benchmarks/bench_sweep.py's series it took 0.26x the cold iterations on the paper park
    #: and 0.23x on 40 turbines (the phase's inner updates, docs/ipm.md round 5), but a warm
    #: chain cannot be batched and the batched cold sweep is faster; warm rows moved set-points
    #: by up to 1.6e-6 MW / 2.2e-4 MVAr and 1.2e-4 MW / 9.6e-4 MVAr from the cold rows, and
    #: after a large change it can end at another local optimum (docs/scale.md)
    warm_start: bool = False
    #: solve a chunk's steps together with the batched IPM (windcli.optimize.ipm.batched; our IPM
    #: only, cold starts, no time limit); a step the batch does not solve is solved alone
    batch: bool = True
    #: eq. (1) with no losses burnt ("least-loss") or the paper's literal eq. (1) ("paper"):
    #: windcli/dispatch/least_loss.py; every row carries its loss excess either way
    objective: str = "least-loss"
    #: the variants, control mode and wind direction of every step (None: the paper's dispatch)
    variant: DispatchOptions | None = None
    #: the park's branch ratings held at every step ("enforce", as windcli dispatch) or not
    #: ("ignore"): windcli/dispatch/variants/ratings.py
    ratings: str = "enforce"


@dataclass(frozen=True)
class SweepSpec:
    """What is the same for every chunk: the park, the weights, the settings, the kind of
    availability. Sent once to each worker; ``token`` identifies it (and the series) for
    ``resume``."""

    park: Park
    weights: Weights
    settings: SweepSettings
    kind: str  #: "wind_ms" or "available_mw"
    token: str = ""


@dataclass(frozen=True)
class Chunk:
    """Steps ``start`` .. ``stop - 1`` of the series (the inputs of each)."""

    index: int
    start: int
    p_request_mw: FloatArray
    q_request_mvar: FloatArray
    values: FloatArray  #: per step and turbine: wind [m/s] or Po [MW], as ``SweepSpec.kind``
    #: per step: the curtailment cap [MW] (nan: none; docs/dispatch-problem.md "Request kinds");
    #: ``p_request_mw`` is nan where only a limit is given
    p_limit_mw: FloatArray | None = None

    def requests(self) -> list[Request]:
        """Each step's request: a set-point, a limit or both."""
        lim = np.full(self.n_step, np.nan) if self.p_limit_mw is None else self.p_limit_mw
        return [
            Request.of(
                None if np.isnan(p) else float(p), float(q), None if np.isnan(c) else float(c)
            )
            for p, q, c in zip(self.p_request_mw, self.q_request_mvar, lim, strict=True)
        ]

    @property
    def stop(self) -> int:
        return self.start + int(self.p_request_mw.size)

    @property
    def n_step(self) -> int:
        return int(self.p_request_mw.size)


@dataclass(frozen=True)
class ChunkRows:
    """The rows of one chunk, column by column (per-turbine columns as (step, turbine))."""

    index: int
    start: int
    status: tuple[str, ...]
    message: tuple[str, ...]  #: empty where optimal
    iterations: npt.NDArray[np.int64]
    warm_start: npt.NDArray[np.bool_]
    pcc_p_mw: FloatArray
    pcc_q_mvar: FloatArray
    losses_kw: FloatArray
    objective: FloatArray  #: eq. (1) [pu^2]
    request_met: npt.NDArray[np.bool_]
    shortfall_p_mw: FloatArray
    shortfall_q_mvar: FloatArray
    p_mw: FloatArray
    q_mvar: FloatArray
    #: per step: the P eq. (1) tracked [MW] (the set-point, the limit or the lower of both)
    p_target_mw: FloatArray | None = None
    #: per step: "met", "short" or "over" for P and for Q ("" without a point)
    p_outcome: tuple[str, ...] = ()
    q_outcome: tuple[str, ...] = ()
    #: per step: losses above the least-loss Q split of the same injections [kW] (nan: none)
    loss_excess_kw: FloatArray | None = None
    #: per step: the most loaded rated branch's loading [% of its rating] and its name (nan
    #: and "" where the park rates none or the step has no point): every result's
    #: branch_loading_pct, reduced to its largest (docs/dispatch-problem.md, "Branch ratings")
    max_loading_pct: FloatArray | None = None
    max_loading_branch: tuple[str, ...] = ()
    #: wall time of the chunk's solves [s] (not a row value: rows do not depend on timing)
    solve_time_s: float = 0.0
    stats: dict[str, float] = field(default_factory=dict)

    @property
    def n_step(self) -> int:
        return len(self.status)


@functools.cache
def code_digest() -> str:
    """A digest of the code a row is computed by: the installed windcli package's sources (the
    version number is not bumped with every change, so it cannot tell a resumed sweep that the
    code changed) and the numpy and scipy versions (their kernels round)."""
    import scipy

    return source_digest(
        Path(__file__).resolve().parent.parent, f"numpy {np.__version__} scipy {scipy.__version__}"
    )


def source_digest(root: Path, salt: str = "") -> str:
    """SHA-256 of ``salt`` and every Python and C source file under ``root`` (relative path and
    bytes, in sorted order)."""
    h = hashlib.sha256(salt.encode())
    for path in sorted(p for pattern in ("*.py", "*.c") for p in root.rglob(pattern)):
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def make_token(spec: SweepSpec, series_arrays: tuple[npt.NDArray[Any], ...], chunk: int) -> str:
    """A digest of everything a row depends on (park, weights, settings, series, chunking, and
    the code: :func:`code_digest`)."""
    h = hashlib.sha256()
    h.update(pickle.dumps((spec.park, spec.weights, spec.settings, spec.kind, chunk)))
    h.update(code_digest().encode())
    for a in series_arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:32]


def cut(
    p_request_mw: FloatArray,
    q_request_mvar: FloatArray,
    values: FloatArray,
    chunk_steps: int,
    p_limit_mw: FloatArray | None = None,
) -> list[Chunk]:
    """Contiguous chunks of ``chunk_steps`` steps (the last one shorter)."""
    n = int(p_request_mw.size)
    return [
        Chunk(
            index=i,
            start=s,
            p_request_mw=p_request_mw[s : s + chunk_steps],
            q_request_mvar=q_request_mvar[s : s + chunk_steps],
            values=values[s : s + chunk_steps],
            p_limit_mw=None if p_limit_mw is None else p_limit_mw[s : s + chunk_steps],
        )
        for i, s in enumerate(range(0, n, chunk_steps))
    ]


def solver_and_options(settings: SweepSettings) -> tuple[Any, Any]:
    """The registered solver and its checked SolveOptions for ``settings`` (the options of a
    single ``windcli dispatch``); an option the solver cannot honour raises OptionRefused."""
    from windcli.dispatch.solve import prepare
    from windcli.dispatch.solvers import SolveOptions

    s = settings
    opts = SolveOptions(tol=s.tol, max_iter=s.max_iter, time_limit_s=s.time_limit_s)
    return prepare(s.solver, opts, s.qp_solver)


@dataclass(frozen=True)
class Step:
    """One solved step: the verified result, whether it was warm-started, and the solver's
    outcome (its point and multipliers: the next step's warm start)."""

    result: DispatchResult
    warm: bool
    outcome: Any = None


def _inputs_key(request: Request, availability: Availability) -> tuple[Any, ...]:
    """What a step's batched dispatch depends on: its request and the bounds (6)-(7) of
    :meth:`~windcli.dispatch.problem.PreparedPark.problem` (the batch's availability fields,
    windcli/dispatch/batch.py ``BatchDispatchProblem.from_steps``), as bytes."""
    a = availability
    bounds = (a.p_max_mw, a.p_min_mw, a.q_min_mvar, a.q_max_mvar)
    return (dataclasses.astuple(request), *(np.asarray(b, dtype=float).tobytes() for b in bounds))


class StepSolver:
    """Solves one step given the previous step: the seam between the sweep and the dispatch.

    Built once per park and settings (per worker): the solver and its options are resolved and
    checked once (the registry, windcli.dispatch.solvers), the park's Y-bus, patterns and
    power-flow model once (:class:`~windcli.dispatch.problem.PreparedPark`), and each step's
    problem is made from them. Every step is the solve, checks and verdict of
    :func:`~windcli.dispatch.solve.solve_dispatch` (the tests hold each row to a single
    dispatch); only the start differs where the step is warm-started.
    """

    def __init__(self, park: Park, weights: Weights, settings: SweepSettings) -> None:
        from windcli.dispatch.problem import PreparedPark

        self.park = park
        self.weights = weights
        self.settings = settings
        self.backend, self.options = solver_and_options(settings)
        self.prepared = PreparedPark(park)
        variant = settings.variant
        self.variant = None if variant is None or variant.plain else variant
        self.mode = None if variant is None else variant.control_mode(park)
        self.wind_direction_deg = None if variant is None else variant.wind_direction_deg
        self.wake = None if variant is None else variant.wake
        self._wakes: dict[float, Availability] = {}
        from windcli.dispatch.variants.ratings import enforced

        self.rated = enforced(park, settings.ratings)
        from windcli.dispatch.batch_least_loss import LeastLossCounts

        #: what the batched least-loss passes settled, and the batched steps solved again
        #: alone (not verified by the batch), since :meth:`take_counts`
        self.least_loss_counts = LeastLossCounts()
        self.solved_alone = 0
        self.duplicates = 0  #: steps of a batch whose dispatch inputs an earlier step had

    def availabilities(self, kind: str, values: FloatArray) -> list[Availability]:
        """Po, Pmin and the Q limits of every step of a chunk (``values``: one row per step).

        Wind goes through each turbine model once for the whole chunk (the model functions are
        elementwise, so each step's Po is what ``resolve_availability`` gives for that step
        alone, as ``windcli dispatch --wind``); available power through
        ``resolve_availability`` step by step.
        """
        park = self.park
        if kind != "wind_ms":
            return [resolve_availability(park, available_mw=list(v)) for v in values]
        if self.wind_direction_deg is not None:  # each step's free stream behind the wakes
            return [self._wake(float(v[0])) for v in values]
        fleet = park_fleet(park)
        p_max, stopped = fleet.available_power_mw(values)
        source = "wind_ms (turbine model: " + ", ".join(fleet.model_names) + ")"
        return [
            Availability.for_park(park, p_max[k], source, stopped=stopped[k], wind_ms=values[k])
            for k in range(len(values))
        ]

    def _wake(self, free_ms: float) -> Availability:
        """The availability behind the wakes of the free-stream ``free_ms`` at the sweep's wind
        direction (as ``windcli dispatch --wind U --wind-direction D``), once per speed."""
        if free_ms not in self._wakes:
            from windcli.resource.wake import wake_availability

            assert self.wind_direction_deg is not None
            wakes = wake_availability(self.park, free_ms, self.wind_direction_deg, wake=self.wake)
            self._wakes[free_ms] = resolve_availability(
                self.park, wind_ms=list(wakes.effective_wind_ms)
            )
        return self._wakes[free_ms]

    def take_counts(self) -> dict[str, float]:
        """The counts since the last call (a chunk's: ChunkRows.stats), then zeroed: the steps
        of a batch solved again alone and what the least-loss passes settled."""
        from windcli.dispatch.batch_least_loss import LeastLossCounts

        counts = {
            "solved_alone": float(self.solved_alone),
            "batch_duplicates": float(self.duplicates),
            **self.least_loss_counts.as_dict(),
        }
        self.least_loss_counts, self.solved_alone, self.duplicates = LeastLossCounts(), 0, 0
        return {k: v for k, v in counts.items() if v} if self.batches else {}

    @property
    def every_step_variant(self) -> bool:
        """A control mode or the machine capability: no step is the plain dispatch."""
        from windcli.capability.variants import changes_every_step

        return self.variant is not None and changes_every_step(self.variant, self.mode)

    def solve_variant(self, request: Request, availability: Availability) -> Step:
        """The step by ``windcli dispatch``'s own code for the variants
        (:func:`~windcli.capability.variants.dispatch_variant`), a cold start."""
        from windcli.capability.variants import dispatch_variant

        s = self.settings
        assert self.variant is not None
        v = dispatch_variant(
            self.park,
            request,
            self.weights,
            availability,
            self.variant,
            self.mode,
            solver=s.solver,
            options=self.options,
            qp_solver=s.qp_solver,
            met_tol_mw=s.met_tol_mw,
            met_tol_mvar=s.met_tol_mvar,
            objective=s.objective,
            ratings=s.ratings,
        )
        return Step(v.result, False, None)

    def _needs_variant(self, step: Step) -> bool:
        from windcli.capability.variants import needs_variant

        return self.variant is not None and needs_variant(self.variant, self.mode, step.result)

    @property
    def warm_starts(self) -> bool:
        """Whether steps after the first of a chunk start from the step before.

        Only our IPM takes a primal-dual warm start. Not with p3 = 0 (the paper's case a): the
        objective then does not see how the turbines share the request, so where the request
        can be met every split that meets it is optimal, and a warm start would end at another
        split than a single ``windcli dispatch`` (same PCC, same objective, other set-points;
        measured: 0.25 kW more losses on one step). Every step then starts cold, from the same
        point as a single dispatch.
        """
        s = self.settings
        return s.warm_start and self.backend.name == "ipm" and self.weights.p3 > 0

    @property
    def batches(self) -> bool:
        """Whether a chunk's steps are solved together (:meth:`solve_batch`): with our IPM,
        every step cold (no warm start), no time limit (a per-step limit has no meaning when
        the steps share their iterations), no iteration limit asked (a step's iteration count
        may differ from its single dispatch's, so a limit between the two would change its
        status), and p3 > 0.

        Not with p3 = 0 (the paper's case a), for the reason warm starts are not used there:
        where the request is met every split that meets it is optimal, and the batched IPM,
        which follows the serial iterates but rounds differently, can end elsewhere along that
        valley (measured: 2.7e-6 MW on 1 of 60 steps, docs/ipm.md "Batched solves"); solved one
        by one, each row is the single dispatch to rounding.
        """
        s = self.settings
        return (
            s.batch
            and self.backend.name == "ipm"
            and not self.warm_starts
            and s.time_limit_s is None
            and s.max_iter is None
            and self.weights.p3 > 0
            and not self.every_step_variant
        )

    def solve_batch(
        self, requests: list[Request], availabilities: list[Availability]
    ) -> list[Step | str]:
        """The verified dispatches of a chunk's steps, solved together.

        The batched IPM (windcli.dispatch.batch) follows the serial IPM's iterates in every
        step, and the batched checks (windcli.dispatch.batch_judge) give each step the result
        and verdict :meth:`solve` gives it. A step that the batch does not solve to a verified
        optimum (or a batch that raises) is solved again alone by :meth:`solve`, so that its row
        is what a single dispatch gives: the batch can save time, never change a result.

        Steps whose dispatch inputs are those of an earlier step of the chunk (the request and
        the bounds (6)-(7): above rated wind at one P limit every turbine has its rated Po) are
        solved once, and their rows copied: a block's result does not depend on the other
        blocks of its batch beyond round-off (docs/ipm.md, "Batched solves"; measured on the
        issue's 2000 measured ROWP steps, 504 of them repeats: eq. (1) within 1.8e-11 relative,
        set-points within 1.2e-11 MW). The variants (:meth:`_needs_variant`) run per step,
        with each step's own availability.
        """
        keys = [_inputs_key(r, a) for r, a in zip(requests, availabilities, strict=True)]
        first: dict[Any, int] = {}  # a key's place among the distinct steps
        uniq: list[int] = []  # the step that is solved for each distinct key
        of: list[int] = []  # each step's place among the distinct ones
        for k, key in enumerate(keys):
            if key not in first:
                first[key] = len(uniq)
                uniq.append(k)
            of.append(first[key])
        self.duplicates += len(keys) - len(uniq)
        outcomes_u, results_u = self._batch_results(
            [requests[k] for k in uniq], [availabilities[k] for k in uniq]
        )
        outcomes = [outcomes_u[u] for u in of]
        results = [results_u[u] for u in of]
        steps: list[Step | str] = []
        for k in range(len(requests)):
            result = results[k]
            alone = outcomes[k] is not None and outcomes[k].extra.get("solved_alone", False)
            try:
                if alone and result is not None and not result.success:
                    # the batch handed the step to the serial IPM (the restoration phase is not
                    # batched) and that plain solve failed: finished as solve() finishes it, so
                    # that the rescue (_as_dispatch_where_failed) runs; without it the row
                    # was a failure where windcli dispatch is optimal (docs/scale.md)
                    steps.append(self._after_alone(requests[k], availabilities[k], outcomes[k]))
                    continue
                if result is not None and (result.success or alone) and not self._over(result):
                    step = Step(result, False, outcomes[k])
                    if self._needs_variant(step):  # below the deloaded range, or not met
                        step = self.solve_variant(requests[k], availabilities[k])
                    steps.append(step)
                    continue
                self.solved_alone += 1
                steps.append(self.solve(requests[k], availabilities[k], None))
            except Exception as exc:  # a step that raises is a row with its status
                steps.append(f"{type(exc).__name__}: {exc}")
        return steps

    def _batch_results(
        self, requests: list[Request], availabilities: list[Availability]
    ) -> tuple[list[Any], list[DispatchResult | None]]:
        """The batched dispatches of the steps with their judged results and least-loss
        answers (None where the batch raised: every step is then solved alone)."""
        from windcli.dispatch.batch import solve_dispatch_batch_starts
        from windcli.dispatch.batch_judge import judge_batch

        s = self.settings
        n = len(requests)
        t0 = time.perf_counter()
        problems = [
            self.prepared.problem(
                r, self.weights, a.p_max_mw, a.p_min_mw, a.q_min_mvar, a.q_max_mvar
            )
            for r, a in zip(requests, availabilities, strict=True)
        ]
        build = (time.perf_counter() - t0) / max(n, 1)
        outcomes: list[Any]
        results: list[DispatchResult | None]
        try:
            outcomes, starts = solve_dispatch_batch_starts(
                self.prepared, self.weights, requests, availabilities, self.options
            )
            results = list(
                judge_batch(
                    problems,
                    outcomes,
                    self.backend.name,
                    build,
                    self.options.tol,
                    s.met_tol_mw,
                    s.met_tol_mvar,
                    initial_points=starts,
                )
            )
            results = self._least_loss_batch(problems, requests, availabilities, results, outcomes)
        except Exception:  # the batch is a shortcut: every step is then solved alone
            outcomes, results = [None] * n, [None] * n
        return outcomes, results

    def solve(self, request: Request, availability: Availability, previous: Step | None) -> Step:
        """The verified dispatch of one step, warm-started from ``previous`` where it can be.

        A warm start that does not converge is restarted cold by the IPM itself (and where that
        cold solve fails, solved again as ``windcli dispatch`` solves it,
        :meth:`_as_dispatch_where_failed`); one that
        converges to a point the independent checks contradict is solved again cold here: a
        warm start can cost time, never a wrong result. It can, however, end at another local
        optimum than the cold solve after a large change between steps (the checks accept a
        KKT point; docs/scale.md, tests/sweep/test_sweep.py).
        """
        if self.every_step_variant:
            return self.solve_variant(request, availability)
        step = self._solve_plain(request, availability, previous)
        if self._needs_variant(step):  # below the deloaded range, or not met: the searches
            return self.solve_variant(request, availability)
        return step

    def _solve_plain(
        self, request: Request, availability: Availability, previous: Step | None
    ) -> Step:
        """The paper's dispatch of one step (:meth:`solve` without the variants)."""
        problem, build = self._problem(request, availability)
        prev = None if previous is None or not previous.result.success else previous.outcome
        if self.warm_starts and prev is not None and prev.lam_eq is not None:
            outcome, used = self._warm_ipm(problem, prev)
            result = self._judge(problem, outcome, build)
            if result.success:
                return Step(result, used, outcome)
            if not used:  # restarted cold, and that cold solve failed: the rescue, as below
                return self._finish(problem, outcome, build)
            # the checks contradict the warm point: solved again cold below, and the row's
            # iterations are everything the step cost (docs/scale.md), the warm attempt's too
            spent = outcome.iterations
        else:
            spent = 0
        return self._finish(problem, self.backend.solve(problem, self.options), build, spent)

    def _problem(self, request: Request, availability: Availability) -> tuple[Any, float]:
        """The step's dispatch problem and the time its build took [s]."""
        a = availability
        t0 = time.perf_counter()
        problem = self.prepared.problem(
            request, self.weights, a.p_max_mw, a.p_min_mw, a.q_min_mvar, a.q_max_mvar
        )
        return problem, time.perf_counter() - t0

    def _finish(self, problem: Any, plain: Any, build_s: float, spent: int = 0) -> Step:
        """The step from its plain cold solve's outcome ``plain``: solved again as ``windcli
        dispatch`` solves it where ``plain`` failed (:meth:`_as_dispatch_where_failed`), judged,
        and its ratings held where it is over one; ``spent``: the iterations of a discarded
        warm attempt, counted in the row's."""
        outcome = self._as_dispatch_where_failed(problem, plain)
        if spent:
            outcome = replace(outcome, iterations=outcome.iterations + spent)
        step = Step(self._judge(problem, outcome, build_s), False, outcome)
        return self._held(problem, build_s) if self._over(step.result) else step

    def _after_alone(self, request: Request, availability: Availability, plain: Any) -> Step:
        """A batched step that the batch handed to the serial IPM, whose outcome ``plain`` (the
        plain cold solve :meth:`_solve_plain` would run: the same call, ``self.options``)
        failed, finished as :meth:`solve` finishes it, without solving it a second time."""
        problem, build = self._problem(request, availability)
        step = self._finish(problem, plain, build)
        if self._needs_variant(step):  # below the deloaded range, or not met: the searches
            return self.solve_variant(request, availability)
        return step

    def _as_dispatch_where_failed(self, problem: Any, outcome: Any) -> Any:
        """``outcome``, or where our IPM's cold solve of the step failed (the iteration limit, a
        numerical failure) on a park where ``windcli dispatch`` solves otherwise, the step
        solved as it solves it: with ``starts="auto"``, so the nonconvex rule and, after a
        failure, the other starts (windcli/dispatch/solvers/ipm.py: on parks of
        AUTO_MIN_TURBINES or more; below, both solves are one). A sweep calls the solver without
        ``starts`` (its rows are the batch's, which has neither), so a step that fails there
        would be a failed row where the single dispatch is optimal: measured, the 4 of the
        ROWP year's 52,559 steps at the iteration limit (666 MW cap, 133.2 MVAr, 10.597-10.604
        m/s) are optimal in ``windcli dispatch`` in 42-55 iterations. The row's iterations are
        both solves'."""
        from windcli.dispatch.solvers.ipm import AUTO_MIN_TURBINES, RETRY, with_dispatch_starts

        if (
            self.backend.name != "ipm"
            or outcome.status not in RETRY
            or self.park.n_turbine < AUTO_MIN_TURBINES
            or "starts" in self.options.extras
        ):
            return outcome
        again = self.backend.solve(problem, with_dispatch_starts(self.options))
        return replace(again, iterations=again.iterations + outcome.iterations)

    def _over(self, result: DispatchResult) -> bool:
        """Whether ``result`` is over a rating the sweep holds (then solved with the rows)."""
        if not self.rated:
            return False
        from windcli.dispatch.variants.ratings import overloaded

        return bool(overloaded(self.park, result).size)

    def _held(self, problem: Any, build_s: float) -> Step:
        """The step with its ratings held as :func:`~windcli.dispatch.solve.solve_dispatch`
        holds them (:func:`~windcli.dispatch.variants.ratings.hold_ratings`: the problem
        without rows first, then with those of every branch an answer overloads), cold: the row
        is the single dispatch's. Only steps whose answer without rows is over a rating get
        here; the others (every step of a park whose ratings do not bind) keep the batch, whose
        answer is then also the answer with the rows (an optimum of the larger set that lies
        in the smaller one)."""
        from windcli.dispatch.variants.ratings import hold_ratings, with_ratings

        def solve(held: Any) -> DispatchResult:
            rated = with_ratings(problem, held)
            return self._judge(rated, self.backend.solve(rated, self.options), build_s)

        return Step(hold_ratings(self.park, solve), False, None)

    def _judge(self, problem: Any, outcome: Any, build_s: float) -> DispatchResult:
        """The verified result of ``outcome`` (solve -> verify -> judge, dispatch.solve), with
        its loss excess (and no losses burnt under the least-loss objective), as
        :func:`~windcli.dispatch.solve.solve_dispatch` gives it."""
        from windcli.dispatch import solve as sv

        s, tol = self.settings, self.options.tol
        result = sv.result_from_outcome(problem, outcome, self.backend.name, build_s, tol)
        result = sv.judge(problem, result, tol, s.met_tol_mw, s.met_tol_mvar)
        return sv.with_least_loss(
            problem, result, self.options, s.objective, s.met_tol_mw, s.met_tol_mvar
        )

    def _least_loss_batch(
        self,
        problems: list[Any],
        requests: list[Request],
        avails: list[Availability],
        results: list[DispatchResult | None],
        outcomes: list[Any] | None = None,
    ) -> list[DispatchResult | None]:
        """Each optimal step's loss excess, and the least-loss answer of each step that burns
        losses, as :func:`~windcli.dispatch.solve.with_least_loss` gives them, in batched
        passes (windcli/dispatch/batch_least_loss.py); a step a pass does not settle goes
        through the serial ``with_least_loss``: the rows are a single dispatch's."""
        from windcli.dispatch.batch_least_loss import with_least_loss_batch

        s = self.settings
        return with_least_loss_batch(
            self.prepared,
            problems,
            results,
            requests,
            avails,
            self.options,
            s.objective,
            s.met_tol_mw,
            s.met_tol_mvar,
            counts=self.least_loss_counts,
            outcomes=outcomes,
        )

    def _warm_ipm(self, problem: Any, prev: Any) -> tuple[Any, bool]:
        """Our IPM from the previous step's primal-dual point
        (windcli.optimize.ipm.serial.WarmStart),
        reported as the registry's IPM reports a solve (``iterations``: all the step cost, the
        discarded warm attempts' included); and whether the warm start was used (its
        active-set phase accepted or its interior point warm start converged; not restarted
        cold by the IPM)."""
        from windcli.dispatch.solvers import SolverOutcome
        from windcli.dispatch.solvers.ipm import IPMSolver
        from windcli.optimize.ipm.active_set import solve_active_set
        from windcli.optimize.ipm.interface import WarmStart
        from windcli.optimize.ipm.serial import solve_ipm

        assert isinstance(self.backend, IPMSolver)
        warm = WarmStart(x=prev.x, lam_eq=prev.lam_eq, z_lower=prev.z_lower, z_upper=prev.z_upper)
        # where the warm start's active-set phase is not accepted, the cold solve at once: on
        # the series of benchmarks/bench_sweep.py the interior point warm start took more
        # iterations than a cold start at those steps (docs/ipm.md, "Warm start: the
        # active-set phase"), and the row is then the cold solve's
        options = replace(
            self.backend.ipm_options(self.options, problem.n + problem.m_eq),
            warm_active_set_fallback="cold",
        )
        if options.warm_active_set and problem.m_ineq == 0:
            # the phase as solve_ipm runs it (an accepted point is its result, bit for bit);
            # where it is not accepted, the single dispatch's cold solve, which takes the fixed
            # variables (a stopped turbine's P = Q = 0) out: solve_ipm's own cold fallback
            # solves the whole problem, and a stopped turbine's row then moved from the single
            # dispatch by up to 3.3e-7 MW (tests/sweep/test_sweep.py)
            t_phase = time.perf_counter()
            phase = solve_active_set(problem, options, None, warm)
            if phase.result is None:
                spent_s = time.perf_counter() - t_phase
                cold = self.backend.solve(problem, self.options)
                return replace(
                    cold,
                    iterations=cold.iterations + phase.iterations,
                    # the abandoned phase's time too, as its Newton steps are in iterations
                    solve_time_s=cold.solve_time_s + spent_s,
                    extra={
                        "warm_start": "restarted",
                        "warm_iterations_discarded": phase.iterations,
                    },
                ), False
            res = phase.result
            if options.polish:  # as solve_ipm polishes every optimum it returns
                from windcli.optimize.ipm.polish import polish_result

                res = polish_result(problem, res, options)
        else:
            res = solve_ipm(problem, options, warm_start=warm)
        outcome = SolverOutcome(
            status=res.status,
            message=res.message,
            x=res.x,
            objective=res.objective,
            # every iteration the step cost: those of an abandoned active-set phase or warm
            # attempt included (their count is res.warm_iterations_discarded)
            iterations=res.iterations + res.warm_iterations_discarded,
            solve_time_s=res.solve_time_s,
            name="ipm",
            lam_eq=res.lam_eq,
            z_lower=res.z_lower,
            z_upper=res.z_upper,
            residuals=res.residuals,
            history=res.history,
            extra={
                "warm_start": res.warm_start,
                "warm_iterations_discarded": res.warm_iterations_discarded,
            },
        )
        # "active_set" (the warm start's active-set phase was accepted) or "used" (its interior
        # point warm start converged); "restarted" is the cold solve's point
        return outcome, res.warm_start in ("active_set", "used")


_SOLVERS: dict[str, StepSolver] = {}


def step_solver(spec: SweepSpec) -> StepSolver:
    """The worker's StepSolver for ``spec`` (built once per worker process and spec)."""
    solver = _SOLVERS.get(spec.token) if spec.token else None
    if solver is None:
        solver = StepSolver(spec.park, spec.weights, spec.settings)
        if spec.token:
            _SOLVERS.clear()
            _SOLVERS[spec.token] = solver
    return solver


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS and OpenMP limited to one thread while a chunk runs.

    The problems are small (dense BLAS work only in the shared KKT check's least squares), and
    parallelism comes from the chunks: one process per core. Measured on the 2-core machine of
    docs/scale.md with other work running, OpenBLAS's own threads made that least-squares call
    30x slower (2.0 s instead of 0.07 s on the 40-turbine park). One thread in every process
    also makes the floating-point result the same whoever runs the chunk (serial, processes,
    Dask). Without threadpoolctl the limit is skipped.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        yield
        return
    with threadpool_limits(limits=1):
        yield


def run_chunk(
    spec: SweepSpec, chunk: Chunk, on_step: Callable[[int], None] | None = None
) -> ChunkRows:
    """Solve the steps of ``chunk`` in order (warm start within it), one BLAS thread.
    ``on_step(k)`` is called after each step (progress). The process's allocator thresholds
    are raised once first (windcli/sweep/allocator.py)."""
    tune_allocator()
    with one_blas_thread():
        return _run_chunk(spec, chunk, on_step)


def _run_chunk(spec: SweepSpec, chunk: Chunk, on_step: Callable[[int], None] | None) -> ChunkRows:
    solver = step_solver(spec)
    t0 = time.perf_counter()
    avails = solver.availabilities(spec.kind, chunk.values)
    requests = chunk.requests()
    if solver.batches:
        steps = solver.solve_batch(requests, avails)
        if on_step is not None:
            for k in range(chunk.n_step):
                on_step(chunk.start + k)
    else:
        steps = []
        previous: Step | None = None
        for k, (request, avail) in enumerate(zip(requests, avails, strict=True)):
            try:
                step: Step | str = solver.solve(request, avail, previous)
            except Exception as exc:  # a step that raises is a row with its status, not a crash
                step = f"{type(exc).__name__}: {exc}"
            steps.append(step)
            # the next step starts from this one, or cold after a failure
            previous = step if isinstance(step, Step) and step.result.success else None
            if on_step is not None:
                on_step(chunk.start + k)
    steps = _with_switched_banks(solver, requests, avails, steps)
    rows = _rows(spec, chunk, steps, time.perf_counter() - t0)
    return replace(rows, stats=solver.take_counts())


def _with_switched_banks(
    solver: StepSolver,
    requests: list[Request],
    avails: list[Availability],
    steps: list[Step | str],
) -> list[Step | str]:
    """The steps a park's switched ``[[shunt]]`` banks could bring closer, dispatched again with
    the banks switched as ``windcli dispatch`` switches them (windcli/dispatch/shunts.py,
    :func:`~windcli.dispatch.shunts.switch_banks`; a cold serial dispatch per round); steps
    that are met, failed, of a variant (deload search, start/stop, modes) or of a park without
    switched banks are as solved."""
    park = solver.park
    if park.shunt_switched is None or not park.shunt_switched.any() or solver.variant is not None:
        return steps
    from windcli.dispatch.shunts import switch_banks
    from windcli.dispatch.solve import solve_dispatch

    s = solver.settings
    out: list[Step | str] = []
    for step, request, avail in zip(steps, requests, avails, strict=True):
        if isinstance(step, Step) and step.result.success and not step.result.request_met:

            def solve(p: Park, request: Request = request, avail: Availability = avail) -> Any:
                return solve_dispatch(
                    p,
                    request,
                    solver.weights,
                    avail,
                    solver=s.solver,
                    options=solver.options,
                    qp_solver=s.qp_solver,
                    met_tol_mw=s.met_tol_mw,
                    met_tol_mvar=s.met_tol_mvar,
                    objective=s.objective,
                )

            _, result, rounds = switch_banks(park, solve, lambda r: r, first=step.result)
            if rounds:
                extra = {**result.extra, "switched_shunts": rounds}
                step = Step(replace(result, extra=extra), False, None)
        out.append(step)
    return out


def _rows(spec: SweepSpec, chunk: Chunk, steps: list[Step | str], elapsed_s: float) -> ChunkRows:
    """The chunk's rows from its steps (a Step, or the message of a step that raised)."""
    n, nt = chunk.n_step, spec.park.n_turbine
    nan = np.nan
    status: list[str] = []
    message: list[str] = []
    iterations = np.zeros(n, dtype=np.int64)
    warm = np.zeros(n, dtype=bool)
    met = np.zeros(n, dtype=bool)
    names = ("pp", "pq", "loss", "obj", "sp", "sq", "target", "ex", "load")
    cols = {k: np.full(n, nan) for k in names}
    most_loaded = [""] * n
    p_out = [""] * n
    q_out = [""] * n
    p_mw = np.full((n, nt), nan)
    q_mvar = np.full((n, nt), nan)
    for k, step in enumerate(steps):
        if isinstance(step, str):
            status.append(SolverStatus.NUMERICAL_FAILURE.value)
            message.append(step)
            continue
        result, warm[k] = step.result, step.warm
        status.append(result.status.value)
        iterations[k] = result.iterations
        met[k] = result.request_met
        if result.success:
            message.append("")
            cols["pp"][k] = result.pcc_p_mw
            cols["pq"][k] = result.pcc_q_mvar
            cols["loss"][k] = result.losses_kw
            cols["obj"][k] = result.objective
            cols["sp"][k] = result.shortfall_p_mw
            cols["sq"][k] = result.shortfall_q_mvar
            cols["target"][k] = result.request.p_mw
            excess = result.extra.get("loss_excess", {}).get("loss_excess_kw")
            cols["ex"][k] = nan if excess is None else excess
            v = result.verdict
            if v is not None and v.p is not None and v.q is not None:
                p_out[k], q_out[k] = v.p.outcome, v.q.outcome
            p_mw[k] = result.p_mw
            q_mvar[k] = result.q_mvar
            cols["load"][k], most_loaded[k] = _most_loaded(spec.park, result.branch_loading_pct)
        else:
            message.append(result.message)
    return ChunkRows(
        index=chunk.index,
        start=chunk.start,
        status=tuple(status),
        message=tuple(message),
        iterations=iterations,
        warm_start=warm,
        pcc_p_mw=cols["pp"],
        pcc_q_mvar=cols["pq"],
        losses_kw=cols["loss"],
        objective=cols["obj"],
        request_met=met,
        shortfall_p_mw=cols["sp"],
        shortfall_q_mvar=cols["sq"],
        p_mw=p_mw,
        q_mvar=q_mvar,
        p_target_mw=cols["target"],
        p_outcome=tuple(p_out),
        q_outcome=tuple(q_out),
        loss_excess_kw=cols["ex"],
        max_loading_pct=cols["load"],
        max_loading_branch=tuple(most_loaded),
        solve_time_s=elapsed_s,
    )


def _most_loaded(park: Any, loading_pct: FloatArray | None) -> tuple[float, str]:
    """The largest loading of the rated branches [%] and the branch's name; (nan, "") where
    none is rated."""
    if loading_pct is None:
        return np.nan, ""
    pct = np.asarray(loading_pct, dtype=float)
    rated = np.isfinite(pct)
    if not rated.any():
        return np.nan, ""
    k = int(np.argmax(np.where(rated, pct, -np.inf)))
    return float(pct[k]), str(park.branch_names[k])

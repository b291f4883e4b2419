"""``ipm``: our primal-dual predictor-corrector interior point method (the paper's method).

The algorithm is :func:`windcli.optimize.ipm.serial.solve_ipm` (docs/ipm.md); this module only maps
the
solver-neutral options onto :class:`~windcli.optimize.ipm.serial.IPMOptions` and the result onto a
:class:`~windcli.dispatch.solvers.base.SolverOutcome`.

Options: ``tol`` is the IPM's own stopping tolerance (relative, scaled: the measure of the shared
checker), ``max_iter`` its iteration limit, ``warm_start`` its starting point (with multipliers:
the IPM's primal-dual warm start: its active-set phase, then the interior point warm start
with its safeguards, and the automatic cold restart, docs/ipm.md;
without: ``x`` pushed into the bounds' interior like the flat start). Fixed variables are taken
out of the problem first (windcli/optimize/fixed.py). It has no
wall-time limit, so ``time_limit_s`` is refused. Its own option ``ipm_options`` takes a whole
:class:`~windcli.optimize.ipm.serial.IPMOptions` (tuning), whose ``tol`` and ``max_iter`` the
neutral
options then override when they are set. Its own option ``starts`` (a whole number >= 1, default
1, or "auto": :data:`AUTO_STARTS` where local optima were measured, or "thorough": auto's and
one more run from a whole-string exchange below sum Pmin) sets how many starts it
tries and keeps the best optimum of (docs/ipm.md "More than one start"). A single dispatch
(:func:`windcli.dispatch.solve.solve_dispatch`, ``windcli dispatch``) asks for "auto" unless
told otherwise (:func:`with_dispatch_starts`); the sweeps and charts, which call the solver
directly, keep one start, so that a batched sweep's step stays the serial solver's.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from windcli.core.errors import InputError
from windcli.core.status import SolverStatus
from windcli.dispatch.solvers.base import SolveOptions, SolverBase, SolverOutcome, outcome_of

if TYPE_CHECKING:  # pragma: no cover
    from windcli.dispatch.variants.variant import DispatchLike
    from windcli.optimize.ipm.interface import IPMOptions


#: dispatch problems of more rows (n + m) than this get their optimum polished
#: (windcli/optimize/ipm/polish.py, docs/ipm.md "Polishing the optimum"). Below, the stop at tol
#: already pins the point down: batched and single paper-park rows agree to 2.5e-10 MW over
#: bench_sweep.py's 300 steps and to 2.8e-7 MW over 400 random steps unpolished
#: (tests/sweep/test_sweep_batch_qa.py), and the polish would cost a paper-park solve 11-16 %
#: (its two evaluations are about one iteration's), enough to make it slower than IPOPT's.
#: Above (the 40-turbine park: 450 rows), unpolished rows were 1.6e-4 MVAr apart. The size
#: of the whole problem, so that the batch (which keeps stopped turbines in) and the single
#: dispatch (which takes them out) decide alike.
POLISH_FROM_ROWS = 100


class IPMSolver(SolverBase):
    name = "ipm"
    description = "our primal-dual predictor-corrector interior point method (the paper's)"
    honours = frozenset({"tol", "max_iter", "warm_start"})
    extras = MappingProxyType(
        {
            "ipm_options": "an IPMOptions (tuning of the method)",
            "starts": "how many starts (cold, the request's share, the relaxation's point, "
            'random Q; default 1); "auto": more than one only where local optima were measured; '
            '"thorough": auto\'s and a whole-string exchange below sum Pmin',
        }
    )
    module = "windcli/optimize/ipm/serial.py"
    default_max_iter = 150

    def check_extras(self, options: SolveOptions) -> None:
        from windcli.optimize.ipm.interface import IPMOptions

        given = options.extra("ipm_options")
        if given is not None and not isinstance(given, IPMOptions):
            raise InputError(f"solver {self.name}", "ipm_options", given, "an IPMOptions")
        starts = options.extra("starts")
        if starts is not None and starts not in AUTO_NAMES and not _whole(starts):
            raise InputError(
                f"solver {self.name}",
                "starts",
                starts,
                'a whole number >= 1, "auto" or "thorough"',
            )

    def ipm_options(self, options: SolveOptions, size: int | None = None) -> IPMOptions:
        """The IPMOptions for these neutral options (and the ``ipm_options`` extra), for a
        dispatch problem of ``size`` = n + m rows (the whole problem, before its fixed
        variables are taken out): without the extra, the optimum is polished only above
        POLISH_FROM_ROWS rows (None: as IPMOptions says)."""
        from windcli.optimize.ipm.interface import IPMOptions

        base: IPMOptions = options.extra("ipm_options") or IPMOptions()
        changes: dict[str, Any] = {"tol": options.tol}
        if size is not None and options.extra("ipm_options") is None:
            changes["polish"] = size > POLISH_FROM_ROWS
        if options.max_iter is not None or options.extra("ipm_options") is None:
            changes["max_iter"] = self.max_iter(options)
        return dataclasses.replace(base, **changes)

    def solve(self, problem: DispatchLike, options: SolveOptions) -> SolverOutcome:
        import numpy as np

        from windcli.optimize.fixed import solve_without_fixed
        from windcli.optimize.ipm.interface import WarmStart
        from windcli.optimize.ipm.serial import solve_ipm

        ws = options.warm_start
        warm = None
        if ws is not None and ws.has_duals:
            n = problem.n
            warm = WarmStart(
                x=np.asarray(ws.x, dtype=float),
                lam_eq=np.asarray(ws.lam_eq, dtype=float),
                z_lower=np.zeros(n) if ws.z_lower is None else np.asarray(ws.z_lower, dtype=float),
                z_upper=np.zeros(n) if ws.z_upper is None else np.asarray(ws.z_upper, dtype=float),
            )
        # fixed variables (a stopped turbine's P = Q = 0) are taken out, as IPOPT's
        # make_parameter does: inside round-off bounds they make the Newton systems ill-posed
        size = problem.n + problem.m_eq
        ipm_opts = self.ipm_options(options, size)
        if nonconvex_rule(problem, options):
            ipm_opts = dataclasses.replace(ipm_opts, nonconvex_monotone=True)
        res = solve_without_fixed(
            solve_ipm,
            problem,
            ipm_opts,
            x0=None if (ws is None or warm is not None) else ws.x,
            warm_start=warm,
        )
        kind = "primal-dual" if warm is not None else ("primal" if ws is not None else "")
        # (the IPM's "active_set" and "used" are both a primal-dual warm start here)
        if kind and getattr(res, "warm_start", "") == "restarted":
            kind = "restarted"
        extra: dict[str, Any] = {"warm_start": kind} if kind else {}
        starts = options.extra("starts")
        n_starts = 1 if ws is not None else starts_for(problem, starts)
        if n_starts == 1 and ws is None and starts in AUTO_NAMES and res.status in RETRY:
            # a failed first answer on a large park: try the other starts too
            n_starts = AUTO_STARTS if problem.park.n_turbine >= AUTO_MIN_TURBINES else 1
        if n_starts > 1 or (ws is None and starts is not None and auto_search(problem)):
            # more starts, or one and the swap search from its optimum (below sum Pmin)
            from windcli.dispatch.solvers.multistart import best_of_starts

            res, extra["starts"] = best_of_starts(
                problem,
                res,
                n_starts,
                lambda x0: solve_without_fixed(solve_ipm, problem, ipm_opts, x0=x0),
                strings=starts == "thorough",
            )
        return outcome_of(res, self.name, history=res.history, extra=extra)


#: the start counts by name: "auto" (:data:`AUTO_STARTS` where local optima were measured) and
#: "thorough" (auto's, and below sum Pmin one more run from the best whole-string exchange of
#: the best optimum: multistart.string_exchange; docs/ipm.md "The relaxation's start, rounded")
AUTO_NAMES = ("auto", "thorough")


def _whole(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


#: ``starts="auto"``: AUTO_STARTS starts where the request's P lies below sum Pmin on a park of
#: at least AUTO_MIN_TURBINES turbines, else 1 (and AUTO_STARTS after a failed first one,
#: RETRY); with any ``starts`` given, the swap search from every start's optimum there
#: (:func:`auto_search`). Why: on the 74-turbine ROWP (data/rowp_regular.toml) the starts
#: ended at different optima (spread 3.8e-4 to 2.3e-2 relative) only on the requests below
#: sum Pmin: eq. (1)'s P term then burns losses by circulating Q between turbines at +Qmax and
#: -Qmax, one local optimum per choice of signs; elsewhere (above sum Po too) the starts ended
#: within 1.3e-8 relative of each other. Measured by ``python benchmarks/bench_nonconvex.py``
#: on its 16 requests (docs/ipm.md "Far below Pmin": the starts' cost against their reach):
#: three starts and the search ended above IPOPT's objective by more than 1e-6 on none of
#: either ROWP park; one start and the search (``starts=1``) on 0 of the regular park's and 2
#: of the irregular one's (1.6e-3 and 1.2e-5), at about a seventh of the time. The paper park
#: (5 turbines) and small parks: one start, no search (their recorded histories unchanged).
#: The third start is the relaxation's only where the cold and share starts ended at one
#: optimum, else the first random one (multistart.py, docs/ipm.md "The cost of auto"): the
#: relaxation's SOCP was a third of auto's time, and over 116 requests below sum Pmin (both
#: parks, seeds 0-5) the rule left 3 above IPOPT's by more than 1e-6 against 5 with it always.
#: Where the relaxation is solved its start is two runs, its point and its rounding to one Q
#: sign per string (multistart.py): on the same 116, 7 lower by more than 1e-6 (up to 6.9e-3
#: relative), none higher, still 3 above IPOPT's, 8-11 % more IPM runs.
AUTO_STARTS = 3
AUTO_MIN_TURBINES = 20
#: ``starts="auto"`` also tries AUTO_STARTS starts on a park of AUTO_MIN_TURBINES or more
#: where the first one ended with one of these: on the ROWP a cold start inside the reach ran
#: to the 150-iteration limit where the request's share ended optimal
#: (tests/dispatch/test_multistart.py, slow). Not on small parks: there the single dispatch
#: stays a sweep's step exactly (tests/sweep/test_sweep_batch_qa.py, the --max-iter case)
RETRY = frozenset({SolverStatus.ITERATION_LIMIT, SolverStatus.NUMERICAL_FAILURE})


def nonconvex_rule(problem: DispatchLike, options: SolveOptions) -> bool:
    """Whether the IPM runs with its nonconvex rule (``IPMOptions.nonconvex_monotone``: the
    monotone mode from the first inertia correction, docs/ipm.md "Far below Pmin"): for the
    single dispatch (a ``starts`` option given, as :func:`with_dispatch_starts` gives it) on a
    park of at least AUTO_MIN_TURBINES turbines, unless the caller passed its own
    ``ipm_options``. Why not everywhere yet: the batched IPM does not have the rule, and a
    sweep's step (and the small parks' single dispatch, tests/sweep/test_sweep_batch_qa.py)
    must stay the serial solve of the same step; the sweeps and charts call the solver without
    ``starts``. Measured on the ROWP's 16 requests of ``bench_dispatch.py --park``: 485
    iterations against 815 (IPOPT 496), the nine below sum Pmin 395 against 721 (IPOPT 382)
    (benchmarks/bench_nonconvex.py)."""
    if options.extra("starts") is None or options.extra("ipm_options") is not None:
        return False
    park = getattr(problem, "park", None)
    return park is not None and park.n_turbine >= AUTO_MIN_TURBINES


def with_dispatch_starts(options: SolveOptions) -> SolveOptions:
    """``options`` with ``starts="auto"`` where neither a start count nor a warm start is
    given (the single dispatch's default)."""
    if options.warm_start is not None or "starts" in options.extras:
        return options
    return options.with_extras(**{**options.extras, "starts": "auto"})


def auto_search(problem: DispatchLike) -> bool:
    """Whether the starts are a search for the best of the sign choices (several with "auto",
    the swap search from each one's optimum with any ``starts``): a park of at least
    AUTO_MIN_TURBINES turbines and a request below sum Pmin."""
    from windcli.dispatch.solvers.multistart import below_sum_pmin

    if not hasattr(problem, "state_from_injections") or not below_sum_pmin(problem):
        return False
    return problem.park.n_turbine >= AUTO_MIN_TURBINES


def starts_for(problem: DispatchLike, starts: Any) -> int:
    """How many starts the IPM tries on ``problem`` for the option ``starts`` (1 for a problem
    that cannot place a start from turbine injections)."""
    if not hasattr(problem, "state_from_injections"):
        return 1
    if _whole(starts):
        return int(starts)
    return AUTO_STARTS if starts in AUTO_NAMES and auto_search(problem) else 1


SOLVER = IPMSolver()

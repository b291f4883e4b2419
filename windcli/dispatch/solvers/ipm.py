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
options then override when they are set.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from windcli.core.errors import InputError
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
    extras = MappingProxyType({"ipm_options": "an IPMOptions (tuning of the method)"})
    module = "windcli/optimize/ipm/serial.py"
    default_max_iter = 150

    def check_extras(self, options: SolveOptions) -> None:
        from windcli.optimize.ipm.interface import IPMOptions

        given = options.extra("ipm_options")
        if given is not None and not isinstance(given, IPMOptions):
            raise InputError(f"solver {self.name}", "ipm_options", given, "an IPMOptions")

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
        res = solve_without_fixed(
            solve_ipm,
            problem,
            self.ipm_options(options, problem.n + problem.m_eq),
            x0=None if (ws is None or warm is not None) else ws.x,
            warm_start=warm,
        )
        kind = "primal-dual" if warm is not None else ("primal" if ws is not None else "")
        # (the IPM's "active_set" and "used" are both a primal-dual warm start here)
        if kind and getattr(res, "warm_start", "") == "restarted":
            kind = "restarted"
        extra = {"warm_start": kind} if kind else {}
        return outcome_of(res, self.name, history=res.history, extra=extra)


SOLVER = IPMSolver()

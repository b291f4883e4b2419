"""``socp``: the branch-flow second-order cone relaxation (windcli/dispatch/relaxation.py).

Its optimum is a lower bound on the global optimum of (1)-(9) on a radial park. Where the
relaxation is exact (cone constraints tight) the AC power flow at its injections is the dispatch;
where it is not, our IPM is started from its injections and the AC point it finds is returned,
saying so (reported as ``socp+ipm``).

Options: ``tol`` is Clarabel's gap and feasibility tolerance and the recovering IPM's; ``max_iter``
bounds Clarabel's iterations (per pass) and the recovering IPM's. Clarabel is not warm-started
and the relaxation has no wall-time limit here: ``warm_start`` and ``time_limit_s`` are refused.
A meshed park, or a branch with an off-nominal ratio or a phase shift, is outside the relaxation
(:meth:`SOCPSolver.applies_to`): bad input, not a failed solve.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from windcli.core.status import SolverStatus
from windcli.dispatch.solvers.base import (
    SolveOptions,
    SolverBase,
    SolverOutcome,
    no_point,
    outcome_of,
    paper_problem,
)
from windcli.dispatch.solvers.ipm import SOLVER as IPM

if TYPE_CHECKING:  # pragma: no cover
    from windcli.dispatch.variants.variant import DispatchLike


class SOCPSolver(SolverBase):
    name = "socp"
    description = (
        "branch-flow (DistFlow) second-order cone relaxation, Clarabel: a lower bound; "
        "where inexact, the AC point is recovered by ipm from it"
    )
    honours = frozenset({"tol", "max_iter"})
    module = "windcli/dispatch/relaxation.py"
    default_max_iter = 500

    def applies_to(self, problem: DispatchLike) -> str | None:
        import numpy as np

        from windcli.dispatch.relaxation import is_radial

        park = problem.park
        if park.has_thevenin:  # the relaxation writes the infinite bus (docs/control-modes.md)
            return "an infinite bus (no [grid] s_sc_mva): use ipm or scp with a Thevenin grid"
        if not is_radial(problem.park):
            return (
                f"a radial park (a tree) for the branch-flow relaxation; this one is meshed "
                f"({park.n_branch} branches for {park.n_bus} buses): use ipm, scp or ipopt"
            )
        if np.any(park.branch_tap != 1.0) or np.any(park.branch_shift_rad != 0.0):
            return (
                "nominal-ratio branches for the branch-flow relaxation (no off-nominal tap, no "
                "phase shift): use ipm, scp or ipopt"
            )
        no_load = park.branch_no_load_kw
        if np.any(park.bus_shunt_pu() != 0) or (no_load is not None and np.any(no_load > 0)):
            # the relaxation's bus balances have no shunt terms yet: its bound would not be one
            return (
                "a park without [[shunt]] steps in service or transformer no-load losses (the "
                "branch-flow relaxation does not model them): use ipm, scp or ipopt"
            )
        if park.loss_term != "lines":  # the relaxation's eq. (1) sums the lines' losses
            return "eq. (1)'s loss term over the lines (losses 'lines'): use ipm, scp or ipopt"
        return None

    def solve(self, problem: DispatchLike, options: SolveOptions) -> SolverOutcome:
        import numpy as np

        from windcli.dispatch.relaxation import solve_relaxation

        problem = paper_problem(self.name, problem)
        rel = solve_relaxation(problem, tol=options.tol, max_iter=self.max_iter(options))
        if not rel.success:
            return no_point(rel.status, rel.message, name=self.name)
        base = problem.park.s_mva
        x = problem.state_from_injections(rel.p_mw / base, rel.q_mvar / base)
        extra: dict[str, Any] = {
            "bound": rel.bound,
            "relaxation_exact": rel.exact,
            "max_fictitious_loss_kw": float(np.max(rel.fictitious_loss_kw)),
            "max_fictitious_q_kvar": float(np.max(np.abs(rel.fictitious_q_kvar))),
            "fictitious_loss_kw": {
                n: float(v) for n, v in zip(rel.branch_names, rel.fictitious_loss_kw, strict=True)
            },
            "fictitious_q_kvar": {
                n: float(v) for n, v in zip(rel.branch_names, rel.fictitious_q_kvar, strict=True)
            },
            "relaxation_time_s": rel.build_time_s + rel.solve_time_s,
        }
        if rel.exact:
            # the power flow at the relaxation's injections is the AC point of the relaxation
            return SolverOutcome(
                status=SolverStatus.OPTIMAL,
                message="The relaxation is exact (cone constraints tight).",
                x=x,
                objective=problem.objective(x),
                iterations=0,
                solve_time_s=rel.solve_time_s,
                setup_time_s=rel.build_time_s,
                name=self.name,
                pcc_pu=(rel.pcc_p_mw / base, rel.pcc_q_mvar / base),
                extra=extra,
            )
        ipm_opts = dataclasses.replace(options, warm_start=None, extras={})
        if options.max_iter is None:
            ipm_opts = dataclasses.replace(ipm_opts, max_iter=IPM.default_max_iter)
        from windcli.optimize.ipm.serial import solve_ipm

        res = solve_ipm(problem, IPM.ipm_options(ipm_opts), x0=x)
        extra["recovered_by"] = "ipm"
        message = (
            f"The relaxation is inexact (fictitious losses up to "
            f"{extra['max_fictitious_loss_kw']:.3g} kW and {extra['max_fictitious_q_kvar']:.3g} "
            f"kVAr on a branch); the AC point was recovered by our IPM started from its "
            f"injections: {res.message}"
        )
        return outcome_of(
            res,
            f"{self.name}+ipm",
            message=message,
            solve_time_s=res.solve_time_s + rel.solve_time_s,
            setup_time_s=rel.build_time_s,
            history=res.history,
            extra=extra,
        )


SOLVER = SOCPSolver()

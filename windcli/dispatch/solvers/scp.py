"""``scp``: sequential convex programming on the exact AC model (windcli/optimize/scp.py).

QP subproblems through cvxpy + Clarabel (built once with Parameters, DPP) or a qpsolvers
back-end named by the ``qp_solver`` option (``osqp``, ``piqp``, ``clarabel``, ...). The neutral
options go to :class:`~windcli.optimize.scp.SCPOptions` under the same names: ``tol`` (SCP stops
on the shared KKT measure), ``max_iter`` (iterations, one or two QP solves each),
``time_limit_s`` (checked between subproblems) and ``warm_start`` (its starting point ``x``).
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from windcli.core.errors import InputError
from windcli.dispatch.solvers.base import SolveOptions, SolverBase, SolverOutcome, outcome_of

if TYPE_CHECKING:  # pragma: no cover
    from windcli.dispatch.variants.variant import DispatchLike


def installed_qp_solvers() -> tuple[str, ...]:
    """qpsolvers back-ends available here (empty when qpsolvers is not installed)."""
    try:
        import qpsolvers
    except ImportError:
        return ()
    return tuple(sorted(qpsolvers.available_solvers))


class SCPSolver(SolverBase):
    name = "scp"
    description = (
        "sequential convex programming: QP subproblems through cvxpy + Clarabel (DPP) "
        "or a qpsolvers back-end"
    )
    honours = frozenset({"tol", "max_iter", "time_limit_s", "warm_start"})
    extras = MappingProxyType(
        {"qp_solver": "qpsolvers back-end for the QP subproblems (default: cvxpy + Clarabel)"}
    )
    module = "windcli/optimize/scp.py"
    default_max_iter = 200

    def check_extras(self, options: SolveOptions) -> None:
        qp = options.extra("qp_solver")
        if qp is None:
            return
        installed = installed_qp_solvers()
        if not isinstance(qp, str) or qp not in installed:
            expected = (
                f"one of the installed qpsolvers back-ends: {', '.join(installed)}"
                if installed
                else "a qpsolvers back-end, but qpsolvers is not installed "
                "(pip install 'windcli[qp]')"
            )
            raise InputError(f"solver {self.name}", "qp_solver", qp, expected)

    def scp_options(self, options: SolveOptions) -> Any:
        """The SCPOptions for these neutral options (same names: tol, max_iter, time_limit_s)."""
        from windcli.optimize.scp import SCPOptions

        qp = options.extra("qp_solver")
        kwargs: dict[str, Any] = {
            "backend": "cvxpy" if qp is None else f"qpsolvers:{qp}",
            "tol": options.tol,
            "max_iter": self.max_iter(options),
        }
        if options.time_limit_s is not None:
            names = {f.name for f in dataclasses.fields(SCPOptions)}
            # SCPOptions names it time_limit_s; before that change it was max_time_s
            key = "time_limit_s" if "time_limit_s" in names else "max_time_s"
            kwargs[key] = float(options.time_limit_s)
        return SCPOptions(**kwargs)

    def solve(self, problem: DispatchLike, options: SolveOptions) -> SolverOutcome:
        from windcli.optimize.scp import solve_scp

        ws = options.warm_start
        res = solve_scp(problem, self.scp_options(options), x0=None if ws is None else ws.x)
        qp = options.extra("qp_solver")
        extra: dict[str, Any] = {
            "qp_backend": "cvxpy+clarabel (DPP)" if qp is None else f"qpsolvers:{qp}",
            "qp_solves": res.qp_solves,
            "qp_time_s": res.qp_time_s,
            "qp_time_per_solve_s": res.qp_time_s / max(res.qp_solves, 1),
            "qp_build_time_s": res.build_time_s,
        }
        if ws is not None:
            extra["warm_start"] = "primal"
        name = self.name if qp is None else f"{self.name}:{qp}"
        return outcome_of(res, name, multipliers=False, extra=extra)


SOLVER = SCPSolver()

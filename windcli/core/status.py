"""One status vocabulary for every solver windcli runs (ours and the cross-checks).

Each solver maps its own outcome onto :class:`SolverStatus`; ``success`` is derived from the
status, never set by hand (the cvxpy STATUS_MAP pattern).
"""

from __future__ import annotations

from enum import StrEnum


class SolverStatus(StrEnum):
    """Outcome of a solve."""

    OPTIMAL = "optimal"
    ITERATION_LIMIT = "iteration_limit"
    LOCALLY_INFEASIBLE = "locally_infeasible"
    NUMERICAL_FAILURE = "numerical_failure"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    STALLED = "stalled"
    #: the solver claims convergence but an independent check (the shared KKT checker or the
    #: verifying power flow) contradicts it beyond its tolerance: never reported as optimal
    INACCURATE = "inaccurate"
    NOT_INSTALLED = "not_installed"

    @property
    def success(self) -> bool:
        return self is SolverStatus.OPTIMAL

    def __str__(self) -> str:
        return self.value


TERMINATION_MESSAGES: dict[SolverStatus, str] = {
    SolverStatus.OPTIMAL: "Converged: primal, dual and complementarity residuals below tolerance.",
    SolverStatus.ITERATION_LIMIT: "The iteration limit was reached before convergence.",
    SolverStatus.LOCALLY_INFEASIBLE: (
        "Converged to a point of locally minimal infeasibility: the constraints appear to have no "
        "solution near this point."
    ),
    SolverStatus.NUMERICAL_FAILURE: "The method could not make progress (numerical failure).",
    SolverStatus.INFEASIBLE: "The solver reports the problem infeasible.",
    SolverStatus.UNBOUNDED: "The solver reports the problem unbounded.",
    SolverStatus.STALLED: "The method stalled before meeting its tolerances.",
    SolverStatus.NOT_INSTALLED: "The solver is not installed.",
    SolverStatus.INACCURATE: (
        "The solver reports convergence, but an independent check contradicts it beyond its "
        "tolerance."
    ),
}

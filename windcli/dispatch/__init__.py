"""The paper's dispatch problem (1)-(9), its solution and results."""

from windcli.dispatch.availability import Availability, resolve_availability
from windcli.dispatch.problem import DispatchProblem, Request, Weights
from windcli.dispatch.result import DispatchResult
from windcli.dispatch.solve import solve_dispatch

__all__ = [
    "Availability",
    "DispatchProblem",
    "DispatchResult",
    "Request",
    "Weights",
    "resolve_availability",
    "solve_dispatch",
]

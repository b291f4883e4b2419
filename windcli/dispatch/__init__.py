"""The paper's dispatch problem (1)-(9), its solution and results.

The names below are loaded on first use (PEP 562), so that importing a submodule such as
:mod:`windcli.dispatch.solvers` (the CLI's solver choices) does not import numpy and scipy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from windcli.dispatch.problem import DispatchProblem, Request, Weights
    from windcli.dispatch.result import DispatchResult
    from windcli.dispatch.solve import solve_dispatch
    from windcli.resource.availability import Availability, resolve_availability

_WHERE = {
    "Availability": "windcli.resource.availability",
    "resolve_availability": "windcli.resource.availability",
    "DispatchProblem": "windcli.dispatch.problem",
    "Request": "windcli.dispatch.problem",
    "Weights": "windcli.dispatch.problem",
    "DispatchResult": "windcli.dispatch.result",
    "solve_dispatch": "windcli.dispatch.solve",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "Availability",
    "DispatchProblem",
    "DispatchResult",
    "Request",
    "Weights",
    "resolve_availability",
    "solve_dispatch",
]

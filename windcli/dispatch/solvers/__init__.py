"""The dispatch solvers, one module each, behind one protocol, and the registry that lists them.

The CLI's ``--solver`` choices, ``windcli compare``, the solver table of docs/crosscheck.md and
the contract tests (tests/dispatch/test_solvers.py) all read :data:`REGISTRY`. Importing this
package is
cheap: each back-end imports its numerical dependencies (numpy, scipy, cvxpy, casadi) only when
it solves.
"""

from __future__ import annotations

from windcli.core.errors import InputError
from windcli.dispatch.solvers.base import (
    DEFAULT_TOL,
    NEUTRAL_OPTIONS,
    OptionRefused,
    SolveOptions,
    Solver,
    SolverBase,
    SolverOutcome,
    WarmStart,
)
from windcli.dispatch.solvers.ipm import SOLVER as _IPM
from windcli.dispatch.solvers.ipopt import SOLVER as _IPOPT
from windcli.dispatch.solvers.scp import SOLVER as _SCP
from windcli.dispatch.solvers.scp import installed_qp_solvers
from windcli.dispatch.solvers.socp import SOLVER as _SOCP

#: name -> solver, in the order the CLI, compare and the docs list them
REGISTRY: dict[str, SolverBase] = {s.name: s for s in (_IPM, _SCP, _SOCP, _IPOPT)}


def solver_names() -> tuple[str, ...]:
    return tuple(REGISTRY)


def get_solver(name: str) -> SolverBase:
    """The registered solver ``name``; :class:`InputError` naming the known ones otherwise."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise InputError(
            "solve_dispatch", "solver", name, f"one of {', '.join(REGISTRY)}"
        ) from None


def solvers_taking(option: str) -> tuple[str, ...]:
    """The registered solvers that honour a neutral option or take an own option of that name."""
    return tuple(n for n, s in REGISTRY.items() if option in s.honours or option in s.extras)


def installed_solvers() -> tuple[str, ...]:
    return tuple(n for n, s in REGISTRY.items() if s.is_installed())


def solver_table() -> str:
    """The registry as a Markdown table (docs/crosscheck.md holds it; a test keeps it current).

    Installation is not in the table (it depends on the machine): ``windcli compare`` reports
    a solver that is not installed.
    """
    rows = [
        "| solver | what it is | honours | its own options | default max_iter | modules |",
        "|---|---|---|---|---|---|",
    ]
    for s in REGISTRY.values():
        honours = ", ".join(f"`{o}`" for o in NEUTRAL_OPTIONS if o in s.honours)
        own = ", ".join(f"`{k}`: {v}" for k, v in s.extras.items()) or "-"
        adapter = f"windcli/dispatch/solvers/{s.name}.py"
        algorithm = getattr(s, "module", adapter)
        modules = f"`{adapter}`" + (f", `{algorithm}`" if algorithm != adapter else "")
        rows.append(
            f"| `{s.name}` | {s.description} | {honours} | {own} | {s.default_max_iter} "
            f"| {modules} |"
        )
    return "\n".join(rows) + "\n"


__all__ = [
    "DEFAULT_TOL",
    "NEUTRAL_OPTIONS",
    "REGISTRY",
    "OptionRefused",
    "SolveOptions",
    "Solver",
    "SolverBase",
    "SolverOutcome",
    "WarmStart",
    "get_solver",
    "installed_qp_solvers",
    "installed_solvers",
    "solver_names",
    "solver_table",
    "solvers_taking",
]

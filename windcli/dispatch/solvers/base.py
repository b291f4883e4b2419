"""The contract between the dispatch and its solvers: options in, an outcome out.

Every back-end (one module per solver in this package) is an object with

* ``name``, ``description``: how the CLI, ``compare`` and the docs call it;
* ``honours``: the solver-neutral options of :class:`SolveOptions` it implements (any other one
  set to a non-default value is refused, never ignored);
* ``extras``: its own options (name -> one line of help), e.g. ``qp_solver`` for SCP;
* ``is_installed()`` and ``install_hint``: whether its optional dependencies are present;
* ``applies_to(problem)``: None, or why the method cannot solve this problem (a meshed park for
  the branch-flow relaxation): bad input, not a solver failure;
* ``solve(problem, options) -> SolverOutcome``: the point in the problem's variable layout and
  the solver's own status mapped onto :class:`~windcli.core.status.SolverStatus`.

The solver knows nothing about the verdict: :func:`windcli.dispatch.solve.solve_dispatch` maps
the outcome back to the park, verifies it (power flow, the shared KKT checker) and judges it.
This is the pattern of cvxpy's ``Solver`` (cvxpy/reductions/solvers/solver.py): one class per
back-end, ``is_installed``, options honoured or rejected.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from windcli.core.errors import InputError
from windcli.core.status import SolverStatus

if TYPE_CHECKING:  # pragma: no cover
    import numpy as np
    import numpy.typing as npt

    from windcli.dispatch.problem import DispatchProblem
    from windcli.dispatch.variants.variant import DispatchLike
    from windcli.optimize.records import IterationRecord, Residuals

    FloatArray = npt.NDArray[np.float64]

#: the solver-neutral options, as named in :class:`SolveOptions`
NEUTRAL_OPTIONS = ("tol", "max_iter", "time_limit_s", "warm_start")

#: the default tolerance of every solver (relative KKT measure; docs/crosscheck.md)
DEFAULT_TOL = 1e-10


class OptionRefused(InputError):
    """An option the chosen solver cannot honour (a neutral one it does not implement, or
    another solver's own option). ``solver`` and ``option`` say which."""

    def __init__(self, solver: str, option: str, value: Any, expected: str) -> None:
        self.solver = solver
        self.option = option
        super().__init__(f"solver {solver}", option, value, expected)


@dataclass(frozen=True)
class WarmStart:
    """A starting point from a previous solution, in the problem's variable layout.

    ``x`` [pu, rad] is required; the multipliers (sign convention of :mod:`windcli.optimize.nlp`,
    unscaled) are optional and used by the solvers that take a dual start.
    """

    x: FloatArray
    lam_eq: FloatArray | None = None
    z_lower: FloatArray | None = None
    z_upper: FloatArray | None = None

    @classmethod
    def from_result(cls, result: Any) -> WarmStart:
        """From a :class:`~windcli.dispatch.result.DispatchResult` (its point, and the shared
        KKT checker's multipliers at it)."""
        if getattr(result, "x", None) is None:
            raise InputError("warm_start", "result", getattr(result, "solver", "?"), "a point")
        kkt = getattr(result, "kkt", None)
        if kkt is None:
            return cls(x=result.x)
        return cls(x=result.x, lam_eq=kkt.lam_eq, z_lower=kkt.z_lower, z_upper=kkt.z_upper)

    @property
    def has_duals(self) -> bool:
        return self.lam_eq is not None


@dataclass(frozen=True)
class SolveOptions:
    """Options every solver honours or refuses (with an :class:`InputError` naming the option).

    Parameters
    ----------
    tol : float
        Relative KKT tolerance: feasibility, stationarity and complementarity, in the measure of
        our IPM's stopping test and the shared checker (windcli.optimize.kkt). Each back-end
        maps it onto its own stopping test (docs/crosscheck.md). [-]
    max_iter : int or None
        Iteration limit (outer iterations: IPM and IPOPT iterations, SCP's QP subproblems, the
        relaxation's Clarabel iterations). None: each solver's own default.
    time_limit_s : float or None
        Wall-time limit of the solve; None or inf: none. [s]
    warm_start : WarmStart or None
        Start from a previous solution instead of the flat start.
    extras : mapping
        Per-solver options (``qp_solver`` for SCP, ``ipopt_options`` for IPOPT, ...): each
        solver's ``extras`` lists what it takes; anything else is refused.
    """

    tol: float = DEFAULT_TOL
    max_iter: int | None = None
    time_limit_s: float | None = None
    warm_start: WarmStart | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        tol = self.tol
        if isinstance(tol, bool) or not isinstance(tol, numbers.Real):
            raise InputError("SolveOptions", "tol", tol, "a number in (0, 1)")
        if not (math.isfinite(tol) and 0.0 < tol < 1.0):
            raise InputError("SolveOptions", "tol", tol, "a number in (0, 1)")
        object.__setattr__(self, "tol", float(tol))
        it = self.max_iter
        if it is not None:
            if isinstance(it, bool) or not isinstance(it, numbers.Integral) or it < 1:
                raise InputError("SolveOptions", "max_iter", it, "a whole number >= 1, or None")
            object.__setattr__(self, "max_iter", int(it))
        t = self.time_limit_s
        if t is not None:
            if isinstance(t, bool) or not isinstance(t, numbers.Real) or not (t > 0.0):
                raise InputError("SolveOptions", "time_limit_s", t, "a positive number of seconds")
            # an infinite limit is no limit: the same options, and no solver refuses it
            object.__setattr__(self, "time_limit_s", float(t) if math.isfinite(t) else None)
        if self.warm_start is not None and not isinstance(self.warm_start, WarmStart):
            raise InputError("SolveOptions", "warm_start", self.warm_start, "a WarmStart or None")
        object.__setattr__(self, "extras", MappingProxyType(dict(self.extras)))

    def set_options(self) -> tuple[str, ...]:
        """The neutral options set to something other than their default."""
        default = SolveOptions()
        return tuple(
            f.name
            for f in fields(self)
            if f.name in NEUTRAL_OPTIONS and getattr(self, f.name) != getattr(default, f.name)
        )

    def extra(self, name: str, default: Any = None) -> Any:
        return self.extras.get(name, default)

    def with_extras(self, **extras: Any) -> SolveOptions:
        """The same neutral options with these per-solver extras (replacing the old ones)."""
        return SolveOptions(self.tol, self.max_iter, self.time_limit_s, self.warm_start, extras)


@dataclass(frozen=True)
class SolverOutcome:
    """What a back-end returns: its point and status, before windcli verifies and judges it.

    ``x`` is None when the solver produced no point (not installed, relaxation infeasible).
    ``lam_eq`` may be None (the shared checker's least-squares multipliers are used then).
    ``pcc_pu`` overrides the delivered (P, Q) [pu] the point implies (the relaxation's own), which
    the power-flow check then compares against.
    """

    status: SolverStatus
    message: str
    x: FloatArray | None
    objective: float
    iterations: int
    solve_time_s: float
    setup_time_s: float = 0.0  #: the solver's own setup (CasADi AD, cvxpy canonicalisation) [s]
    name: str = ""  #: as reported (``scp:piqp``, ``socp+ipm``); the solver's name by default
    lam_eq: FloatArray | None = None
    z_lower: FloatArray | None = None
    z_upper: FloatArray | None = None
    residuals: Residuals | None = None
    history: tuple[IterationRecord, ...] = ()
    pcc_pu: tuple[float, float] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Solver(Protocol):
    """One dispatch back-end (see the module docstring)."""

    name: str
    description: str
    honours: frozenset[str]
    extras: Mapping[str, str]
    install_hint: str

    def is_installed(self) -> bool: ...

    def applies_to(self, problem: DispatchLike) -> str | None: ...

    def check_options(self, options: SolveOptions) -> None: ...

    def solve(self, problem: DispatchLike, options: SolveOptions) -> SolverOutcome: ...


class SolverBase:
    """Shared behaviour of the back-ends: option checks against ``honours`` and ``extras``."""

    name: str = ""
    description: str = ""
    honours: frozenset[str] = frozenset()
    extras: Mapping[str, str] = MappingProxyType({})
    install_hint: str = ""
    #: the iteration limit used when ``SolveOptions.max_iter`` is None
    default_max_iter: int = 0

    def is_installed(self) -> bool:
        return True

    def applies_to(self, problem: DispatchLike) -> str | None:
        return None

    def check_options(self, options: SolveOptions) -> None:
        """Raise :class:`InputError` for an option this solver cannot honour."""
        for name in options.set_options():
            if name not in self.honours:
                value = getattr(options, name)
                shown = "a WarmStart" if name == "warm_start" else value
                raise OptionRefused(
                    self.name,
                    name,
                    shown,
                    f"not set: {self.name} cannot honour {name} "
                    f"(it honours {', '.join(sorted(self.honours))})",
                )
        for key, value in options.extras.items():
            if key not in self.extras:
                known = ", ".join(sorted(self.extras)) or "none"
                raise OptionRefused(
                    self.name,
                    key,
                    value,
                    f"an option of {self.name} (its own options: {known})",
                )
        self.check_extras(options)

    def check_extras(self, options: SolveOptions) -> None:
        """Check the values of this solver's own options (overridden where there are some)."""

    def max_iter(self, options: SolveOptions) -> int:
        return self.default_max_iter if options.max_iter is None else options.max_iter

    def solve(self, problem: DispatchLike, options: SolveOptions) -> SolverOutcome:
        raise NotImplementedError


def paper_problem(solver: str, problem: DispatchLike) -> DispatchProblem:
    """``problem`` as the paper's problem (1)-(9) itself: the back-ends that write its equations
    themselves (socp, ipopt) take no variant (windcli/dispatch/variants/)."""
    from windcli.dispatch.problem import DispatchProblem

    if not isinstance(problem, DispatchProblem):
        raise InputError(
            f"solver {solver}",
            "problem",
            type(problem).__name__,
            "the dispatch problem (1)-(9) without a variant: use ipm or scp",
        )
    return problem


def outcome_of(res: Any, name: str, *, multipliers: bool = True, **more: Any) -> SolverOutcome:
    """The outcome of an NLP solver's result ``res``: its status, message, point, objective,
    iterations, solve time and ``lam_eq`` and, with ``multipliers``, its bound multipliers and
    residuals; ``more`` sets the other fields (history, setup_time_s, extra) or overrides."""
    fields: dict[str, Any] = {
        "status": res.status,
        "message": res.message,
        "x": res.x,
        "objective": res.objective,
        "iterations": res.iterations,
        "solve_time_s": res.solve_time_s,
        "name": name,
        "lam_eq": res.lam_eq,
    }
    if multipliers:
        fields.update(z_lower=res.z_lower, z_upper=res.z_upper, residuals=res.residuals)
    return SolverOutcome(**{**fields, **more})


def no_point(
    status: SolverStatus, message: str, *, name: str = "", setup_time_s: float = 0.0
) -> SolverOutcome:
    """An outcome without a point (the solver produced none)."""
    return SolverOutcome(
        status=status,
        message=message,
        x=None,
        objective=float("nan"),
        iterations=0,
        solve_time_s=0.0,
        setup_time_s=setup_time_s,
        name=name,
    )

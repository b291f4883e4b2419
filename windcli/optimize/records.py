"""The result types every solver shares: the final residuals and the rows of the iteration
table (our IPM, SCP, IPOPT and the relaxation all report in these, windcli/dispatch/solvers)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TypeVar

_T = TypeVar("_T")


def fast_init(cls: type[_T]) -> type[_T]:
    """Give a frozen dataclass an ``__init__`` that fills the instance's ``__dict__`` in one
    update instead of one ``object.__setattr__`` per field: the same fields, defaults and
    instance (still frozen: assignment raises), in about 40 % of the time (1.3 against 3.2 us
    for 14 fields, measured with timeit). For the objects our IPM makes every iteration.
    Fields with a default_factory, init=False or kw_only, and a ``__post_init__``, are refused
    (none of these has one)."""
    fields = dataclasses.fields(cls)  # type: ignore[arg-type]
    # what the written __init__ would silently skip: refused, not dropped
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__}: __post_init__ is not supported (it would not run)")
    params, env = [], {}
    for f in fields:
        if not f.init or f.kw_only:
            raise TypeError(f"{cls.__name__}.{f.name}: init=False and kw_only are not supported")
        if f.default is not dataclasses.MISSING:
            env[f"_d_{f.name}"] = f.default
            params.append(f"{f.name}=_d_{f.name}")
        elif f.default_factory is not dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: default_factory is not supported")
        else:
            params.append(f.name)
    body = ", ".join(f"{f.name}={f.name}" for f in fields)
    src = f"def __init__(self, {', '.join(params)}):\n    self.__dict__.update({body})\n"
    exec(src, env)  # the way dataclasses itself writes __init__
    init = env["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    cls.__init__ = init  # type: ignore[method-assign]
    return cls


@fast_init
@dataclass(frozen=True)
class IterationRecord:
    """One row of the iteration table (scaled residuals unless said)."""

    iteration: int
    objective: float  #: unscaled f(x)
    primal_infeasibility: float  #: ||c(x)||_inf, unscaled
    dual_infeasibility: float  #: ||grad L||_inf, scaled
    complementarity: float  #: mu, scaled
    sigma: float
    alpha_primal: float
    alpha_dual: float
    delta_w: float
    backtracks: int
    phase: str = "main"  #: "main", or "restoration" (objective: the l1 infeasibility)


@dataclass(frozen=True)
class Residuals:
    """Final residuals, relative (as used by the stopping test) and absolute (unscaled)."""

    feasibility: float  #: relative, scaled
    stationarity: float  #: relative, scaled
    complementarity: float  #: relative, scaled
    primal_abs: float  #: max |c_i(x)| and max(h_i(x), 0), unscaled
    dual_abs: float  #: ||grad L||_inf, unscaled
    complementarity_abs: float  #: max slack * dual, unscaled

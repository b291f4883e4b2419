"""Side-by-side solutions of one dispatch by every solver, with the relaxation's optimality gap.

Every solver gets the same solver-neutral options (:class:`~windcli.dispatch.solvers.SolveOptions`:
the same ``tol``, ``max_iter``, ``time_limit_s``), the SCP runs with a qpsolvers back-end too, so
that the comparison is at equal tolerance. The options are checked against every chosen solver
before any of them runs: an option one of them cannot honour is bad input.

The branch-flow relaxation gives a lower bound on the global optimum of (1)-(9) (radial parks);
the gap of a solver's point is objective - bound, relative to the objective (objectives below
``OBJECTIVE_FLOOR`` count as zero: the paper's case a has optimum 0). A gap within solver
tolerance of zero certifies that the local optimum found is global.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from windcli.core.errors import InputError
from windcli.dispatch.certificate import OBJECTIVE_FLOOR, gap_of, is_certified
from windcli.dispatch.problem import Request, Weights
from windcli.dispatch.result import DispatchResult
from windcli.dispatch.solve import build_problem, prepare, solve_dispatch
from windcli.dispatch.solvers import (
    SolveOptions,
    get_solver,
    installed_qp_solvers,
    solver_names,
)
from windcli.dispatch.verdict import MET_TOL_MVAR, MET_TOL_MW
from windcli.network.park import Park
from windcli.optimize.ipm.interface import IPMOptions
from windcli.resource.availability import Availability

__all__ = ["OBJECTIVE_FLOOR", "Comparison", "compare_solvers", "installed_qp_solvers"]


@dataclass(frozen=True)
class Comparison:
    results: tuple[DispatchResult, ...]
    bound: float | None  #: the relaxation's optimum [pu^2], when it solved
    #: the solvers of the default list left out, each with the reason (a meshed park for socp)
    skipped: tuple[tuple[str, str], ...] = ()
    #: the solver-neutral options every solver was given
    options: SolveOptions | None = None
    #: why there is no bound (the park is outside the relaxation, or it failed), or ""
    bound_note: str = ""

    def gap(self, r: DispatchResult) -> tuple[float, float]:
        """(absolute [pu^2], relative) gap of ``r`` to the bound; nan where unknown."""
        if self.bound is None:
            return float("nan"), float("nan")
        return gap_of(r.objective, self.bound)

    def certified(self, r: DispatchResult) -> bool | None:
        """``r``'s point certified globally optimal by the bound (windcli/dispatch/
        certificate.py: gap within 1e-6 relative or 1e-12 pu^2); None where there is no bound
        or no point."""
        if self.bound is None or not r.success:
            return None
        return is_certified(*self.gap(r))

    def to_dict(self) -> dict[str, Any]:
        rows = []
        for r in self.results:
            d = r.to_dict()
            gap_abs, gap_rel = self.gap(r)
            d["gap_abs"] = gap_abs
            d["gap_rel"] = gap_rel
            d["certified"] = self.certified(r)
            rows.append(d)
        out: dict[str, Any] = {"bound": self.bound, "bound_note": self.bound_note, "solvers": rows}
        if self.options is not None:
            out["options"] = {
                "tol": self.options.tol,
                "max_iter": self.options.max_iter,
                "time_limit_s": self.options.time_limit_s,
            }
        out["skipped"] = [{"solver": n, "reason": why} for n, why in self.skipped]
        return out


def compare_solvers(
    park: Park,
    request: Request,
    weights: Weights,
    availability: Availability,
    *,
    solvers: tuple[str, ...] | None = None,
    qp_solvers: tuple[str, ...] = (),
    options: SolveOptions | IPMOptions | None = None,
    met_tol_mw: float = MET_TOL_MW,
    met_tol_mvar: float = MET_TOL_MVAR,
) -> Comparison:
    """Solve with every solver in ``solvers`` (and SCP once per qpsolvers backend in
    ``qp_solvers``), all with the same solver-neutral ``options``.

    ``solvers=None`` means every registered solver; those that do not apply to this park (the
    relaxation on a meshed park) are then left out and listed in ``Comparison.skipped``, while a
    solver named explicitly that does not apply is bad input. A solver that fails or is not
    installed is reported, not raised.

    Raises
    ------
    InputError
        An unknown solver or qpsolvers back-end, or an option a chosen solver cannot honour.
    """
    chosen = solver_names() if solvers is None else tuple(solvers)
    if not chosen and not qp_solvers:
        raise InputError("compare_solvers", "solvers", solvers, "at least one solver")
    # the neutral options only (the IPM's own tuning, if given, goes to the IPM alone)
    base = _neutral(options)
    runs: list[tuple[str, SolveOptions]] = []
    for s in chosen:
        own = isinstance(options, IPMOptions) and s == "ipm"
        runs.append((s, prepare(s, base.with_extras(ipm_options=options) if own else base)[1]))
    for q in qp_solvers:
        runs.append(("scp", prepare("scp", base, qp_solver=q)[1]))
    problem = build_problem(park, request, weights, availability)
    skipped: list[tuple[str, str]] = []
    results = []
    for s, opts in runs:
        solver = get_solver(s)
        reason = solver.applies_to(problem) if solver.is_installed() else None
        if reason is not None and solvers is None:
            skipped.append((s, f"needs {reason}"))
            continue
        results.append(
            solve_dispatch(
                park,
                request,
                weights,
                availability,
                solver=s,
                options=opts,
                met_tol_mw=met_tol_mw,
                met_tol_mvar=met_tol_mvar,
                # the solvers are held to one problem, eq. (1) as the paper writes it (the
                # relaxation's bound certifies its optimum); each row reports its loss excess
                objective="paper",
            )
        )
    bound = None
    for r in results:
        if r.solver.startswith("socp") and "bound" in r.extra:
            bound = float(r.extra["bound"])
    # the relaxation with the objective cut of the best verified point (the tighter bound;
    # also where socp was not run, so that every row has its gap)
    feasible = [r.objective for r in results if r.success and math.isfinite(r.objective)]
    cut, note = _bound(problem, base.tol, min(feasible) if feasible else float("nan"))
    if cut is not None:
        bound = cut if bound is None else max(bound, cut)
        note = ""
    return Comparison(
        results=tuple(results),
        bound=bound,
        skipped=tuple(skipped),
        options=base,
        bound_note=note,
    )


def _bound(problem: Any, tol: float, upper: float) -> tuple[float | None, str]:
    """The relaxation's bound of ``problem`` (cut at ``upper``, eq. (1) at a verified point;
    nan: no cut) and "", or None and why not."""
    from windcli.dispatch.certificate import certify

    cert = certify(problem, upper, tol=tol)
    if math.isfinite(cert.bound):
        return cert.bound, ""
    return None, cert.message


def _neutral(options: SolveOptions | IPMOptions | None) -> SolveOptions:
    if options is None:
        return SolveOptions()
    if isinstance(options, IPMOptions):
        return SolveOptions(tol=options.tol, max_iter=options.max_iter)
    if options.extras:
        raise InputError(
            "compare_solvers",
            "options.extras",
            dict(options.extras),
            "none: compare gives every solver the same neutral options (use qp_solvers for SCP)",
        )
    return options

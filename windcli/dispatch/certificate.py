"""The relaxation's certificate of a dispatch: is its local optimum the global one?

The branch-flow relaxation (windcli/dispatch/relaxation.py) bounds the global optimum of eq. (1)
from below on a radial park; any feasible point's objective is at least the bound. The gap of a
point with objective f is

    gap_abs = f - bound  [pu^2],     gap_rel = gap_abs / max(|f|, OBJECTIVE_FLOOR)

and the point is *certified* (globally optimal to the stated tolerance) when gap_rel <=
``GAP_TOL_REL`` or gap_abs <= ``GAP_TOL_ABS``; otherwise it is *not certified*: a local optimum
that the independent check cannot confirm, which is never called optimal alone
(docs/crosscheck.md, "The certificate").
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

from windcli.dispatch.problem import DispatchProblem

#: objectives below this [pu^2] are zero for the relative gap (the paper's case a has optimum 0)
OBJECTIVE_FLOOR = 1e-14
#: certified below this relative gap: the issue's agreement criterion with IPOPT (1e-6 relative)
GAP_TOL_REL = 1e-6
#: or below this absolute gap [pu^2]: objectives of ~0 (case a), where relative means nothing
GAP_TOL_ABS = 1e-12


@dataclass(frozen=True)
class Certificate:
    """The relaxation's bound against one point's objective (eq. (1), pu^2)."""

    bound: float  #: the relaxation's optimum, a lower bound on eq. (1)'s global optimum [pu^2]
    objective: float  #: eq. (1) at the point [pu^2]
    gap_abs: float  #: objective - bound [pu^2]
    gap_rel: float  #: gap_abs / max(|objective|, OBJECTIVE_FLOOR) [-]
    certified: bool
    relaxation: str  #: which relaxation gave the bound
    time_s: float  #: the relaxation's build and solve time, the branch and bound's included [s]
    message: str = ""  #: why there is no bound (nan figures), or ""
    #: relaxations the branch and bound solved (0: the root relaxation alone)
    nodes: int = 0
    #: why the branch and bound stopped ("closed", "time limit", "node limit"), or "" (none ran)
    search: str = ""
    #: eq. (1) at a better point the search found [pu^2] (the point is then not the global
    #: optimum), or nan
    better_objective: float = float("nan")

    @property
    def text(self) -> str:
        """'certified (gap 2.1e-11)', 'not certified (gap 3.8e-02)' or 'not computed: ...'."""
        if not math.isfinite(self.bound):
            return f"not computed: {self.message}"
        word = "certified" if self.certified else "not certified"
        how = f"; {self.nodes} relaxations, {self.time_s:.1f} s" if self.nodes else ""
        found = (
            f"; a better point has eq. (1) = {self.better_objective:.6e} pu^2"
            if math.isfinite(self.better_objective)
            else ""
        )
        return f"{word} (gap {self.gap_rel:.1e}{how}{found})"

    def to_dict(self) -> dict[str, Any]:
        return {
            "bound": self.bound,
            "objective": self.objective,
            "gap_abs": self.gap_abs,
            "gap_rel": self.gap_rel,
            "certified": self.certified,
            "relaxation": self.relaxation,
            "gap_tol_rel": GAP_TOL_REL,
            "gap_tol_abs": GAP_TOL_ABS,
            "time_s": self.time_s,
            "nodes": self.nodes,
            "search": self.search,
            "better_objective": (
                self.better_objective if math.isfinite(self.better_objective) else None
            ),
            "text": self.text,
        }


def gap_of(objective: float, bound: float) -> tuple[float, float]:
    """(absolute [pu^2], relative) gap of ``objective`` to ``bound``; nan where unknown."""
    if not (math.isfinite(objective) and math.isfinite(bound)):
        return float("nan"), float("nan")
    gap = objective - bound
    return gap, gap / max(abs(objective), OBJECTIVE_FLOOR)


def is_certified(gap_abs: float, gap_rel: float) -> bool:
    """Within the certificate's tolerance (a nan gap is not certified)."""
    return bool(gap_rel <= GAP_TOL_REL or gap_abs <= GAP_TOL_ABS)


def certificate(objective: float, bound: float, relaxation: str, time_s: float) -> Certificate:
    """The certificate of a point with ``objective`` by a relaxation's ``bound``."""
    gap_abs, gap_rel = gap_of(objective, bound)
    return Certificate(
        bound=bound,
        objective=objective,
        gap_abs=gap_abs,
        gap_rel=gap_rel,
        certified=is_certified(gap_abs, gap_rel),
        relaxation=relaxation,
        time_s=time_s,
        message="" if math.isfinite(bound) else "no bound",
    )


#: the relaxation used by :func:`certify`
RELAXATION = (
    "branch-flow SOCP, tightened, strings' vertex rows (windcli/dispatch/relaxation.py); "
    "branch and bound on the turbines' P, Q (windcli/dispatch/relaxation_bnb.py)"
)
#: wall-time budget of the branch and bound where the relaxation alone does not certify [s]
#: (the ROWP's 400 MW / -150 MVAr: 0.3-0.5 s per node on the shared machine, docs/crosscheck.md)
SEARCH_TIME_S = 5.0


def certify(
    problem: object, objective: float, tol: float = 1e-10, time_limit_s: float = SEARCH_TIME_S
) -> Certificate:
    """Solve the relaxation of ``problem`` and certify a point with ``objective`` (eq. (1) at
    it, pu^2); where its bound leaves a gap, a branch and bound raises it for up to
    ``time_limit_s`` [s] (0: the root relaxation alone) and the certificate gives the gap it
    reached, the relaxations it solved and the time. A problem outside the relaxation (a
    variant of eq. (1), a meshed park, an off-nominal tap, a Thevenin grid) gives a certificate
    with nan figures saying why."""
    from windcli.dispatch.relaxation import solve_relaxation
    from windcli.dispatch.solvers.socp import SOLVER as SOCP

    nan = float("nan")
    if type(problem) is not DispatchProblem:
        why = "the relaxation bounds eq. (1) of the plain dispatch, not this variant"
        return Certificate(nan, objective, nan, nan, False, RELAXATION, 0.0, why)
    reason = SOCP.applies_to(problem)
    if reason is not None:
        return Certificate(nan, objective, nan, nan, False, RELAXATION, 0.0, f"needs {reason}")
    # the point's own objective is an upper bound on the optimum: the cut tightens the bound
    upper = objective if math.isfinite(objective) else None
    rel = solve_relaxation(problem, tol=tol, upper_bound=upper)
    time_s = rel.build_time_s + rel.solve_time_s
    if not rel.success:
        return Certificate(nan, objective, nan, nan, False, RELAXATION, time_s, rel.message)
    cert = certificate(objective, rel.bound, RELAXATION, time_s)
    if cert.certified or upper is None or time_limit_s <= 0:
        return cert
    from windcli.dispatch.relaxation_bnb import branch_and_bound

    t0 = time.perf_counter()
    # the strings' vertex rows (windcli/dispatch/relaxation.py), then the search over them
    root = solve_relaxation(problem, tol=tol, upper_bound=upper, vertices=True)
    bb = branch_and_bound(
        problem,
        upper,
        time_limit_s=max(time_limit_s - (time.perf_counter() - t0), 0.0),
        tol=tol,
        root=root,
    )
    time_s += time.perf_counter() - t0
    if not math.isfinite(bb.bound):
        return cert
    return dataclasses.replace(
        certificate(objective, max(bb.bound, rel.bound), RELAXATION, time_s),
        nodes=bb.nodes,
        search=bb.stopped,
        better_objective=bb.better_objective,
    )

"""``ipopt``: IPOPT through CasADi, an independent reference solver for the dispatch (1)-(9).

The solver of the registry is :class:`IPOPTSolver` at the end of this module (formerly
windcli/dispatch/solvers/ipopt.py, which re-exports it): ``tol`` is IPOPT's ``tol``, ``max_iter``
its
``max_iter``, ``time_limit_s`` its ``max_wall_time`` (the CasADi setup is not counted), and a
``warm_start`` gives the starting point and, when it carries multipliers, IPOPT's dual start
(``warm_start_init_point``). Its own option ``ipopt_options`` passes further IPOPT options.

The problem is the one :class:`~windcli.dispatch.problem.DispatchProblem` hands to our interior
point method, written again symbolically in CasADi (the same variable vector, the same bounds,
the same initial point, the same equality rows in the same order), so that the two solvers can be
compared point for point and multiplier for multiplier. Only the functions are shared, not their
derivatives: CasADi differentiates its own expressions, so the cross-check also exercises our
hand-written Jacobian and Hessian (windcli.network).

The network equations are written vectorised with sparse CasADi matrices (the real and imaginary
parts of Y-bus and of the branch admittances), in rectangular parts of the voltage::

    V = e + j f,   e = V cos(theta),  f = V sin(theta)       (grid bus fixed at its set-point)
    I = Y V:       Re I = G e - B f,   Im I = B e + G f
    S = V conj(I): P = e Re I + f Im I,   Q = f Re I - e Im I

Sign convention of the multipliers. IPOPT, and CasADi with it, use the Lagrangian
``L = f + lam_g^T g + lam_x^T x`` [WB06], [CasADi]; with equalities ``g(x) = 0`` this is
``L = f + lam^T c`` of :mod:`windcli.optimize.nlp`, so ``lam_eq = lam_g`` with no change of sign.
``lam_x`` is positive at an active upper bound and negative at an active lower bound, so
``z_upper = max(lam_x, 0)`` and ``z_lower = max(-lam_x, 0)``. tests/dispatch/test_ipopt_reference.py
checks both against our interior point method.

Scaling and termination (what it takes to reach the same point as ours). The dispatch objective
is tiny (1.6e-7 pu^2 at the optimum of the paper's case b) and IPOPT's default gradient-based
scaling only ever scales *down* (rows whose gradient exceeds ``nlp_scaling_max_gradient`` = 100),
so we pass IPOPT the objective scale our interior point method uses,
``obj_scaling_factor = 1/||grad f(x0)||_inf`` (clipped to [1e-6, 1e6]), and keep IPOPT's own
gradient-based constraint scaling. IPOPT's ``tol`` bounds an *absolute* complementarity in those
scaled units and its default monotone barrier update floors mu at ``mu_min`` = 1e-11; with
``tol`` = 1e-10 it then stops about 5e-6 (relative) above our objective, at points 0.3 kW away in
the paper's case b. We therefore use IPOPT's adaptive barrier update (``mu_strategy`` =
"adaptive", the counterpart of our Mehrotra predictor-corrector) with ``mu_min`` =
min(1e-11, 1e-6 tol), which takes its last steps superlinearly and ends within 1e-9 (relative)
of our objective on the parks of tests/ and benchmarks/. (The monotone update with ``tol`` = 1e-12
and a lowered ``mu_min`` also agrees, to about 7e-8.) IPOPT's default bound relaxation
(``bound_relax_factor`` = 1e-8, i.e. 1 W on the 100 MVA base) is tightened to our 1e-12, so that
both methods solve the same bounds. The linear solver is IPOPT's default (MUMPS). The reported
objective and multipliers are unscaled (pu^2 and pu^2 per pu), like ours.

Build cost. ``build_time_s`` is dominated by CasADi's symbolic Jacobian: the MV substation row
couples every feeder's first node, so a column colouring needs 2 (n_feeders + 1) colours (202 for
100 feeders) and the SX Jacobian is that many forward sweeps over the constraint graph, about
2.4 s of the 3.3 s setup of the 1000-turbine park in benchmarks/bench_dispatch.py.

References
----------
[WB06]   A. Waechter, L. T. Biegler, "On the implementation of an interior-point filter line-search
         algorithm for large-scale nonlinear programming", Math. Program. 106, 2006.
[CasADi] J. A. E. Andersson, J. Gillis, G. Horn, J. B. Rawlings, M. Diehl, "CasADi: a software
         framework for nonlinear optimization and optimal control", Math. Prog. Comp. 11, 2019.
"""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from windcli.core.errors import InputError
from windcli.core.status import TERMINATION_MESSAGES, SolverStatus
from windcli.dispatch.solvers.base import (
    SolveOptions,
    SolverBase,
    SolverOutcome,
    outcome_of,
    paper_problem,
)

if TYPE_CHECKING:  # pragma: no cover
    import casadi
    import numpy as np
    import numpy.typing as npt
    import scipy.sparse as sp

    from windcli.dispatch.problem import DispatchProblem
    from windcli.dispatch.variants.variant import DispatchLike
    from windcli.optimize.records import IterationRecord, Residuals

    FloatArray = npt.NDArray[np.float64]

# numpy, scipy and windcli.optimize are imported inside the functions: the registry imports this
# module to list the solvers, and `windcli dispatch --help` should not pay for them

#: IPOPT's ``return_status`` -> our status (the cvxpy STATUS_MAP pattern). Anything not listed
#: is a NUMERICAL_FAILURE. "Solved_To_Acceptable_Level" means IPOPT met only its looser
#: "acceptable" tolerances, which is what STALLED says.
STATUS_MAP: dict[str, SolverStatus] = {
    "Solve_Succeeded": SolverStatus.OPTIMAL,
    "Maximum_Iterations_Exceeded": SolverStatus.ITERATION_LIMIT,
    "Infeasible_Problem_Detected": SolverStatus.LOCALLY_INFEASIBLE,
    "Solved_To_Acceptable_Level": SolverStatus.STALLED,
    # a work limit like the iteration limit (the message says which)
    "Maximum_WallTime_Exceeded": SolverStatus.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": SolverStatus.ITERATION_LIMIT,
}

SOLVER_NAME = "ipopt"

_INSTALL_HINT = (
    "the IPOPT reference solver needs CasADi, an optional dependency of windcli: "
    "pip install 'windcli[reference]' (or pip install casadi)"
)


@dataclass(frozen=True)
class IpoptResult:
    """Outcome of :func:`solve_ipopt`, in the fields and units of
    :class:`~windcli.optimize.ipm.serial.IPMResult` where they mean the same thing.

    Multipliers follow the sign convention of :mod:`windcli.optimize.nlp` and are unscaled.
    ``residuals`` are recomputed by windcli from the problem's own functions and derivatives at
    IPOPT's point (not IPOPT's claim): absolute values unscaled, relative values with the formulas
    of our interior point method's stopping test but without its scaling.
    """

    status: SolverStatus
    message: str
    return_status: str  #: IPOPT's own status string
    x: FloatArray  #: the variable vector in ``problem.layout`` [pu, rad]
    objective: float  #: eq. (1), unscaled [pu^2]
    lam_eq: FloatArray  #: equality multipliers (CasADi lam_g) [pu^2 per pu]
    lam_ineq: FloatArray  #: empty: the dispatch problem has no general inequalities
    z_lower: FloatArray  #: lower-bound multipliers, >= 0 [pu^2 per unit of x]
    z_upper: FloatArray  #: upper-bound multipliers, >= 0
    iterations: int  #: IPOPT iterations
    residuals: Residuals
    build_time_s: float  #: CasADi setup: symbolic expressions and nlpsol (AD, sparsity) [s]
    solve_time_s: float  #: the IPOPT call [s]
    objective_scale: float = 1.0  #: obj_scaling_factor passed to IPOPT
    history: tuple[IterationRecord, ...] = ()  #: not recorded for IPOPT
    stats: dict[str, float] = field(default_factory=dict)
    solver: str = SOLVER_NAME

    @property
    def success(self) -> bool:
        return self.status.success


def _to_casadi(mat: sp.spmatrix | sp.sparray, cs: Any) -> casadi.DM:
    """A scipy sparse matrix as a sparse CasADi DM (explicit CSC, version independent)."""
    import numpy as np
    import scipy.sparse as sp

    a = sp.csc_matrix(mat)
    a.sum_duplicates()
    a.sort_indices()
    nrow, ncol = a.shape
    sparsity = cs.Sparsity(
        int(nrow),
        int(ncol),
        a.indptr.astype(np.int64).tolist(),
        a.indices.astype(np.int64).tolist(),
    )
    return cs.DM(sparsity, a.data.astype(float).tolist())


def _objective_scale(problem: DispatchProblem, x0: FloatArray) -> float:
    """Our interior point method's objective scale, 1/||grad f(x0)||_inf in [1e-6, 1e6]."""
    import numpy as np

    from windcli.optimize.ipm.interface import IPMOptions

    opt = IPMOptions()
    lo, hi = problem.x_lower, problem.x_upper
    # the same push into the interior as solve_ipm, so that the gradient is taken at the same x
    width = np.where(np.isfinite(lo) & np.isfinite(hi), hi - lo, np.inf)
    with np.errstate(invalid="ignore"):
        push_l = np.minimum(opt.bound_push * np.maximum(1.0, np.abs(lo)), opt.bound_frac * width)
        push_u = np.minimum(opt.bound_push * np.maximum(1.0, np.abs(hi)), opt.bound_frac * width)
    x = np.array(x0, dtype=float)
    fl, fu = np.isfinite(lo), np.isfinite(hi)
    x[fl] = np.maximum(x[fl], lo[fl] + push_l[fl])
    x[fu] = np.minimum(x[fu], hi[fu] - push_u[fu])
    gmax = float(np.max(np.abs(problem.gradient(x)))) if problem.n else 1.0
    return float(np.clip(1.0 / max(gmax, 1e-300), 1e-6, 1e6))


def build_casadi_nlp(problem: DispatchProblem) -> tuple[Any, Any, Any]:
    """The dispatch problem (1)-(9) as CasADi SX expressions.

    Parameters
    ----------
    problem : DispatchProblem

    Returns
    -------
    x : casadi.SX, shape (problem.n, 1)
        The variable vector, laid out as ``problem.layout``.
    f : casadi.SX
        Eq. (1) [pu^2], identical to ``problem.objective``.
    g : casadi.SX, shape (problem.m_eq, 1)
        The equalities ``c(x) = 0``, row for row as ``problem.eq_constraints``.
    """
    try:
        import casadi as cs
    except ImportError as exc:  # pragma: no cover - exercised only without casadi
        raise ImportError(_INSTALL_HINT) from exc
    import numpy as np
    import scipy.sparse as sp

    lay, park, adm, w = problem.layout, problem.park, problem.adm, problem.weights
    nb, nf = park.n_bus, problem.free.size
    x = cs.SX.sym("x", lay.n)
    va, vm = x[lay.va], x[lay.vm]
    pg, qg = x[lay.pg], x[lay.qg]
    pd, qd = x[lay.pd], x[lay.qd]
    loss = x[lay.loss]

    # e, f of every bus: the free buses from x, the grid bus at its fixed set-point
    sel = _to_casadi(
        sp.csr_matrix((np.ones(nf), (problem.free, np.arange(nf))), shape=(nb, nf)), cs
    )
    v_fix = np.zeros(nb, dtype=complex)
    v_fix[problem.slack] = problem.v_slack
    e = cs.mtimes(sel, vm * cs.cos(va)) + cs.DM(v_fix.real)
    f = cs.mtimes(sel, vm * cs.sin(va)) + cs.DM(v_fix.imag)

    def re_im(y: sp.spmatrix) -> tuple[Any, Any]:
        """Real and imaginary parts of the current y V."""
        g_, b_ = _to_casadi(y.real, cs), _to_casadi(y.imag, cs)
        return cs.mtimes(g_, e) - cs.mtimes(b_, f), cs.mtimes(b_, e) + cs.mtimes(g_, f)

    # bus power balances (2)-(5), rows in problem.order (free buses, then the grid bus)
    ir, ii = re_im(adm.ybus)
    order = problem.order.tolist()
    p_bus = (e * ir + f * ii)[order]
    q_bus = (f * ir - e * ii)[order]
    cg = _to_casadi(problem.cg, cs)
    e_grid = _to_casadi(sp.csr_matrix(([1.0], ([nb - 1], [0])), shape=(nb, 1)), cs)
    gp = p_bus - cs.mtimes(cg, pg) + cs.mtimes(e_grid, pd)  # delivered = -grid injection
    gq = q_bus - cs.mtimes(cg, qg) + cs.mtimes(e_grid, qd)
    rows = [gp, gq]

    # line losses L_k = Re(S_from + S_to) of the line branches
    if problem.lines.size:
        ln = problem.lines
        yf, yt = adm.yf[ln], adm.yt[ln]
        cf, ct = _to_casadi(adm.cf[ln], cs), _to_casadi(adm.ct[ln], cs)
        ifr, ifi = re_im(yf)
        itr, iti = re_im(yt)
        p_from = cs.mtimes(cf, e) * ifr + cs.mtimes(cf, f) * ifi
        p_to = cs.mtimes(ct, e) * itr + cs.mtimes(ct, f) * iti
        rows.append(loss - (p_from + p_to))
    g = cs.vertcat(*rows)

    # eq. (1)
    obj = (
        w.p1 * (pd - problem.p_total_pu) ** 2
        + w.p2 * (qd - problem.q_total_pu) ** 2
        + w.p3 * cs.sumsqr(loss)
    )
    return x, obj, g


def _residuals(
    problem: DispatchProblem,
    x: FloatArray,
    lam: FloatArray,
    z_lower: FloatArray,
    z_upper: FloatArray,
) -> Residuals:
    """KKT residuals of (x, lam, z) from the problem's own functions, unscaled."""
    import numpy as np

    from windcli.optimize.records import Residuals

    lo, hi = problem.x_lower, problem.x_upper
    c = problem.eq_constraints(x)
    rd = problem.gradient(x) + problem.eq_jacobian(x).T @ lam - z_lower + z_upper
    fl, fu = np.isfinite(lo), np.isfinite(hi)
    comp_l = (x[fl] - lo[fl]) * z_lower[fl]
    comp_u = (hi[fu] - x[fu]) * z_upper[fu]
    xnorm = float(np.max(np.abs(x))) if x.size else 0.0
    dnorm = max([float(np.max(np.abs(a))) for a in (lam, z_lower, z_upper) if a.size] or [0.0])
    primal = float(np.max(np.abs(c))) if c.size else 0.0
    dual = float(np.max(np.abs(rd))) if rd.size else 0.0
    comp_abs = max([float(np.max(np.abs(a))) for a in (comp_l, comp_u) if a.size] or [0.0])
    return Residuals(
        feasibility=primal / (1.0 + xnorm),
        stationarity=dual / (1.0 + dnorm),
        complementarity=float(np.sum(np.abs(comp_l)) + np.sum(np.abs(comp_u))) / (1.0 + xnorm),
        primal_abs=primal,
        dual_abs=dual,
        complementarity_abs=comp_abs,
    )


def solve_ipopt(
    problem: DispatchProblem,
    *,
    tol: float = 1e-10,
    max_iter: int = 500,
    x0: FloatArray | None = None,
    ipopt_options: Mapping[str, Any] | None = None,
    time_limit_s: float | None = None,
    lam_eq0: FloatArray | None = None,
    z_lower0: FloatArray | None = None,
    z_upper0: FloatArray | None = None,
) -> IpoptResult:
    """Solve ``problem`` with IPOPT through CasADi, from the same start as our method.

    Parameters
    ----------
    problem : DispatchProblem
        The dispatch problem (1)-(9); its bounds and initial point are used as they are.
    tol : float
        IPOPT's ``tol`` (its scaled overall NLP error). [-]
    max_iter : int
        IPOPT's iteration limit.
    x0 : array, optional
        Starting point (``problem.initial_point()`` by default).
    ipopt_options : mapping, optional
        Further IPOPT options (without the ``ipopt.`` prefix); they override the defaults here.
    time_limit_s : float, optional
        IPOPT's ``max_wall_time`` (the solve, not the CasADi setup). [s]
    lam_eq0, z_lower0, z_upper0 : array, optional
        A dual start (sign convention of :mod:`windcli.optimize.nlp`): with ``lam_eq0`` given,
        IPOPT starts from these multipliers (``warm_start_init_point = yes``).

    Returns
    -------
    IpoptResult

    Raises
    ------
    ImportError
        When CasADi is not installed (``pip install 'windcli[reference]'``).
    """
    try:
        import casadi as cs
    except ImportError as exc:
        raise ImportError(_INSTALL_HINT) from exc

    import numpy as np

    from windcli.optimize.ipm.interface import IPMOptions

    t0 = time.perf_counter()
    x_start = np.array(problem.initial_point() if x0 is None else x0, dtype=float)
    obj_scale = _objective_scale(problem, x_start)
    xs, fs, gs = build_casadi_nlp(problem)
    opts: dict[str, Any] = {
        "print_level": 0,
        "sb": "yes",  # no banner
        "tol": float(tol),
        "max_iter": int(max_iter),
        # see the module docstring, "Scaling and termination"
        "obj_scaling_factor": obj_scale,
        "mu_strategy": "adaptive",
        "mu_min": min(1e-11, 1e-6 * float(tol)),
        "bound_relax_factor": IPMOptions().bound_relax,  # the same bounds as ours
    }
    if time_limit_s is not None:
        opts["max_wall_time"] = float(time_limit_s)
    start: dict[str, Any] = {}
    if lam_eq0 is not None:
        # IPOPT's warm start: lam_x = z_upper - z_lower (module docstring), small bound push
        n = problem.n
        zl = np.zeros(n) if z_lower0 is None else np.asarray(z_lower0, dtype=float)
        zu = np.zeros(n) if z_upper0 is None else np.asarray(z_upper0, dtype=float)
        start = {"lam_g0": np.asarray(lam_eq0, dtype=float), "lam_x0": zu - zl}
        opts.update(
            {
                "warm_start_init_point": "yes",
                "warm_start_bound_push": 1e-9,
                "warm_start_mult_bound_push": 1e-9,
            }
        )
    opts.update(ipopt_options or {})
    solver = cs.nlpsol(
        "windcli_dispatch",
        "ipopt",
        {"x": xs, "f": fs, "g": gs},
        {"print_time": False, "ipopt": opts},
    )
    build_time = time.perf_counter() - t0

    t1 = time.perf_counter()
    sol = solver(x0=x_start, lbx=problem.x_lower, ubx=problem.x_upper, lbg=0.0, ubg=0.0, **start)
    solve_time = time.perf_counter() - t1

    stats = solver.stats()
    return_status = str(stats.get("return_status", "unknown"))
    status = STATUS_MAP.get(return_status, SolverStatus.NUMERICAL_FAILURE)
    x = np.asarray(sol["x"], dtype=float).ravel()
    lam_eq = np.asarray(sol["lam_g"], dtype=float).ravel()  # same sign as ours (docstring)
    lam_x = np.asarray(sol["lam_x"], dtype=float).ravel()
    z_lower = np.maximum(-lam_x, 0.0)
    z_upper = np.maximum(lam_x, 0.0)
    its = stats.get("iterations", {})
    extra = {
        "t_wall_total_s": float(stats.get("t_wall_total", np.nan)),
        "ipopt_inf_pr": float(its["inf_pr"][-1]) if its.get("inf_pr") else np.nan,
        "ipopt_inf_du": float(its["inf_du"][-1]) if its.get("inf_du") else np.nan,
    }
    message = f"{TERMINATION_MESSAGES[status]} (IPOPT: {return_status})"
    if return_status in ("Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded"):
        message = f"The time limit of {time_limit_s:g} s was reached (IPOPT: {return_status})."
    return IpoptResult(
        status=status,
        message=message,
        return_status=return_status,
        x=x,
        objective=float(np.asarray(sol["f"]).item()),
        lam_eq=lam_eq,
        lam_ineq=np.zeros(0),
        z_lower=z_lower,
        z_upper=z_upper,
        iterations=int(stats.get("iter_count", 0)),
        residuals=_residuals(problem, x, lam_eq, z_lower, z_upper),
        build_time_s=build_time,
        solve_time_s=solve_time,
        objective_scale=obj_scale,
        stats=extra,
    )


class IPOPTSolver(SolverBase):
    name = SOLVER_NAME
    description = "IPOPT through CasADi, an independent reference (optional: windcli[reference])"
    honours = frozenset({"tol", "max_iter", "time_limit_s", "warm_start"})
    extras = MappingProxyType(
        {"ipopt_options": "further IPOPT options (a mapping, without the 'ipopt.' prefix)"}
    )
    install_hint = _INSTALL_HINT
    module = "windcli/dispatch/solvers/ipopt.py"
    default_max_iter = 500

    def is_installed(self) -> bool:
        return importlib.util.find_spec("casadi") is not None

    def applies_to(self, problem: DispatchLike) -> str | None:
        # build_casadi_nlp writes the infinite bus's equations (docs/control-modes.md)
        if problem.park.has_thevenin:
            return "an infinite bus (no [grid] s_sc_mva): use ipm or scp with a Thevenin grid"
        return None

    def check_extras(self, options: SolveOptions) -> None:
        given = options.extra("ipopt_options")
        if given is not None and not isinstance(given, Mapping):
            raise InputError(f"solver {self.name}", "ipopt_options", given, "a mapping")
        ours = {"tol", "max_iter", "max_wall_time"}
        clash = sorted(ours & set(given or {}))
        if clash:
            raise InputError(
                f"solver {self.name}",
                f"ipopt_options[{clash[0]!r}]",
                given[clash[0]],  # type: ignore[index]
                "the solver-neutral option instead (tol, max_iter, time_limit_s)",
            )

    def solve(self, problem: DispatchLike, options: SolveOptions) -> SolverOutcome:
        ws = options.warm_start
        try:
            res = solve_ipopt(
                paper_problem(self.name, problem),
                tol=options.tol,
                max_iter=self.max_iter(options),
                x0=None if ws is None else ws.x,
                ipopt_options=options.extra("ipopt_options"),
                time_limit_s=options.time_limit_s,
                lam_eq0=None if ws is None else ws.lam_eq,
                z_lower0=None if ws is None else ws.z_lower,
                z_upper0=None if ws is None else ws.z_upper,
            )
        except ImportError as exc:
            return SolverOutcome(
                SolverStatus.NOT_INSTALLED, str(exc), None, float("nan"), 0, 0.0, name=self.name
            )
        extra: dict[str, Any] = {"return_status": res.return_status}
        if ws is not None:
            extra["warm_start"] = "primal-dual" if ws.has_duals else "primal"
        return outcome_of(res, self.name, setup_time_s=res.build_time_s, extra=extra)


SOLVER = IPOPTSolver()

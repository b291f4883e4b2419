"""What the interior point drivers take and give back, shared by the serial method
(:mod:`windcli.optimize.ipm.serial`), the batched one (:mod:`windcli.optimize.ipm.batched`), the
warm start's active-set phase and the polish: the options, the batched problem's protocol, the
results and the warm start. A module of records only (it imports no driver), so that every
part of the method can import them without an import cycle. References: those of
:mod:`windcli.optimize.ipm.serial`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from windcli.core.status import SolverStatus
from windcli.core.types import BoolArray, FloatArray, IntArray, Triplets
from windcli.optimize.records import IterationRecord, Residuals


@dataclass(frozen=True)
class IPMOptions:
    """Tuning of :func:`solve_ipm`. Defaults suit the dispatch problem; all are documented."""

    tol: float = 1e-10  #: relative feasibility, stationarity and complementarity tolerance
    max_iter: int = 150  #: iteration limit
    bound_push: float = 1e-2  #: kappa_1 of [WB06, (3.6)]: push x0 into the interior
    bound_frac: float = 1e-2  #: kappa_2 of [WB06, (3.6)]
    bound_relax: float = 1e-12  #: relative relaxation of the bounds (floating-point safety)
    z_init: float = 1.0  #: initial bound and slack duals (scaled units)
    tau_min: float = 0.99  #: fraction-to-boundary parameter floor
    sigma_min: float = 0.0  #: centring parameter safeguards
    sigma_max: float = 1.0
    mu_min_factor: float = 1e-5  #: barrier target floor, as a fraction of the tolerance
    max_boosts: int = 4  #: retries of an iteration with stronger regularisation
    delta_c: float = 1e-9  #: dual regularisation (quasi-definiteness), removed by refinement
    delta_w_init: float = 1e-4  #: first primal regularisation tried when the inertia is wrong
    delta_w_max: float = 1e40
    armijo_eta: float = 1e-4  #: sufficient decrease of the merit function
    backtrack: float = 0.5  #: step reduction factor in the line search
    max_backtracks: int = 40
    refine_steps: int = 3  #: iterative refinement steps on the unregularised system
    scale: bool = True  #: automatic objective and constraint scaling
    kappa_sigma: float = 1e10  #: keeps duals within [mu/(k s), k mu/s] [WB06, (16)]
    restoration: bool = True  #: feasibility phase when the line search fails [WB06, sec. 3.3]
    max_restorations: int = 3  #: restoration phases per solve
    restoration_kappa: float = 0.9  #: leave restoration once theta <= kappa theta_R [WB06]
    #: the same for the second and later restorations of a run: the main method failed again
    #: after a restoration, so the next one goes (nearly) all the way to feasibility
    restoration_kappa_repeat: float = 1e-4
    restoration_tol: float = 1e-8  #: KKT tolerance of the feasibility problem
    #: a restoration that converges at a scaled l1 infeasibility at most this is taken as
    #: having found the feasible region, and the main method resumes there (at most
    #: max_restorations times), instead of "locally infeasible": the feasibility problem's
    #: tolerance stops it near 1e-8, short of the main tolerance (seen: a paper-park step
    #: declared infeasible at l1 1.5e-8 that the batched IPM solved to KKT 2e-11)
    restoration_feasible_l1: float = 1e-6
    warm_bound_push: float = 1e-9  #: push of a warm-start x into the bounds (relative)
    warm_mult_push: float = 1e-9  #: floor of warm-start bound duals (scaled)
    warm_mu_factor: float = 1e-3  #: warm-start mu = this times the warm point's KKT error
    warm_max_iter: int = 40  #: iterations allowed to a warm start before the cold restart
    #: a warm start first tries the active-set phase (module active_set: Newton's method on the
    #: KKT conditions with the bounds the warm start says are active held fixed); off: the
    #: interior point warm start alone (before the phase existed, bit for bit)
    warm_active_set: bool = True
    #: Newton steps allowed to the active-set phase (one KKT factorisation each, two where a
    #: wrong inertia is corrected; docs/ipm.md: 10 against 8, 12 and 16 measured)
    warm_active_set_max_iter: int = 10
    #: what follows an active-set phase that is not accepted: "interior_point" (the interior
    #: point warm start, then its cold restart) or "cold" (the cold solve at once: fewer
    #: iterations on the sweep series, more on the random walk of bench_warmstart.py, whose
    #: 40-turbine cold runs need 50 iterations; docs/ipm.md; the sweep uses "cold")
    warm_active_set_fallback: str = "interior_point"
    monotone: bool = False  #: monotone (Fiacco-McCormick) barrier updates from the start
    #: the nonconvex rule (docs/ipm.md "Far below Pmin"): the predictor-corrector gives way to
    #: the monotone mode at the first inertia correction (rules.enters_monotone), and the
    #: monotone mode's barrier error scales the stationarity by the mean multiplier [WB06, (5)]
    #: (rules.barrier_stationarity). Both drivers have it (tests/optimize/test_batch_ipm.py);
    #: off by default, so that a sweep's steps (the batched driver, and the serial one for the
    #: steps it hands back) stay as they were; the ``ipm`` solver turns it on for the single
    #: dispatch of large parks (dispatch/solvers/ipm.py)
    nonconvex_monotone: bool = False
    #: KKT systems of at most this many rows (n + m) are factorised dense (docs/ipm.md)
    dense_threshold: int = 100
    #: the serial sparse path's factorisation (above dense_threshold): "ldl" (the batched
    #: driver's L D L^T on one block, optimize/ipm/serial_ldl.py: 0.76x SuperLU's solve time on
    #: the ROWP with its compiled kernel, docs/ipm.md "The array") or "superlu". "ldl" with or
    #: without the kernel (the same bits either way; without it 2x SuperLU's time)
    sparse_kkt: str = "ldl"
    #: after an optimal stop, one Newton step with the active bounds held (optimize/ipm/polish.py,
    #: docs/ipm.md "Polishing"): the optimum to round-off rather than to tol
    polish: bool = True
    stall_window: int = 10  #: restoration when theta fell < 10 % over this many iterations
    stall_feasibility: float = 1e-4  #: ... while the relative infeasibility is above this
    stall_feasibility_repeat: float = 1e-6  #: the same once a restoration has run
    stall_multiplier: float = 1e3  #: ... and the largest scaled multiplier is above this
    #: lower delta_c where the refined Newton step misses its own linearisation
    #: (rules.step_misses_linearisation; docs/ipm.md, "Rating rows with the machine
    #: capability"): the iteration again with a hundredth of it, down to delta_c_min, on
    #: problems with general inequalities while mu > lower_delta_c_mu (serial.py,
    #: _lower_delta_c); off: delta_c fixed for the run, as before
    lower_delta_c: bool = True
    lower_delta_c_mu: float = 1e-4
    #: delta_c's floor there (measured on the chart's 12 range solves: 1e-11, 1e-12, 1e-13,
    #: 1e-14 gave 9, 10, 11, 10 of 12 optimal)
    delta_c_min: float = 1e-13

    def __post_init__(self) -> None:
        if self.warm_active_set_fallback not in ("interior_point", "cold"):
            raise ValueError(
                "IPMOptions.warm_active_set_fallback must be 'interior_point' or 'cold', not "
                f"{self.warm_active_set_fallback!r}"
            )


DEFAULT_OPTIONS = IPMOptions()  # frozen: one instance serves every call without options


@dataclass(frozen=True)
class IPMResult:
    """Outcome of :func:`solve_ipm`. Multipliers follow the sign convention of
    :mod:`windcli.optimize.nlp` and are unscaled."""

    status: SolverStatus
    message: str
    x: FloatArray
    objective: float
    lam_eq: FloatArray
    lam_ineq: FloatArray
    z_lower: FloatArray
    z_upper: FloatArray
    iterations: int
    residuals: Residuals
    history: tuple[IterationRecord, ...]
    solve_time_s: float
    objective_scale: float = 1.0
    stats: dict[str, float] = field(default_factory=dict)
    #: "cold" (no warm start given), "active_set" (the warm start's active-set phase converged:
    #: ``iterations`` are its Newton steps, its ``history`` rows have phase "active_set"),
    #: "used" (the interior point warm start converged) or "restarted" (it failed or ran out of
    #: ``warm_max_iter``, or the active-set phase was not accepted with
    #: ``warm_active_set_fallback="cold"``; the result is the cold solve's)
    warm_start: str = "cold"
    #: iterations spent in warm attempts that were abandoned: the active-set phase's Newton
    #: steps when it was not accepted, plus the interior point warm attempt's when ``restarted``
    #: (not included in ``iterations``)
    warm_iterations_discarded: int = 0
    #: iterations spent in restoration (feasibility) phases, included in ``iterations``
    restoration_iterations: int = 0
    #: l1 norm of the scaled constraint violation at ``x`` (``locally_infeasible``: the least
    #: infeasibility found; its bound multipliers are then those of the feasibility problem)
    infeasibility_l1: float = 0.0
    #: row scaling of the equalities used (multiply c(x) by it to get the scaled violation)
    eq_scale: FloatArray | None = None

    @property
    def success(self) -> bool:
        return self.status.success

    def warm(self) -> WarmStart:
        """This result as a warm start for a neighbouring problem."""
        return WarmStart(
            x=self.x,
            lam_eq=self.lam_eq,
            z_lower=self.z_lower,
            z_upper=self.z_upper,
            lam_ineq=self.lam_ineq,
        )


@dataclass(frozen=True)
class WarmStart:
    """A previous primal-dual solution to start :func:`solve_ipm` from (unscaled, the sign
    convention of :mod:`windcli.optimize.nlp`). ``IPMResult.warm()`` makes one."""

    x: FloatArray
    lam_eq: FloatArray
    z_lower: FloatArray
    z_upper: FloatArray
    lam_ineq: FloatArray | None = None


class BatchNonlinearProgram(Protocol):
    """B problems of identical structure, evaluated for a subset of blocks at once.

    Every evaluation takes ``x`` of shape (k, n) and ``blocks`` (k,), the indices of the blocks
    that x belongs to. The Jacobian and the Hessian are returned as data arrays (k, nnz) on
    fixed patterns: ``jacobian_pattern`` and ``hessian_pattern`` give the (row, column) of each
    data entry (the Hessian's pattern is the full symmetric one, not a triangle). The Hessian
    is that of ``obj_factor * f + lam^T c`` (sign convention of :mod:`windcli.optimize.nlp`).
    """

    @property
    def n(self) -> int: ...

    @property
    def m(self) -> int: ...

    @property
    def batch_size(self) -> int: ...

    @property
    def x_lower(self) -> FloatArray: ...  # (B, n)

    @property
    def x_upper(self) -> FloatArray: ...  # (B, n)

    @property
    def jacobian_pattern(self) -> Triplets: ...

    @property
    def hessian_pattern(self) -> Triplets: ...

    def initial_point(self) -> FloatArray: ...  # (B, n)

    def objective(self, x: FloatArray, blocks: IntArray) -> FloatArray: ...  # (k,)

    def gradient(self, x: FloatArray, blocks: IntArray) -> FloatArray: ...  # (k, n)

    def eq_constraints(self, x: FloatArray, blocks: IntArray) -> FloatArray: ...  # (k, m)

    def eq_jacobian(self, x: FloatArray, blocks: IntArray) -> FloatArray: ...  # (k, nnz_J)

    def lagrangian_hessian(
        self, x: FloatArray, blocks: IntArray, obj_factor: FloatArray, lam_eq: FloatArray
    ) -> FloatArray: ...  # (k, nnz_H)


@dataclass(frozen=True)
class BatchIPMResult:
    """Outcome of :func:`solve_batch_ipm`, one row per block. Multipliers unscaled, in the sign
    convention of :mod:`windcli.optimize.nlp`; residuals as :class:`Residuals` has them."""

    status: tuple[SolverStatus, ...]
    message: tuple[str, ...]
    x: FloatArray  #: (B, n)
    objective: FloatArray  #: (B,)
    lam_eq: FloatArray  #: (B, m)
    z_lower: FloatArray  #: (B, n)
    z_upper: FloatArray  #: (B, n)
    iterations: IntArray  #: (B,)
    feasibility: FloatArray  #: (B,) relative, scaled (the stopping test's)
    stationarity: FloatArray
    complementarity: FloatArray
    primal_abs: FloatArray  #: (B,) max |c_i(x)|, unscaled
    dual_abs: FloatArray  #: (B,) ||grad L||_inf, unscaled
    complementarity_abs: FloatArray  #: (B,) max slack * dual, unscaled
    #: (B,) True where the block stopped where the serial method would start its restoration
    restoration_needed: BoolArray
    objective_scale: FloatArray  #: (B,)
    eq_scale: FloatArray  #: (B, m)
    solve_time_s: float  #: the whole batch [s]
    #: factorisations (inertia tests on the null-space path), each covering many blocks
    factorisations: int
    #: (B,) True where the optimal point was polished (optimize/ipm/polish.py)
    polished: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def batch_size(self) -> int:
        return len(self.status)

    def residuals(self, b: int) -> Residuals:
        return Residuals(
            feasibility=float(self.feasibility[b]),
            stationarity=float(self.stationarity[b]),
            complementarity=float(self.complementarity[b]),
            primal_abs=float(self.primal_abs[b]),
            dual_abs=float(self.dual_abs[b]),
            complementarity_abs=float(self.complementarity_abs[b]),
        )

"""Eqs. (1)-(9) for many steps at once: one park, B requests and availabilities.

:class:`BatchDispatchProblem` is the problem of :mod:`windcli.dispatch.problem` (same variable
layout, same equations, same sparsity patterns, same initial point) for B steps stacked along a
leading axis; it implements :class:`~windcli.optimize.ipm.batched.BatchNonlinearProgram`, and its
evaluations are vectorised over blocks and terms (windcli/network/batch_forms.py). Only the
request (P_total, Q_total of eq. (1)) and the bounds (6)-(7) differ between blocks; the weights
are one for the batch.

:func:`solve_dispatch_batch` is the entry a sweep calls: the steps in chunks of ``max_batch``,
each solved by the batched interior point method (windcli/optimize/ipm/batched.py), each step's
outcome the :class:`~windcli.dispatch.solvers.base.SolverOutcome` the registry's ``ipm`` returns
for it alone. A block the batched method hands back (it would need the restoration phase, which
is not batched) is solved again by the registry's serial ``ipm``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.types import ComplexArray, FloatArray, IntArray
from windcli.dispatch.problem import PreparedPark, Request, Weights
from windcli.dispatch.solvers.base import SolveOptions, SolverOutcome
from windcli.network import batch_forms as bf
from windcli.network.forms import Pattern
from windcli.resource.availability import Availability

#: steps solved together at most (memory: a few hundred kB per block on 40 turbines)
DEFAULT_MAX_BATCH = 512


def _pattern_rows_cols(p: Pattern) -> tuple[IntArray, IntArray]:
    rows = np.repeat(np.arange(p.shape[0]), np.diff(p.indptr)).astype(np.int64)
    return rows, np.asarray(p.indices, dtype=np.int64)


def _slot_sum(p: Pattern) -> sp.csr_matrix:
    """(nnz, n_triplets) 0/1 matrix summing triplet values into the pattern's data slots."""
    nt = p.slot.size
    return sp.csr_matrix((np.ones(nt), (p.slot, np.arange(nt))), shape=(p.nnz, nt))


def _hessian_sum(pp: PreparedPark) -> sp.csr_matrix:
    """:func:`_slot_sum` of the Hessian pattern, its columns moved onto the distinct values
    :func:`windcli.network.batch_forms.hessian_parts` gives ([Re t, Q_a, Q_b, C] of the power
    form, then of the loss form, then the objective's diagonal): each triplet of
    :func:`~windcli.network.batch_forms.hessian_values` ([-tr, tr, tr, -tr], [Q_a, Q_b, -Q_a,
    -Q_b], [2C, C, C, 0], the entries where a == b zero but 2C's; H_av used twice) is one of
    them times -1, 1 or 2 in the matrix, or left out where it is zero. Each row keeps its
    entries in their order, the factors are exact (a sign, a power of two) and a zero left out
    adds nothing to a sum that starts at +0, so the sums are those of the stacked triplets bit
    for bit (tests/test_batch_dispatch.py), from a third of the values and without stacking
    the twelve triplet blocks."""
    h = _slot_sum(pp._hess).tocoo()  # entries in CSR order
    keep = pp._h_keep
    nk = int(np.count_nonzero(keep))
    n_obj = h.shape[1] - 4 * nk
    forms = (pp.sbus, pp.loss)
    sizes = [f.a.size for f in forms]
    starts = np.cumsum([0, *(4 * e for e in sizes)])
    n_parts = int(starts[-1])

    def block(
        part: list[int], coef: list[float], diag_only: list[bool | None]
    ) -> tuple[IntArray, FloatArray]:
        """Part column and factor of the 4 pieces of every form's triplets (hessian_values'
        order, then the kept ones): part index q, factor, and which entries are not zero
        (True: where a == b only, False: where a != b only, None: none)."""
        cols, vals = [], []
        for f, e, o in zip(forms, sizes, starts[:-1].tolist(), strict=True):
            term = np.arange(e)
            for q, c, d in zip(part, coef, diag_only, strict=True):
                on = np.zeros(e, dtype=bool) if d is None else (f.diag if d else ~f.diag)
                cols.append(np.where(on, o + q * e + term, -1))
                vals.append(np.full(e, c))
        return np.concatenate(cols)[keep], np.concatenate(vals)[keep]

    aa = block([0, 0, 0, 0], [-1.0, 1.0, 1.0, -1.0], [False] * 4)
    av = block([1, 2, 1, 2], [1.0, 1.0, -1.0, -1.0], [False] * 4)
    vv = block([3, 3, 3, 3], [2.0, 1.0, 1.0, 0.0], [True, False, False, None])
    cols = np.concatenate([aa[0], av[0], av[0], vv[0], n_parts + np.arange(n_obj)])
    coef = np.concatenate([aa[1], av[1], av[1], vv[1], np.ones(n_obj)])
    new = cols[h.col]
    kept = new >= 0
    counts = np.bincount(h.row[kept], minlength=h.shape[0])
    return sp.csr_matrix(
        (h.data[kept] * coef[h.col[kept]], new[kept], np.concatenate([[0], np.cumsum(counts)])),
        shape=(h.shape[0], n_parts + n_obj),
    )


def _jacobian_sum(pp: PreparedPark) -> sp.csr_matrix:
    """:func:`_slot_sum` of the Jacobian pattern, its columns moved onto the distinct values
    :func:`windcli.network.batch_forms.jacobian_parts` gives, as real rows: [Re jT, Im jT,
    Re T/|V_a|, Im T/|V_a|, Re T/|V_b|, Im T/|V_b|] of the power form, [Re jT, Re T/|V_a|,
    Re T/|V_b|] of the loss form, then a row of ones that the constant entries multiply.
    Each triplet of ``eq_jacobian``'s former stack ([Re d_theta, Re d_vm, Im d_theta,
    Im d_vm] of the kept power-form terms, [-Re d_theta, -Re d_vm] of the loss form's, the
    constants) is one of them times +-1 (the constant: 1 times it), exact factors, in the
    same order in every row: the same sums bit for bit (tests/test_batch_dispatch.py), from
    fewer values and no stack."""
    h = _slot_sum(pp._jac).tocoo()  # entries in CSR order
    ns, nl = pp.sbus.a.size, pp.loss.a.size
    s_idx = np.flatnonzero(pp._s_keep)  # into [first half (a side), second half (b side)]
    l_idx = np.flatnonzero(pp._l_keep)
    s_term, s_second = s_idx % ns, s_idx >= ns
    l_term, l_second = l_idx % nl, l_idx >= nl
    sign_s = np.where(s_second, -1.0, 1.0)  # -j T = -(j T)
    one = np.ones(s_idx.size)
    # rows of the values: power form 6 ns, loss form 3 nl, the ones row
    jr, ji, ar_, ai_, br, bi = (q * ns for q in range(6))
    lo_ = 6 * ns
    l_jr, l_ar, l_br = lo_, lo_ + nl, lo_ + 2 * nl
    ones_row = lo_ + 3 * nl
    const = pp._jac_const
    cols = np.concatenate(
        [
            jr + s_term,
            np.where(s_second, br, ar_) + s_term,
            ji + s_term,
            np.where(s_second, bi, ai_) + s_term,
            l_jr + l_term,
            np.where(l_second, l_br, l_ar) + l_term,
            np.full(const.size, ones_row),
        ]
    )
    coef = np.concatenate(
        [
            sign_s,
            one,
            sign_s,
            one,
            np.where(l_second, 1.0, -1.0),  # -Re(j T) on the a side, -Re(-j T) on the b side
            -np.ones(l_idx.size),
            const,
        ]
    )
    return sp.csr_matrix(
        (
            h.data * coef[h.col],
            cols[h.col],
            np.concatenate([[0], np.cumsum(np.bincount(h.row, minlength=h.shape[0]))]),
        ),
        shape=(h.shape[0], ones_row + 1),
    )


class BatchDispatchProblem:
    """Eqs. (1)-(9) of ``prepared``'s park for B steps; implements
    :class:`~windcli.optimize.ipm.batched.BatchNonlinearProgram`.

    Parameters
    ----------
    prepared : PreparedPark
    weights : Weights
        p1, p2, p3 of eq. (1), one for the batch.
    p_total_mw, q_total_mvar : array, shape (B,)
        The requests [MW, MVAr].
    p_max_mw, p_min_mw, q_min_mvar, q_max_mvar : array, shape (B, n_turbine)
        Bounds (6)-(7) of each step and turbine [MW, MVAr] (an Availability's fields).
    """

    def __init__(
        self,
        prepared: PreparedPark,
        weights: Weights,
        p_total_mw: FloatArray,
        q_total_mvar: FloatArray,
        p_max_mw: FloatArray,
        p_min_mw: FloatArray,
        q_min_mvar: FloatArray,
        q_max_mvar: FloatArray,
    ) -> None:
        pp = self.prepared = prepared
        park = pp.park
        base = park.s_mva
        ng = park.n_turbine
        self.weights = weights
        self.p_total_pu = np.asarray(p_total_mw, dtype=float).reshape(-1) / base
        self.q_total_pu = np.asarray(q_total_mvar, dtype=float).reshape(-1) / base
        nb_ = self.p_total_pu.size
        self._b = nb_

        def per_turbine(a: FloatArray, what: str) -> FloatArray:
            arr = np.asarray(a, dtype=float)
            if arr.shape != (nb_, ng):
                raise ValueError(f"{what}: expected shape {(nb_, ng)}, got {arr.shape}")
            return arr / base

        self.p_max_pu = per_turbine(p_max_mw, "p_max_mw")
        self.p_min_pu = per_turbine(p_min_mw, "p_min_mw")
        self.q_min_pu = per_turbine(q_min_mvar, "q_min_mvar")
        self.q_max_pu = per_turbine(q_max_mvar, "q_max_mvar")
        lay = self.layout = pp.layout
        lo = np.tile(pp.x_lower_network, (nb_, 1))
        hi = np.tile(pp.x_upper_network, (nb_, 1))
        lo[:, lay.pg], hi[:, lay.pg] = self.p_min_pu, self.p_max_pu  # (6)
        lo[:, lay.qg], hi[:, lay.qg] = self.q_min_pu, self.q_max_pu  # (7)
        self._lo, self._hi = lo, hi
        # the prepared park's forms and patterns (shared, read only)
        self.net, self.free, self.slack, self.order = pp.net, pp.free, pp.slack, pp.order
        self._nbus = pp.net.n_bus
        self._s_rows = bf.row_sum_matrix(pp.sbus)
        self._l_rows = bf.row_sum_matrix(pp.loss)
        self._loss_pairs = bf.shared_pairs(pp.sbus, pp.loss)
        self._cg = sp.csr_matrix(pp.cg)
        self._jac_sum = _jacobian_sum(pp)
        self._hess_sum = _hessian_sum(pp)
        self._jac_pattern = _pattern_rows_cols(pp._jac)
        self._hess_pattern = _pattern_rows_cols(pp._hess)
        hdiag = np.zeros(lay.n)
        hdiag[lay.pd] = 2.0 * weights.p1
        hdiag[lay.qd] = 2.0 * weights.p2
        hdiag[lay.loss] = 2.0 * weights.p3
        self._obj_hess = hdiag[lay.pd :]
        self._x0: FloatArray | None = None
        # the voltage forms' terms at the last point evaluated (see _terms)
        self._at: (
            tuple[FloatArray, IntArray, FloatArray, FloatArray, ComplexArray, ComplexArray] | None
        ) = None

    # ---- BatchNonlinearProgram protocol
    @property
    def n(self) -> int:
        return self.layout.n

    @property
    def m(self) -> int:
        return 2 * self._nbus + self.prepared.lines.size

    @property
    def batch_size(self) -> int:
        return self._b

    @property
    def x_lower(self) -> FloatArray:
        return self._lo

    @property
    def x_upper(self) -> FloatArray:
        return self._hi

    @property
    def basis_columns(self) -> IntArray:
        """The network state (angles, voltages, P_d, Q_d, losses): m columns of the Jacobian
        that form a square, nonsingular matrix (the power-flow Jacobian with identity blocks
        for P_d, Q_d and the losses) wherever the power flow is solvable; the batched method's
        null-space path for small parks uses them."""
        lay = self.layout
        return np.concatenate(
            [np.arange(lay.va.start, lay.vm.stop), np.arange(lay.pd, lay.n)]
        ).astype(np.int64)

    @property
    def jacobian_pattern(self) -> tuple[IntArray, IntArray]:
        return self._jac_pattern

    @property
    def hessian_pattern(self) -> tuple[IntArray, IntArray]:
        return self._hess_pattern

    def _terms(
        self, x: FloatArray, blocks: IntArray
    ) -> tuple[FloatArray, FloatArray, ComplexArray, ComplexArray]:
        """|V|, angles and the terms of the power and loss forms at ``x`` (the blocks'
        points): those of the last call when ``x`` and ``blocks`` are the same bits. The IPM
        evaluates the Jacobian at the point whose constraints it has just evaluated, and the
        Hessian where it has just taken the Jacobian; the complex exponentials of the terms
        are then computed once, not two or three times (the same values: the same arithmetic
        on the same inputs)."""
        at = self._at
        if (
            at is not None
            and at[0].shape == x.shape
            and np.array_equal(at[1], blocks)
            and np.array_equal(at[0].view(np.int64), np.ascontiguousarray(x).view(np.int64))
        ):
            return at[2], at[3], at[4], at[5]
        vm, va = self._polar(x)
        if self._loss_pairs is not None:  # the same bits, the phasors once (batch_forms.py)
            ts, tl = bf.terms_shared(
                self.prepared.sbus, self.prepared.loss, self._loss_pairs, vm, va
            )
        else:
            ts = bf.terms(self.prepared.sbus, vm, va)
            tl = bf.terms(self.prepared.loss, vm, va)
        self._at = (np.array(x), np.array(blocks), vm, va, ts, tl)
        return vm, va, ts, tl

    def _polar(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        lay, park = self.layout, self.prepared.park
        k = x.shape[0]
        vm = np.empty((k, self._nbus))
        va = np.empty((k, self._nbus))
        vm[:, self.free], va[:, self.free] = x[:, lay.vm], x[:, lay.va]
        vm[:, self.slack], va[:, self.slack] = park.grid_v_pu, park.grid_theta_rad
        return vm, va

    @classmethod
    def from_steps(
        cls,
        prepared: PreparedPark,
        weights: Weights,
        requests: Sequence[Request],
        availabilities: Sequence[Availability],
    ) -> BatchDispatchProblem:
        """The batch of one (request, availability) pair per step, as the serial problems
        ``prepared.problem(request, weights, *availability bounds)`` take them."""
        return cls(
            prepared,
            weights,
            np.array([r.p_mw for r in requests], dtype=float),
            np.array([r.q_mvar for r in requests], dtype=float),
            np.stack([a.p_max_mw for a in availabilities]),
            np.stack([a.p_min_mw for a in availabilities]),
            np.stack([a.q_min_mvar for a in availabilities]),
            np.stack([a.q_max_mvar for a in availabilities]),
        )

    def initial_point(self) -> FloatArray:
        """The serial problem's initial point for every block: turbines mid-range in P and Q,
        the network from a (batched) Newton power flow there, flat where it does not converge.
        Computed once per problem (a copy each call): :func:`solve_dispatch_batch_starts`
        hands it to the batched checks."""
        if self._x0 is None:
            pg = 0.5 * (self.p_min_pu + self.p_max_pu)
            qg = 0.5 * (self.q_min_pu + self.q_max_pu)
            self._x0 = self.state_from_injections(pg, qg)
        return self._x0.copy()

    def state_from_injections(self, pg: FloatArray, qg: FloatArray) -> FloatArray:
        """Points of the equalities (2)-(5) with injections pg, qg (B, n_turbine) [pu], as
        :meth:`DispatchProblem.state_from_injections` per block."""
        lay = self.layout
        k = pg.shape[0]
        x = np.zeros((k, lay.n))
        x[:, lay.pg], x[:, lay.qg] = pg, qg
        # s_spec per bus of the network (the Thevenin source, if any, injects nothing)
        s_spec = np.asarray((self.prepared.cg @ (pg + 1j * qg).T).T)  # rows in equation order
        s_bus = np.zeros((k, self._nbus), dtype=complex)
        s_bus[:, self.order] = s_spec
        vm, va, conv = batch_power_flow(self.prepared, s_bus)
        x[:, lay.va] = np.where(conv[:, None], va[:, self.free], 0.0)
        x[:, lay.vm] = np.where(conv[:, None], vm[:, self.free], 1.0)
        vm, va = self._polar(x)
        s = bf.value(self.prepared.sbus, self._s_rows, vm, va)
        x[:, lay.pd] = -s[:, self.slack].real
        x[:, lay.qd] = -s[:, self.slack].imag
        x[:, lay.loss] = bf.value(self.prepared.loss, self._l_rows, vm, va).real
        return x

    def objective(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        """Eq. (1) per block [pu^2]."""
        lay, w = self.layout, self.weights
        dp = x[:, lay.pd] - self.p_total_pu[blocks]
        dq = x[:, lay.qd] - self.q_total_pu[blocks]
        loss = x[:, lay.loss]
        return np.asarray(w.p1 * dp**2 + w.p2 * dq**2 + w.p3 * np.sum(loss * loss, axis=1))

    def gradient(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        lay, w = self.layout, self.weights
        g = np.zeros_like(x)
        g[:, lay.pd] = 2.0 * w.p1 * (x[:, lay.pd] - self.p_total_pu[blocks])
        g[:, lay.qd] = 2.0 * w.p2 * (x[:, lay.qd] - self.q_total_pu[blocks])
        g[:, lay.loss] = 2.0 * w.p3 * x[:, lay.loss]
        return g

    def eq_constraints(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        """Power balances (2)-(5), delivered-power and line-loss definitions, per block."""
        lay = self.layout
        vm, va, ts, tl = self._terms(x, blocks)
        s = bf.value(self.prepared.sbus, self._s_rows, vm, va, ts)[:, self.order]
        gp = s.real - np.asarray(self._cg @ x[:, lay.pg].T).T
        gq = s.imag - np.asarray(self._cg @ x[:, lay.qg].T).T
        gp[:, -1] += x[:, lay.pd]
        gq[:, -1] += x[:, lay.qd]
        gl = x[:, lay.loss] - bf.value(self.prepared.loss, self._l_rows, vm, va, tl).real
        return np.hstack([gp, gq, gl])

    def eq_jacobian(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        """Data (k, nnz) of the Jacobian on the prepared park's pattern."""
        pp = self.prepared
        vm, va, ts, tl = self._terms(x, blocks)
        sj, sa, sb = bf.jacobian_parts(pp.sbus, vm, va, ts)
        lj, la, lb = bf.jacobian_parts(pp.loss, vm, va, tl)
        k = x.shape[0]
        # the distinct values, one row each (k last): _jacobian_sum picks, signs and sums them
        parts = (sj.real, sj.imag, sa.real, sa.imag, sb.real, sb.imag, lj.real, la.real, lb.real)
        vals = np.concatenate([*(a.T for a in parts), np.ones((1, k))])
        return np.asarray((self._jac_sum @ vals).T)

    def lagrangian_hessian(
        self, x: FloatArray, blocks: IntArray, obj_factor: FloatArray, lam_eq: FloatArray
    ) -> FloatArray:
        """Data (k, nnz) of the Hessian of obj_factor f + lam^T c on the prepared pattern."""
        pp = self.prepared
        nb = self._nbus
        vm, va, ts, tl = self._terms(x, blocks)
        k = x.shape[0]
        lam_p = np.empty((k, nb))
        lam_q = np.empty((k, nb))
        lam_p[:, self.order] = lam_eq[:, :nb]
        lam_q[:, self.order] = lam_eq[:, nb : 2 * nb]
        sp_ = bf.hessian_parts(pp.sbus, vm, va, lam_p - 1j * lam_q, ts)
        lp_ = bf.hessian_parts(pp.loss, vm, va, -lam_eq[:, 2 * nb :].astype(complex), tl)
        obj = obj_factor[:, None] * self._obj_hess[None, :]
        # the distinct values, one row each (k last): _hessian_sum picks, signs and sums them
        vals = np.concatenate([a.T for a in (*sp_, *lp_, obj)])
        return np.asarray((self._hess_sum @ vals).T)


def batch_power_flow(
    prepared: PreparedPark,
    s_bus: npt.NDArray[np.complex128],
    tol_pu: float = 1e-12,
    max_iter: int = 30,
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """Newton-Raphson power flows of ``prepared``'s network for k injections at once.

    The method of :meth:`windcli.network.powerflow.PowerFlowModel.solve` (flat start, the grid
    bus the slack, stop at ``tol_pu`` on the largest mismatch, at most ``max_iter``
    iterations), per block, by :func:`windcli.network.powerflow.solve_power_flow_batch`, which
    the batched checks' verifying power flow uses too: the blocks still running share one
    linear solve per iteration (batched dense LU for small parks, the static-order sparse LU
    above). Each block's point is the serial one to rounding, not to the bit (the LU
    differs): a step sensitive to round-off can then end at another optimum, as it can from
    the batch's own rounding (docs/scale.md). s_bus: (k, n_bus) net injections [pu]. Returns
    |V|, angle (k, n_bus) and the converged mask (k,).

    Until 2026-12-24 one SuperLU factorisation of the blocks' block-diagonal matrix per Newton
    iteration, in the serial solve's column order (the serial point's bits). Measured on 144
    random steps (tests/test_batch_dispatch.py's ``random_steps``, seed 5; median of 5): the
    paper park 26.6 -> 13.5 ms, 40 turbines 183 -> 114 ms per batch; the points are 1.2e-14 and
    2.6e-14 from the serial ones at most.
    """

    from windcli.network.powerflow import solve_power_flow_batch

    pf = solve_power_flow_batch(prepared.power_flow, s_bus, tol_pu=tol_pu, max_iter=max_iter)
    return pf.v_pu, pf.theta_rad, pf.converged


def solve_dispatch_batch(
    prepared: PreparedPark,
    weights: Weights,
    requests: Sequence[Request],
    availabilities: Sequence[Availability],
    options: SolveOptions | None = None,
    *,
    max_batch: int = DEFAULT_MAX_BATCH,
) -> list[SolverOutcome]:
    """Solve one dispatch per (request, availability) pair with the batched interior point
    method; each outcome is what the registry's ``ipm`` returns for that step alone.

    Parameters
    ----------
    prepared : PreparedPark
    weights : Weights
        One for all steps.
    requests, availabilities : sequences of equal length
    options : SolveOptions, optional
        ``tol`` and ``max_iter`` (per step), ``extras={"ipm_options": IPMOptions}`` as for the
        registry's ``ipm``; ``warm_start`` and ``time_limit_s`` are refused (every step is a
        cold start).
    max_batch : int
        Steps solved together at most (chunks of this size).

    Returns
    -------
    list of SolverOutcome
        In the order of the steps. ``solve_time_s`` is the chunk's wall time divided evenly
        among its steps; ``history`` is empty; ``name`` is ``"ipm"``. Steps the batch hands back
        (the restoration phase, not batched) are the serial ``ipm``'s outcome, with its own
        time and history.
    """
    return solve_dispatch_batch_starts(
        prepared, weights, requests, availabilities, options, max_batch=max_batch
    )[0]


def solve_dispatch_batch_starts(
    prepared: PreparedPark,
    weights: Weights,
    requests: Sequence[Request],
    availabilities: Sequence[Availability],
    options: SolveOptions | None = None,
    *,
    max_batch: int = DEFAULT_MAX_BATCH,
) -> tuple[list[SolverOutcome], FloatArray]:
    """:func:`solve_dispatch_batch`, and the steps' initial points (steps, n): each the serial
    problem's :meth:`~windcli.dispatch.problem.DispatchProblem.initial_point` to ~1e-14 (the
    batched power flow, :meth:`BatchDispatchProblem.initial_point`), the point the batched
    IPM started from; ``judge_batch(..., initial_points=...)`` takes its KKT check's scaling
    there instead of running another batched power flow (docs/ipm.md)."""
    from windcli.dispatch.solvers import get_solver
    from windcli.dispatch.solvers.base import OptionRefused
    from windcli.optimize.ipm.batched import solve_batch_ipm

    opts = options or SolveOptions()
    serial = get_solver("ipm")
    serial.check_options(opts)
    if opts.warm_start is not None:
        raise OptionRefused(
            "ipm (batched)",
            "warm_start",
            "a WarmStart",
            "not set: every step of a batch starts cold",
        )
    if len(requests) != len(availabilities):
        raise ValueError(
            f"requests and availabilities: {len(requests)} and {len(availabilities)} steps"
        )
    if max_batch < 1:
        raise ValueError(f"max_batch: expected >= 1, got {max_batch}")
    out: list[SolverOutcome] = []
    starts: list[FloatArray] = []
    for start in range(0, len(requests), max_batch):
        req = requests[start : start + max_batch]
        av = availabilities[start : start + max_batch]
        t0 = time.perf_counter()
        problem = BatchDispatchProblem.from_steps(prepared, weights, req, av)
        # the polish decided on the whole problem's size, as the single dispatch decides it
        sized = serial.ipm_options(opts, problem.n + problem.m)  # type: ignore[attr-defined]
        res = solve_batch_ipm(problem, sized)
        starts.append(problem.initial_point())
        per_step = (time.perf_counter() - t0) / len(req)
        for b in range(len(req)):
            if res.restoration_needed[b]:
                one = prepared.problem(
                    req[b],
                    weights,
                    av[b].p_max_mw,
                    av[b].p_min_mw,
                    av[b].q_min_mvar,
                    av[b].q_max_mvar,
                )
                alone = serial.solve(one, opts)
                # marked, so that a caller does not solve this step alone a second time
                out.append(dataclasses.replace(alone, extra={**alone.extra, "solved_alone": True}))
                continue
            out.append(
                SolverOutcome(
                    status=res.status[b],
                    message=res.message[b],
                    x=res.x[b].copy(),
                    objective=float(res.objective[b]),
                    iterations=int(res.iterations[b]),
                    solve_time_s=per_step,
                    name=serial.name,
                    lam_eq=res.lam_eq[b].copy(),
                    z_lower=res.z_lower[b].copy(),
                    z_upper=res.z_upper[b].copy(),
                    residuals=res.residuals(b),
                )
            )
    n = prepared.layout.n
    return out, np.concatenate(starts) if starts else np.zeros((0, n))

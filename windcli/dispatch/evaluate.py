"""The park's equations (1)-(5) at k points at once: the one batched evaluator.

:class:`ParkEquations` evaluates, for points ``x`` of shape (k, n) in the layout of
:class:`~windcli.dispatch.problem.Layout`, what :class:`~windcli.dispatch.problem.DispatchProblem`
evaluates at one: the equalities (2)-(5) with the delivered-power and loss definitions, their
Jacobian and the Hessian of the Lagrangian (as data on the prepared park's fixed patterns), the
objective (1) and its gradient, and the network state at given injections. The batched problem
(:class:`~windcli.dispatch.batch.BatchDispatchProblem`, what the batched interior point method
solves) and the batched checks (:func:`~windcli.dispatch.batch_judge.judge_batch`) both call
it; the weights and requests are arguments, so one evaluator serves steps of different weights.

Every row is a point's own numbers: the same operations in the same order as for one point, so
the equalities, the Jacobian, the Hessian and the gradient at a row are those of
:class:`~windcli.dispatch.problem.DispatchProblem` at that point to the bit
(tests/dispatch/test_evaluate.py).
The serial problem is not computed through this class, for two reasons said once here:

* speed: the serial interior point method evaluates one point per call, where this class's
  sparse row sums cost their call overhead (measured on the paper park, one thread: the
  constraints, Jacobian and Hessian at one point 170 us per call here with k = 1, 40-50 us by
  the serial problem's gathers; an iteration of the serial method costs about 1 ms);
* two results that differ in their last bits and are kept so: the serial objective takes the
  losses' sum of squares as a dot product (``loss @ loss``), this class as ``np.sum`` per row
  (the recorded iteration histories and the batched iterates rest on each); and the initial
  point's power flow is the serial sparse LU there, the batched one here (the points agree to
  ~1e-14, docs/scale.md).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.pattern import Pattern
from windcli.core.types import BoolArray, ComplexArray, FloatArray, IntArray
from windcli.dispatch.problem import Layout, PreparedPark, objective_gradient
from windcli.network import batch_forms as bf
from windcli.network.forms import VoltageForm
from windcli.network.powerflow import solve_power_flow_batch


def pattern_rows_cols(p: Pattern) -> tuple[IntArray, IntArray]:
    """Row and column of each stored entry of ``p`` (CSR order)."""
    rows = np.repeat(np.arange(p.shape[0]), np.diff(p.indptr)).astype(np.int64)
    return rows, np.asarray(p.indices, dtype=np.int64)


def _slot_sum(p: Pattern) -> sp.csr_matrix:
    """(nnz, n_triplets) 0/1 matrix summing triplet values into the pattern's data slots."""
    nt = p.slot.size
    return sp.csr_matrix((np.ones(nt), (p.slot, np.arange(nt))), shape=(p.nnz, nt))


def _hessian_blocks(
    forms: tuple[VoltageForm, VoltageForm], keep: BoolArray
) -> tuple[IntArray, FloatArray]:
    """For every triplet of the stacked Hessian (``[H_aa | H_av | H_av | H_vv]`` of both forms,
    :meth:`VoltageForm.hessian_values`' order, the kept ones): the column of the distinct value
    it is (:meth:`VoltageForm.hessian_parts`: [Re t, Q_a, Q_b, C] per form), -1 where it is
    zero, and its factor (-1, 1 or 2)."""
    sizes = [f.a.size for f in forms]
    starts = np.cumsum([0, *(4 * e for e in sizes)])

    def block(
        part: list[int], coef: list[float], diag_only: list[bool | None]
    ) -> tuple[IntArray, FloatArray]:
        """Part column and factor of the 4 pieces of every form's triplets: part index q,
        factor, and which entries are not zero (True: where a == b only, False: where a != b
        only, None: none)."""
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
    return np.concatenate([aa[0], av[0], av[0], vv[0]]), np.concatenate(
        [aa[1], av[1], av[1], vv[1]]
    )


def _hessian_sum(pp: PreparedPark) -> sp.csr_matrix:
    """:func:`_slot_sum` of the Hessian pattern, its columns moved onto the distinct values
    :meth:`VoltageForm.hessian_parts` gives ([Re t, Q_a, Q_b, C] of the power form, then of the
    loss form, then the objective's diagonal): each triplet of
    :meth:`VoltageForm.hessian_values` ([-tr, tr, tr, -tr], [Q_a, Q_b, -Q_a, -Q_b], [2C, C, C,
    0], the entries where a == b zero but 2C's; H_av used twice) is one of them times -1, 1 or
    2 in the matrix, or left out where it is zero. Each row keeps its entries in their order,
    the factors are exact (a sign, a power of two) and a zero left out adds nothing to a sum
    that starts at +0, so the sums are those of the stacked triplets bit for bit
    (tests/dispatch/test_batch_dispatch.py), from a third of the values and without stacking the
    twelve
    triplet blocks."""
    h = _slot_sum(pp.hessian_pattern).tocoo()  # entries in CSR order
    keep = pp.hessian_kept
    nk = int(np.count_nonzero(keep))
    n_obj = h.shape[1] - 4 * nk
    n_parts = 4 * (pp.sbus.a.size + pp.loss.a.size)
    net_cols, net_coef = _hessian_blocks((pp.sbus, pp.loss), keep)
    cols = np.concatenate([net_cols, n_parts + np.arange(n_obj)])
    coef = np.concatenate([net_coef, np.ones(n_obj)])
    new = cols[h.col]
    kept = new >= 0
    counts = np.bincount(h.row[kept], minlength=h.shape[0])
    return sp.csr_matrix(
        (h.data[kept] * coef[h.col[kept]], new[kept], np.concatenate([[0], np.cumsum(counts)])),
        shape=(h.shape[0], n_parts + n_obj),
    )


def _jacobian_sum(pp: PreparedPark) -> sp.csr_matrix:
    """:func:`_slot_sum` of the Jacobian pattern, its columns moved onto the distinct values
    :meth:`VoltageForm.jacobian_parts` gives, as real rows: [Re jT, Im jT, Re T/|V_a|,
    Im T/|V_a|, Re T/|V_b|, Im T/|V_b|] of the power form, [Re jT, Re T/|V_a|, Re T/|V_b|] of
    the loss form, then a row of ones that the constant entries multiply. Each triplet of the
    stacked Jacobian ([Re d_theta, Re d_vm, Im d_theta, Im d_vm] of the kept power-form terms,
    [-Re d_theta, -Re d_vm] of the loss form's, the constants) is one of them times +-1 (the
    constant: 1 times it), exact factors, in the same order in every row: the same sums bit for
    bit (tests/dispatch/test_batch_dispatch.py), from fewer values and no stack."""
    h = _slot_sum(pp.jacobian_pattern).tocoo()  # entries in CSR order
    ns, nl = pp.sbus.a.size, pp.loss.a.size
    s_keep, l_keep = pp.jacobian_kept
    s_idx = np.flatnonzero(s_keep)  # into [first half (a side), second half (b side)]
    l_idx = np.flatnonzero(l_keep)
    s_term, s_second = s_idx % ns, s_idx >= ns
    l_term, l_second = l_idx % nl, l_idx >= nl
    sign_s = np.where(s_second, -1.0, 1.0)  # -j T = -(j T)
    one = np.ones(s_idx.size)
    # rows of the values: power form 6 ns, loss form 3 nl, the ones row
    jr, ji, ar_, ai_, br, bi = (q * ns for q in range(6))
    lo_ = 6 * ns
    l_jr, l_ar, l_br = lo_, lo_ + nl, lo_ + 2 * nl
    ones_row = lo_ + 3 * nl
    const = pp.jacobian_constants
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


@dataclass(frozen=True)
class _Structure:
    """What :class:`ParkEquations` needs of a prepared park beyond its own members (the
    shared phasors' pairs, the derivatives' slot sums): fixed, built once per
    prepared park (a few ms) and shared, read only, by every evaluator of it."""

    loss_pairs: npt.NDArray[np.int64] | None
    cg: sp.csr_matrix
    jac_sum: sp.csr_matrix
    hess_sum: sp.csr_matrix


_STRUCTURES: weakref.WeakKeyDictionary[PreparedPark, _Structure] = weakref.WeakKeyDictionary()


def _structure(pp: PreparedPark) -> _Structure:
    st = _STRUCTURES.get(pp)
    if st is None:
        st = _Structure(
            loss_pairs=bf.shared_pairs(pp.sbus, pp.loss),
            cg=sp.csr_matrix(pp.cg),
            jac_sum=_jacobian_sum(pp),
            hess_sum=_hessian_sum(pp),
        )
        _STRUCTURES[pp] = st
    return st


@dataclass(frozen=True)
class Objective:
    """Eq. (1) of k steps: the weights p1, p2, p3 (numbers, or (k,) arrays for steps of
    several weights) and the requests P_total, Q_total (k,) [pu]."""

    p1: FloatArray | float
    p2: FloatArray | float
    p3: FloatArray | float
    p_total_pu: FloatArray
    q_total_pu: FloatArray

    def value(self, x: FloatArray, layout: Layout) -> FloatArray:
        """f at each point of ``x`` (k, n) [pu^2]: the losses' sum of squares per row by
        ``np.sum`` (the serial problem's dot product differs in the last bits; module
        docstring)."""
        dp = x[:, layout.pd] - self.p_total_pu
        dq = x[:, layout.qd] - self.q_total_pu
        loss = x[:, layout.loss]
        return np.asarray(self.p1 * dp**2 + self.p2 * dq**2 + self.p3 * np.sum(loss * loss, axis=1))

    def gradient(self, x: FloatArray, layout: Layout) -> FloatArray:
        """The gradient of f at each point, (k, n)
        (:func:`~windcli.dispatch.problem.objective_gradient`)."""
        weights = (self.p1, self.p2, self.p3)
        return objective_gradient(x, layout, weights, self.p_total_pu, self.q_total_pu)


def _j_times(t: ComplexArray, re: FloatArray, im: FloatArray | None) -> None:
    """The real and imaginary parts of ``1j * t`` into ``re`` and ``im`` (None: not wanted):
    numpy's complex product (0 + 1j)(a + jb) = (0 a - 1 b) + j (0 b + 1 a), term by term,
    so the same bits (signed zeros and non-finite parts included; tests/dispatch/
    test_batch_dispatch.py holds the Jacobian to the stacked triplets)."""
    np.subtract(0.0 * t.real, t.imag, out=re)
    if im is not None:
        np.add(0.0 * t.imag, t.real, out=im)


def _over_parts(t: ComplexArray) -> tuple[FloatArray, FloatArray]:
    """The numerators of ``t / v`` for a real v > 0 as numpy divides a complex by a real
    (promoted to v + 0j; Smith's rule with the ratio 0 / v = +0): (a + b 0) and (b - a 0),
    each then times 1 / v; the same bits as the division (signed zeros and non-finite parts
    included), at a fraction of its cost."""
    return t.real + t.imag * 0.0, t.imag - t.real * 0.0


def _hessian_parts_into(
    form: VoltageForm,
    vm: FloatArray,
    va: FloatArray,
    mu: ComplexArray,
    t: ComplexArray,
    rows: FloatArray,
) -> None:
    """:meth:`VoltageForm.hessian_parts` of ``form`` (its terms ``t`` at ``vm``, row weights
    ``mu``) into ``rows`` (4 n_terms, k): Re tt, Q_a, Q_b and C (tt = mu_row T), by the same
    operations (tt as _mu_terms forms it; Re(j tt) as numpy's complex product, _j_times), the
    same bits, without the four-part stack."""
    n = form.a.size
    tt = form._mu_terms(vm, va, mu, t)
    va_, vb_ = vm[..., form.a], vm[..., form.b]
    np.copyto(rows[:n].T, tt.real)
    jt = np.empty_like(va_)
    _j_times(tt, jt, None)
    np.divide(jt, va_, out=rows[n : 2 * n].T)
    np.divide(jt, vb_, out=rows[2 * n : 3 * n].T)
    np.divide(tt.real, va_ * vb_, out=rows[3 * n :].T)


class ParkEquations:
    """Eqs. (1)-(5) of ``prepared``'s park at k points at once (module docstring).

    Points ``x`` have shape (k, n) (:class:`~windcli.dispatch.problem.Layout`); results have
    the points first. The terms of the voltage forms at the last points evaluated are kept
    (:meth:`terms`): an interior point method evaluates the Jacobian where it has just
    evaluated the constraints, and the Hessian there too. Not for concurrent calls.

    Parameters
    ----------
    prepared : PreparedPark
        The park's fixed parts (infinite bus or Thevenin grid alike).
    """

    def __init__(self, prepared: PreparedPark) -> None:
        pp = self.prepared = prepared
        self.layout: Layout = pp.layout
        self._nbus = pp.net.n_bus
        st = _structure(pp)
        self._loss_pairs = st.loss_pairs
        self._cg, self._jac_sum, self._hess_sum = st.cg, st.jac_sum, st.hess_sum
        self._at: tuple[FloatArray, FloatArray, FloatArray, ComplexArray, ComplexArray] | None = (
            None
        )

    @property
    def n(self) -> int:
        """Variables per point."""
        return self.layout.n

    @property
    def m(self) -> int:
        """Equalities per point."""
        return 2 * self._nbus + self.prepared.lines.size

    @property
    def jacobian_pattern(self) -> Pattern:
        """The pattern :meth:`jacobian` gives the data of (one per point)."""
        return self.prepared.jacobian_pattern

    @property
    def hessian_pattern(self) -> Pattern:
        """The pattern :meth:`hessian` gives the data of (one per point)."""
        return self.prepared.hessian_pattern

    def polar(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """|V| and angle of every bus of the network at each point, (k, n_bus) each [pu, rad]
        (the slack's fixed; :meth:`PreparedPark.polar`)."""
        return self.prepared.polar(x)

    def terms(self, x: FloatArray) -> tuple[FloatArray, FloatArray, ComplexArray, ComplexArray]:
        """|V|, angles and the terms of the power and loss forms at ``x``: those of the last
        call when ``x`` is the same bits (the complex exponentials of the terms are then
        computed once, not two or three times; the same values: the same arithmetic on the
        same inputs)."""
        at = self._at
        if (
            at is not None
            and at[0].shape == x.shape
            and np.array_equal(at[0].view(np.int64), np.ascontiguousarray(x).view(np.int64))
        ):
            return at[1], at[2], at[3], at[4]
        vm, va = self.polar(x)
        pp = self.prepared
        if self._loss_pairs is not None:  # the same bits, the phasors once (batch_forms.py)
            ts, tl = bf.terms_shared(pp.sbus, pp.loss, self._loss_pairs, vm, va)
        else:
            ts = pp.sbus.terms(vm, va)
            tl = pp.loss.terms(vm, va)
        self._at = (np.array(x), vm, va, ts, tl)
        return vm, va, ts, tl

    def constraints(self, x: FloatArray) -> FloatArray:
        """Power balances (2)-(5), delivered-power and line-loss definitions, (k, m)."""
        lay, pp = self.layout, self.prepared
        vm, va, ts, tl = self.terms(x)
        s = pp.sbus.value(vm, va, ts)[:, pp.order]
        gp = s.real - np.asarray(self._cg @ x[:, lay.pg].T).T
        gq = s.imag - np.asarray(self._cg @ x[:, lay.qg].T).T
        gp[:, -1] += x[:, lay.pd]
        gq[:, -1] += x[:, lay.qd]
        gl = x[:, lay.loss] - pp.loss.value(vm, va, tl).real
        return np.hstack([gp, gq, gl])

    def jacobian(self, x: FloatArray) -> FloatArray:
        """Data (k, nnz) of the Jacobian of :meth:`constraints` on :attr:`jacobian_pattern`."""
        pp = self.prepared
        vm, _, ts, tl = self.terms(x)
        # the distinct values of VoltageForm.jacobian_parts (j T, T / |V_a|, T / |V_b|), one
        # row each (k last), written in place: _jacobian_sum picks, signs and sums them
        sbus, loss = pp.sbus, pp.loss
        ns, nl, k = sbus.a.size, loss.a.size, x.shape[0]
        vals = np.empty((6 * ns + 3 * nl + 1, k))
        inv = 1.0 / vm
        _j_times(ts, vals[:ns].T, vals[ns : 2 * ns].T)
        s_re, s_im = _over_parts(ts)
        np.multiply(s_re, inv[:, sbus.a], out=vals[2 * ns : 3 * ns].T)
        np.multiply(s_im, inv[:, sbus.a], out=vals[3 * ns : 4 * ns].T)
        np.multiply(s_re, inv[:, sbus.b], out=vals[4 * ns : 5 * ns].T)
        np.multiply(s_im, inv[:, sbus.b], out=vals[5 * ns : 6 * ns].T)
        o = 6 * ns
        _j_times(tl, vals[o : o + nl].T, None)
        l_re, _ = _over_parts(tl)
        np.multiply(l_re, inv[:, loss.a], out=vals[o + nl : o + 2 * nl].T)
        np.multiply(l_re, inv[:, loss.b], out=vals[o + 2 * nl : o + 3 * nl].T)
        vals[-1] = 1.0
        return np.asarray((self._jac_sum @ vals).T)

    def hessian(
        self,
        x: FloatArray,
        obj_factor: FloatArray,
        lam_eq: FloatArray,
        objective_diagonal: FloatArray,
    ) -> FloatArray:
        """Data (k, nnz) of the Hessian of obj_factor f + lam_eq^T c on
        :attr:`hessian_pattern`: ``obj_factor`` (k,), ``lam_eq`` (k, m), and
        ``objective_diagonal`` the Hessian of f from ``layout.pd`` on, (n - pd,) or (k, n - pd)
        (:func:`~windcli.dispatch.problem.objective_hessian_diagonal`)."""
        pp = self.prepared
        nb = self._nbus
        vm, va, ts, tl = self.terms(x)
        k = x.shape[0]
        lam_p = np.empty((k, nb))
        lam_q = np.empty((k, nb))
        lam_p[:, pp.order] = lam_eq[:, :nb]
        lam_q[:, pp.order] = lam_eq[:, nb : 2 * nb]
        sbus, loss = pp.sbus, pp.loss
        ns, nl = sbus.a.size, loss.a.size
        n_obj = np.shape(objective_diagonal)[-1]
        # the distinct values of VoltageForm.hessian_parts ([Re t, Q_a, Q_b, C] of each form,
        # t = mu_row T), then the objective's diagonal, one row each (k last), written in
        # place: _hessian_sum picks, signs and sums them
        vals = np.empty((4 * (ns + nl) + n_obj, k))
        _hessian_parts_into(sbus, vm, va, lam_p - 1j * lam_q, ts, vals[: 4 * ns])
        mu_loss = -lam_eq[:, 2 * nb :].astype(complex)
        _hessian_parts_into(loss, vm, va, mu_loss, tl, vals[4 * ns : 4 * (ns + nl)])
        np.multiply(obj_factor[:, None], objective_diagonal, out=vals[4 * (ns + nl) :].T)
        return np.asarray((self._hess_sum @ vals).T)

    def objective(self, x: FloatArray, f: Objective) -> FloatArray:
        """Eq. (1) ``f`` at each point [pu^2], (k,)."""
        return f.value(x, self.layout)

    def gradient(self, x: FloatArray, f: Objective) -> FloatArray:
        """The gradient of eq. (1) ``f`` at each point, (k, n)."""
        return f.gradient(x, self.layout)

    def injections(self, pg: FloatArray, qg: FloatArray) -> ComplexArray:
        """Each bus's net injection (k, n_bus) [pu] from turbine injections (k, n_turbine):
        the turbines summed per bus in turbine order (the Thevenin source, if any, none)."""
        pp = self.prepared
        s_spec = np.asarray((pp.cg @ (pg + 1j * qg).T).T)  # rows in equation order
        s_bus = np.zeros((pg.shape[0], self._nbus), dtype=complex)
        s_bus[:, pp.order] = s_spec
        return s_bus

    def state_from_injections(
        self, pg: FloatArray, qg: FloatArray
    ) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Points of the equalities (2)-(5) with injections pg, qg (k, n_turbine) [pu], as
        :meth:`DispatchProblem.state_from_injections` per point, by the batched power flow
        (:func:`~windcli.network.powerflow.solve_power_flow_batch`: the serial point to
        rounding, flat where it does not converge); and which converged."""
        lay, pp = self.layout, self.prepared
        k = pg.shape[0]
        x = np.zeros((k, lay.n))
        x[:, lay.pg], x[:, lay.qg] = pg, qg
        pf = solve_power_flow_batch(pp.power_flow, self.injections(pg, qg))
        conv = pf.converged
        x[:, lay.va] = np.where(conv[:, None], pf.theta_rad[:, pp.free], 0.0)
        x[:, lay.vm] = np.where(conv[:, None], pf.v_pu[:, pp.free], 1.0)
        pp.complete_state(x)
        return x, conv

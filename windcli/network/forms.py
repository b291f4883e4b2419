"""Sums of voltage products with fixed sparsity, and their derivatives, vectorised.

Both the bus injections and the branch losses of the park are sums of *terms*

    T_e(V) = V_a conj(y_e V_b),        row r(e) collects  F_r = sum_{e in r} T_e

in polar coordinates V_k = |V_k| e^{j theta_k}:

* bus injections S_i = V_i conj(sum_k Y_ik V_k): one term per non-zero of Ybus (r = a = i, b = k);
* active loss of branch l, Re(S_from + S_to), with S_from = V_f conj(Y_ff V_f + Y_ft V_t) and
  S_to = V_t conj(Y_tf V_f + Y_tt V_t): four terms per branch, all in row l.

With phi_e = theta_a - theta_b every term is |V_a||V_b| conj(y_e) e^{j phi_e}, so (Kundur, sec.
6.4; MATPOWER TN2 in element form)

    dT/dtheta_a = j T,  dT/dtheta_b = -j T,  dT/d|V_a| = T/|V_a|,  dT/d|V_b| = T/|V_b|

(for a == b the angle derivatives cancel and d/d|V_a| = 2T/|V_a|), and the second derivatives
follow the same pattern. Everything is computed on the term list with numpy and scattered into
fixed CSR patterns, so the sparse structure is built once.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from windcli.core.pattern import bin_sums
from windcli.core.types import ComplexArray, FloatArray, IntArray


class VoltageForm:
    """Rows F_r(V) = sum_{e in r} V_a conj(y_e V_b) over a fixed term list.

    Parameters
    ----------
    row, a, b : int arrays, shape (n_terms,)
        Row of each term and the two buses it involves.
    y : complex array, shape (n_terms,)
        Admittance of each term [pu].
    n_rows, n_bus : int
    """

    def __init__(
        self, row: IntArray, a: IntArray, b: IntArray, y: ComplexArray, n_rows: int, n_bus: int
    ) -> None:
        self.row = np.asarray(row, dtype=np.int64)
        self.a = np.asarray(a, dtype=np.int64)
        self.b = np.asarray(b, dtype=np.int64)
        self.yc = np.conj(np.asarray(y, dtype=complex))
        self.n_rows = n_rows
        self.n_bus = n_bus
        self.diag = self.a == self.b

    @classmethod
    def bus_injections(cls, ybus: sp.csr_matrix) -> VoltageForm:
        """S_i = V_i conj((Ybus V)_i), i.e. every bus's net injection."""
        coo = sp.coo_matrix(ybus)
        return cls(coo.row, coo.row, coo.col, coo.data, ybus.shape[0], ybus.shape[0])

    @classmethod
    def branch_loss(
        cls,
        f: IntArray,
        t: IntArray,
        yff: ComplexArray,
        yft: ComplexArray,
        ytf: ComplexArray,
        ytt: ComplexArray,
        n_bus: int,
    ) -> VoltageForm:
        """S_from + S_to of each branch (its real part is the active loss)."""
        k = np.arange(f.size)
        return cls(
            np.concatenate([k, k, k, k]),
            np.concatenate([f, f, t, t]),
            np.concatenate([f, t, f, t]),
            np.concatenate([yff, yft, ytf, ytt]),
            f.size,
            n_bus,
        )

    # ---- evaluations: any leading shape (..., n_bus) of vm, va gives (..., n_terms) or
    # (..., n_rows): one point, or k points of a batch (windcli/dispatch/batch.py), the same
    # elementwise operations in the same order, so a point's numbers do not depend on its batch
    def terms(self, vm: FloatArray, va: FloatArray) -> ComplexArray:
        """T_e = |V_a||V_b| conj(y_e) e^{j(theta_a - theta_b)} of every term."""
        a, b = self.a, self.b
        return vm[..., a] * vm[..., b] * self.yc * np.exp(1j * (va[..., a] - va[..., b]))

    @cached_property
    def row_sums(self) -> sp.csr_matrix:
        """(n_rows, n_terms) 0/1 matrix whose product with term values sums each row's terms
        in term order (the order of ``np.bincount(row, values)``, from +0; a product with 1.0
        is exact, so the same sums bit for bit; for many points at a fraction of the cost)."""
        nt = self.row.size
        return sp.csr_matrix((np.ones(nt), (self.row, np.arange(nt))), shape=(self.n_rows, nt))

    def value(self, vm: FloatArray, va: FloatArray, t: ComplexArray | None = None) -> ComplexArray:
        """F_r of every row (``t``: the :meth:`terms` at vm, va, when known). The real and
        imaginary parts are summed apart, as real numbers (a non-finite part of a term stays in
        its own part), by np.bincount for one point and by :attr:`row_sums` for many: the same
        sums in the same order."""
        t = self.terms(vm, va) if t is None else t
        if t.ndim == 1:  # one point: np.bincount costs less than a sparse product
            n = self.n_rows
            return bin_sums(self.row, t.real, n) + 1j * bin_sums(self.row, t.imag, n)
        rows = self.row_sums
        lead = t.shape[:-1]
        flat = t.reshape(-1, t.shape[-1])
        re = np.asarray((rows @ flat.real.T).T)
        im = np.asarray((rows @ flat.imag.T).T)
        return (re + 1j * im).reshape(*lead, self.n_rows)

    # ---- first derivatives as triplets: (row, bus, d/dtheta_bus, d/d|V|_bus)
    def jacobian_values(
        self, vm: FloatArray, va: FloatArray, t: ComplexArray | None = None
    ) -> tuple[ComplexArray, ComplexArray]:
        """The values of :meth:`jacobian_triplets` (d/dtheta, d/d|V|) without the index arrays,
        which do not change with V (the same arithmetic, so the same numbers). ``t``: the
        :meth:`terms` at (vm, va) when the caller has them already."""
        if t is None:
            t = self.terms(vm, va)
        d_theta = np.concatenate([1j * t, -1j * t], axis=-1)  # for a == b the two cancel
        # for a == b they add to 2T/|V|
        d_vm = np.concatenate([t / vm[..., self.a], t / vm[..., self.b]], axis=-1)
        return d_theta, d_vm

    def jacobian_parts(
        self, vm: FloatArray, va: FloatArray, t: ComplexArray | None = None
    ) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
        """The distinct values of :meth:`jacobian_values`, (..., n_terms) each: j T, T / |V_a|
        and T / |V_b| (``t``: :meth:`terms` at vm, va, when known). d_theta is [j T, -j T],
        whose real and imaginary parts are those of j T negated exactly (products with 0 and 1
        only); d_vm is [T / |V_a|, T / |V_b|], the same divisions."""
        t = self.terms(vm, va) if t is None else t
        return 1j * t, t / vm[..., self.a], t / vm[..., self.b]

    def jacobian_triplets(
        self, vm: FloatArray, va: FloatArray
    ) -> tuple[IntArray, IntArray, ComplexArray, ComplexArray]:
        """Triplets of dF/dtheta and dF/d|V| (two per term: with respect to bus a and bus b)."""
        rows = np.concatenate([self.row, self.row])
        buses = np.concatenate([self.a, self.b])
        d_theta, d_vm = self.jacobian_values(vm, va)
        return rows, buses, d_theta, d_vm

    # ---- second derivatives of sum_r Re(mu_r F_r), mu complex per row
    def _mu_terms(
        self, vm: FloatArray, va: FloatArray, mu: ComplexArray, t: ComplexArray | None
    ) -> ComplexArray:
        """mu_r T_e of every term (``t``: the :meth:`terms`, when known, copied first: numpy
        evaluates a product with a large temporary operand (256 KiB and up) in that temporary,
        the operands swapped, and a complex product rounds by the order of its operands (FMA);
        the copy makes given terms round as terms computed in the expression. Measured: without
        it the Hessians of a 40-turbine batch differ in the last bit)."""
        return mu[..., self.row] * (self.terms(vm, va) if t is None else t.copy(order="K"))

    def hessian_values(
        self,
        vm: FloatArray,
        va: FloatArray,
        mu: ComplexArray,
        t: ComplexArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The values (H_aa, H_av, H_vv) of :meth:`hessian_triplets` without the index arrays,
        which do not change with V and mu (the same arithmetic, so the same numbers); mu has
        one entry per row, (..., n_rows) (``t``: :meth:`terms` at vm, va, when known)."""
        t = self._mu_terms(vm, va, mu, t)
        va_ = vm[..., self.a]
        vb_ = vm[..., self.b]
        off = ~self.diag
        # angle-angle: d2/dta2 = -T, d2/dta dtb = +T, d2/dtb2 = -T (zero for a == b)
        tr = np.where(off, t.real, 0.0)
        h_aa = np.concatenate([-tr, tr, tr, -tr], axis=-1)
        # angle-magnitude: d/dtheta_a of dT/d|V_a| = jT/|V_a|, d/dtheta_a of dT/d|V_b| = jT/|V_b|,
        # d/dtheta_b: -jT/|V_a|, -jT/|V_b|  (zero for a == b)
        jt = np.where(off, (1j * t).real, 0.0)
        h_av = np.concatenate([jt / va_, jt / vb_, -jt / va_, -jt / vb_], axis=-1)
        # magnitude-magnitude: d2/d|V_a|d|V_b| = T/(|V_a||V_b|); d2/d|V_a|^2 = 2T/|V_a|^2 if a == b
        cross = t.real / (va_ * vb_)
        h_vv = np.concatenate(
            [
                np.where(off, 0.0, 2.0 * cross),
                np.where(off, cross, 0.0),
                np.where(off, cross, 0.0),
                np.zeros_like(cross),
            ],
            axis=-1,
        )
        return h_aa, h_av, h_vv

    def hessian_parts(
        self,
        vm: FloatArray,
        va: FloatArray,
        mu: ComplexArray,
        t: ComplexArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The distinct values of :meth:`hessian_values`, (..., n_terms) each: Re t,
        Re(j t) / |V_a|, Re(j t) / |V_b| and Re t / (|V_a| |V_b|) with t = mu_row T (``t``:
        :meth:`terms` at vm, va, when known). Every triplet of :meth:`hessian_values` is one
        of them times -1, 1 or 2, or zero, computed by the same operations (the Hessian's slot
        sum in windcli/dispatch/evaluate.py takes them so, with the factors in its matrix)."""
        tt = self._mu_terms(vm, va, mu, t)
        va_ = vm[..., self.a]
        vb_ = vm[..., self.b]
        jt = (1j * tt).real
        return tt.real, jt / va_, jt / vb_, tt.real / (va_ * vb_)

    def hessian_triplets(
        self, vm: FloatArray, va: FloatArray, mu: ComplexArray
    ) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray]:
        """Triplets (bus_i, bus_j, H_aa, H_av, H_vv) of the Hessian of sum_r Re(mu_r F_r).

        H_aa[i, j] = d2/dtheta_i dtheta_j, H_av[i, j] = d2/dtheta_i d|V|_j,
        H_vv[i, j] = d2/d|V|_i d|V|_j. Four entries per term: (a,a), (a,b), (b,a), (b,b).
        """
        i = np.concatenate([self.a, self.a, self.b, self.b])
        j = np.concatenate([self.a, self.b, self.a, self.b])
        h_aa, h_av, h_vv = self.hessian_values(vm, va, mu)
        return i, j, h_aa, h_av, h_vv

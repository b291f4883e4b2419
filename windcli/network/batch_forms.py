"""The voltage forms of :mod:`windcli.network.forms`, evaluated for many operating points at once.

Each function takes a :class:`~windcli.network.forms.VoltageForm` and voltages ``vm``, ``va``
of shape (k, n_bus) (k points: the blocks of a batched dispatch) and returns what the
single-point method returns with a leading axis k, in the same term order, so the triplets go
into the same fixed patterns. The formulas are those of forms.py (Kundur, sec. 6.4; MATPOWER
TN2 in element form); only the leading axis is new.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.types import ComplexArray, FloatArray
from windcli.network.forms import VoltageForm


def row_sum_matrix(form: VoltageForm) -> sp.csr_matrix:
    """(n_rows, n_terms) 0/1 matrix: F = terms @ M.T sums each row's terms."""
    nt = form.row.size
    return sp.csr_matrix((np.ones(nt), (form.row, np.arange(nt))), shape=(form.n_rows, nt))


def _temporary(t: ComplexArray) -> ComplexArray:
    """A copy of given terms (same layout), so that ``mu * terms`` rounds as when the terms
    are computed in the expression: numpy evaluates a product with a large temporary operand
    (256 KiB and up) in that temporary, the operands swapped, and a complex product rounds
    by the order of its operands (FMA). Measured: without the copy the Hessians of a
    40-turbine batch differ in the last bit."""
    return t.copy(order="K")


def terms(form: VoltageForm, vm: FloatArray, va: FloatArray) -> ComplexArray:
    """T_e = |V_a||V_b| conj(y_e) e^{j(theta_a - theta_b)}, shape (k, n_terms)."""
    a, b = form.a, form.b
    return np.asarray(vm[:, a] * vm[:, b] * form.yc * np.exp(1j * (va[:, a] - va[:, b])))


def shared_pairs(form: VoltageForm, other: VoltageForm) -> npt.NDArray[np.int64] | None:
    """For each term of ``other``, the term of ``form`` with the same buses (a, b), or None if
    some term of ``other`` has no such twin. The branch-loss form's terms are pairs of the
    power form's (both are made of the same branch admittances)."""
    size = max(form.n_bus, other.n_bus)
    key = np.asarray(form.a, dtype=np.int64) * size + form.b
    want = np.asarray(other.a, dtype=np.int64) * size + other.b
    order = np.argsort(key, kind="stable")  # of equal keys the first (their phasors are equal)
    at = np.minimum(np.searchsorted(key[order], want), key.size - 1)
    found = key[order][at] == want
    return np.asarray(order[at], dtype=np.int64) if np.all(found) and key.size else None


def terms_shared(
    form: VoltageForm,
    other: VoltageForm,
    pairs: npt.NDArray[np.int64],
    vm: FloatArray,
    va: FloatArray,
) -> tuple[ComplexArray, ComplexArray]:
    """:func:`terms` of ``form`` and of ``other`` (``pairs``: :func:`shared_pairs`), with the
    phasors e^{j(theta_a - theta_b)} computed once for both: the same bits as two calls of
    :func:`terms` (the same angle differences; cos + j sin is numpy's complex exponential of an
    imaginary number, bit for bit, at about half its cost; the products in the same order)."""
    a, b = form.a, form.b
    e = _unit_phasor(va[:, a] - va[:, b])
    t = np.asarray(vm[:, a] * vm[:, b] * form.yc * e)
    t_other = np.asarray(vm[:, other.a] * vm[:, other.b] * other.yc * e[:, pairs])
    return t, t_other


def _unit_phasor(angle_rad: FloatArray) -> ComplexArray:
    """cos + j sin of the angles, in their memory layout (a product of arrays of one layout is
    faster than of two): the bits of ``np.exp(1j * angle_rad)`` for finite angles."""
    out = np.empty_like(angle_rad, dtype=np.complex128)
    np.cos(angle_rad, out=out.real)
    np.sin(angle_rad, out=out.imag)
    return out


def value(
    form: VoltageForm,
    rows: sp.csr_matrix,
    vm: FloatArray,
    va: FloatArray,
    t: ComplexArray | None = None,
) -> ComplexArray:
    """F_r for every point, shape (k, n_rows); ``rows`` is :func:`row_sum_matrix` of form
    (``t``: :func:`terms` at vm, va, when known)."""
    t = terms(form, vm, va) if t is None else t
    return np.asarray((rows @ t.T).T)


def jacobian_values(
    form: VoltageForm, vm: FloatArray, va: FloatArray, t: ComplexArray | None = None
) -> tuple[ComplexArray, ComplexArray]:
    """dF/dtheta and dF/d|V| triplet values (k, 2 n_terms), the order of
    :meth:`VoltageForm.jacobian_triplets` (``t``: :func:`terms` at vm, va, when known)."""
    t = terms(form, vm, va) if t is None else t
    d_theta = np.hstack([1j * t, -1j * t])
    d_vm = np.hstack([t / vm[:, form.a], t / vm[:, form.b]])
    return d_theta, d_vm


def hessian_values(
    form: VoltageForm,
    vm: FloatArray,
    va: FloatArray,
    mu: ComplexArray,
    t: ComplexArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """H_aa, H_av, H_vv triplet values (k, 4 n_terms) of sum_r Re(mu_r F_r), mu (k, n_rows);
    the order of :meth:`VoltageForm.hessian_triplets` (``t``: :func:`terms` at vm, va, when
    known)."""
    t = mu[:, form.row] * (terms(form, vm, va) if t is None else _temporary(t))
    va_ = vm[:, form.a]
    vb_ = vm[:, form.b]
    off = ~form.diag
    tr = np.where(off, t.real, 0.0)
    h_aa = np.hstack([-tr, tr, tr, -tr])
    jt = np.where(off, (1j * t).real, 0.0)
    h_av = np.hstack([jt / va_, jt / vb_, -jt / va_, -jt / vb_])
    cross = t.real / (va_ * vb_)
    h_vv = np.hstack(
        [
            np.where(off, 0.0, 2.0 * cross),
            np.where(off, cross, 0.0),
            np.where(off, cross, 0.0),
            np.zeros_like(cross),
        ]
    )
    return h_aa, h_av, h_vv


def hessian_parts(
    form: VoltageForm,
    vm: FloatArray,
    va: FloatArray,
    mu: ComplexArray,
    t: ComplexArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The distinct values of :func:`hessian_values`' triplets, (k, n_terms) each: Re t,
    Re(j t) / |V_a|, Re(j t) / |V_b| and Re t / (|V_a| |V_b|) with t = mu_row T (``t``:
    :func:`terms` at vm, va, when known). Every triplet of :func:`hessian_values` is one of
    them times -1, 1 or 2, or zero, computed by the same operations (the Hessian's slot sum in
    windcli/dispatch/batch.py takes them so, with the factors in its matrix)."""
    tt = mu[:, form.row] * (terms(form, vm, va) if t is None else _temporary(t))
    va_ = vm[:, form.a]
    vb_ = vm[:, form.b]
    jt = (1j * tt).real
    return tt.real, jt / va_, jt / vb_, tt.real / (va_ * vb_)


def jacobian_parts(
    form: VoltageForm, vm: FloatArray, va: FloatArray, t: ComplexArray | None = None
) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    """The distinct values of :func:`jacobian_values`' triplets, (k, n_terms) each: j T,
    T / |V_a| and T / |V_b| (``t``: :func:`terms` at vm, va, when known). d_theta is
    [j T, -j T], whose real and imaginary parts are those of j T negated exactly (products with
    0 and 1 only); d_vm is [T / |V_a|, T / |V_b|], the same divisions."""
    t = terms(form, vm, va) if t is None else t
    return 1j * t, t / vm[:, form.a], t / vm[:, form.b]

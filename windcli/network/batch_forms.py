"""What the voltage forms of :mod:`windcli.network.forms` need beyond their own methods when they
are evaluated for many operating points at once (k points: the blocks of a batched dispatch).

The forms' methods take any leading shape (``vm``, ``va`` of shape (k, n_bus) give the values
with a leading axis k, in the same term order, so the triplets go into the same fixed patterns):
:func:`terms`, :func:`jacobian_values`, :func:`hessian_values`, :func:`jacobian_parts` and
:func:`hessian_parts` here are those methods. What is batch-only: the phasors shared by the
power and loss forms (:func:`shared_pairs`, :func:`terms_shared`).
"""

from __future__ import annotations

import weakref

import numpy as np
import numpy.typing as npt

from windcli.core.types import ComplexArray, FloatArray
from windcli.network.forms import VoltageForm

terms = VoltageForm.terms
jacobian_values = VoltageForm.jacobian_values
jacobian_parts = VoltageForm.jacobian_parts
hessian_values = VoltageForm.hessian_values
hessian_parts = VoltageForm.hessian_parts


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
    imaginary number, bit for bit; the products in the same order). The cosines and sines are
    taken once per bus pair, not once per term (:func:`_phasors`)."""
    e = _phasors(_PhasorPlan.of(form), va)
    t = np.asarray(vm[:, form.a] * vm[:, form.b] * form.yc * e)
    t_other = np.asarray(vm[:, other.a] * vm[:, other.b] * other.yc * e[:, pairs])
    return t, t_other


def terms_batch(form: VoltageForm, vm: FloatArray, va: FloatArray) -> ComplexArray:
    """:func:`terms` of ``form`` at k points (``vm``, ``va`` (k, n_bus)), the same bits, with
    the cosines and sines once per bus pair (:func:`_phasors`): the batched power flow's."""
    e = _phasors(_PhasorPlan.of(form), va)
    return np.asarray(vm[:, form.a] * vm[:, form.b] * form.yc * e)


class _PhasorPlan:
    """Which terms of a form share their angle difference: the bus pairs (lo < hi) of its
    off-diagonal terms once each, and each term's place among the phasors of
    :func:`_phasors` (its pair forward, its pair backward, or its bus for a == b)."""

    def __init__(self, form: VoltageForm) -> None:
        a, b = form.a, form.b
        size = max(form.n_bus, 1)
        off = a != b
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        pairs, inverse = np.unique((lo * size + hi)[off], return_inverse=True)
        self.lo, self.hi = pairs // size, pairs % size
        self.diag_bus = np.unique(a[~off])
        n_pair = pairs.size
        where = np.empty(a.size, dtype=np.int64)
        where[off] = np.where(a[off] < b[off], inverse, n_pair + inverse)
        where[~off] = 2 * n_pair + np.searchsorted(self.diag_bus, a[~off])
        self.where = where

    @classmethod
    def of(cls, form: VoltageForm) -> _PhasorPlan:
        plan = _PLANS.get(form)
        if plan is None:
            plan = _PLANS[form] = cls(form)
        return plan


_PLANS: weakref.WeakKeyDictionary[VoltageForm, _PhasorPlan] = weakref.WeakKeyDictionary()


def _phasors(plan: _PhasorPlan, va: FloatArray) -> ComplexArray:
    """e^{j(theta_a - theta_b)} of every term of ``plan``'s form, (k, n_terms): the bits of
    ``np.exp(1j * (va[:, a] - va[:, b]))`` for finite angles, in the layout of that gather
    (column-major: a product of arrays of one layout is faster than of two), with cos + j sin
    (numpy's complex exponential of an imaginary number, bit for bit) evaluated once per bus
    pair, not once per term (on the ROWP 149 pairs for 448 terms of the bus injections).

    Why the same bits: theta_b - theta_a is -(theta_a - theta_b) exactly (IEEE subtraction),
    numpy's cos is even and its sine odd bit for bit (tests/network/test_batch_forms.py), so a
    backward term's phasor is its pair's with the sine negated, but for the sign of a zero
    sine: where the backward difference is a zero, the sine is that zero (sin keeps a zero's
    sign). A term with a == b has the difference theta_a - theta_a: +0 (cos 1, sin +0) for a
    finite angle, nan otherwise (cos and sin nan), which is 1 + d and d."""
    k, n_pair = va.shape[0], plan.lo.size
    d = va[:, plan.lo] - va[:, plan.hi]
    back = va[:, plan.hi] - va[:, plan.lo]
    s = np.sin(d)
    dd = va[:, plan.diag_bus] - va[:, plan.diag_bus]
    e = np.empty((k, 2 * n_pair + dd.shape[1]), dtype=np.complex128)
    e.real[:, :n_pair] = e.real[:, n_pair : 2 * n_pair] = np.cos(d)
    e.imag[:, :n_pair] = s
    e.imag[:, n_pair : 2 * n_pair] = np.where(back == 0.0, back, -s)
    e.real[:, 2 * n_pair :] = 1.0 + dd
    e.imag[:, 2 * n_pair :] = dd
    return e[:, plan.where]

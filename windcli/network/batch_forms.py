"""What the voltage forms of :mod:`windcli.network.forms` need beyond their own methods when they
are evaluated for many operating points at once (k points: the blocks of a batched dispatch).

The forms' methods take any leading shape (``vm``, ``va`` of shape (k, n_bus) give the values
with a leading axis k, in the same term order, so the triplets go into the same fixed patterns):
:func:`terms`, :func:`jacobian_values`, :func:`hessian_values`, :func:`jacobian_parts` and
:func:`hessian_parts` here are those methods. What is batch-only: the phasors shared by the
power and loss forms (:func:`shared_pairs`, :func:`terms_shared`).
"""

from __future__ import annotations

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

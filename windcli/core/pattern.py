"""A fixed sparse pattern with the slot of each contribution, and its matrices built without
re-validating the pattern (the sparse structure of every Jacobian, Hessian and KKT matrix of
windcli is built once and filled many times: the voltage forms, the dispatch evaluator, the
interior point method's linear algebra, the composition of NLPs)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TypeVar, cast

import numpy as np
import scipy.sparse as sp

from windcli.core.types import FloatArray, IntArray

_Compressed = TypeVar("_Compressed", sp.csr_matrix, sp.csc_matrix)


def with_data(template: _Compressed, data: FloatArray) -> _Compressed:
    """A matrix with ``template``'s pattern (shape, indptr, indices: shared, not copied) and
    ``data`` (not copied, one value per stored entry).

    Why not ``csr_matrix((data, indices, indptr))``: scipy.sparse validates and converts the
    index arrays on every construction (about 40 us, ``copy=False`` included), which on the
    paper park cost more than the arithmetic of an IPM iteration (docs/ipm.md, "Cost per
    iteration"). Here the new object takes the template's attributes as they are, so its index
    arrays are the template's: nobody may modify them in place (nothing in windcli does; scipy
    does not either on a matrix flagged sorted, as every :class:`Pattern` matrix is).
    """
    out = template.__class__.__new__(template.__class__)
    out.__dict__.update(template.__dict__)
    out.data = data
    return out


def bin_sums(index: IntArray, weights: FloatArray, size: int) -> FloatArray:
    """``np.bincount(index, weights, minlength=size)`` along the last axis of ``weights``, for
    any leading shape: each case's weights summed into its bins in their order (one bincount
    over the cases' bins side by side), shape (..., size)."""
    if weights.ndim == 1:
        return cast(FloatArray, np.bincount(index, weights=weights, minlength=size))
    lead = weights.shape[:-1]
    n_case = int(np.prod(lead))
    idx = (index[None, :] + size * np.arange(n_case)[:, None]).ravel()
    out = np.bincount(
        idx, weights=weights.reshape(n_case, weights.shape[-1]).ravel(), minlength=n_case * size
    )
    return np.asarray(out, dtype=np.float64).reshape(*lead, size)


@dataclass(frozen=True)
class Pattern:
    """A fixed CSR pattern and, for each contribution (triplet), its slot in ``data``."""

    shape: tuple[int, int]
    indptr: IntArray
    indices: IntArray
    slot: IntArray  #: slot in data of each triplet (duplicates share a slot)

    @classmethod
    def from_triplets(cls, rows: IntArray, cols: IntArray, shape: tuple[int, int]) -> Pattern:
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        key = rows * shape[1] + cols
        uniq, slot = np.unique(key, return_inverse=True)
        r_u = uniq // shape[1]
        c_u = uniq % shape[1]
        indptr = np.zeros(shape[0] + 1, dtype=np.int64)
        np.add.at(indptr, r_u + 1, 1)
        np.cumsum(indptr, out=indptr)
        return cls(shape=shape, indptr=indptr, indices=c_u.astype(np.int64), slot=slot)

    @property
    def nnz(self) -> int:
        return int(self.indices.size)

    def data(self, values: FloatArray) -> FloatArray:
        """The ``data`` array of the matrix: the triplet ``values`` summed into their slots
        (``values`` (..., n_triplets): every case's, shape (..., nnz))."""
        return bin_sums(self.slot, values, self.nnz)

    @cached_property
    def csr_template(self) -> sp.csr_matrix:
        """The pattern as a CSR matrix (zeros), built and validated once (:func:`with_data`)."""
        m = sp.csr_matrix((np.zeros(self.nnz), self.indices, self.indptr), shape=self.shape)
        m.has_sorted_indices = True
        return m

    @cached_property
    def csc_template(self) -> sp.csc_matrix:
        """The same as CSC, for a *symmetric* pattern (its CSR arrays read column-wise)."""
        m = sp.csc_matrix((np.zeros(self.nnz), self.indices, self.indptr), shape=self.shape)
        m.has_sorted_indices = True
        return m

    def csc(self, values: FloatArray) -> sp.csc_matrix:
        """The matrix of a *symmetric* pattern as CSC (its CSR arrays read column-wise)."""
        return with_data(self.csc_template, self.data(values))

    def matrix(self, values: FloatArray) -> sp.csr_matrix:
        """CSR matrix whose data are the triplet ``values`` summed into their slots (a new
        matrix each call; index arrays shared with every other matrix of this pattern)."""
        return with_data(self.csr_template, self.data(values))


__all__ = ["Pattern", "bin_sums", "with_data"]

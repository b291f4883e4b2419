"""The array types shared by every windcli module (numpy's typing, named once)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
ComplexArray = npt.NDArray[np.complex128]
BoolArray = npt.NDArray[np.bool_]
#: (rows, columns) of a sparse matrix's triplets: a pattern whose values come as data arrays
Triplets = tuple[IntArray, IntArray]

__all__ = ["BoolArray", "ComplexArray", "FloatArray", "IntArray", "Triplets"]

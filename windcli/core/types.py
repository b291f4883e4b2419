"""The array types shared by every windcli module (numpy's typing, named once)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
ComplexArray = npt.NDArray[np.complex128]
BoolArray = npt.NDArray[np.bool_]

__all__ = ["BoolArray", "ComplexArray", "FloatArray", "IntArray"]

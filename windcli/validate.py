"""Checks shared by every file reader (park, turbine model, studies): one wording of the errors."""

from __future__ import annotations

import math
from typing import Any

from windcli.errors import InputError


def checked_number(
    source: str, name: str, value: Any, *, positive: bool = False, nonnegative: bool = False
) -> float:
    """``value`` as a finite float, or an :class:`InputError` naming ``source`` and ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(source, name, value, "a number")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(source, name, value, "a finite number")
    if positive and value <= 0:
        raise InputError(source, name, value, "a positive number")
    if nonnegative and value < 0:
        raise InputError(source, name, value, "a non-negative number")
    return value

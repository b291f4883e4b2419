"""Available power Po and minimum deloaded power Pmin of each turbine, eq. (6) and (19).

Po comes from ``--available`` (MW) or from ``--wind`` (m/s) through a power curve. Until the
turbine model (eqs. (10)-(16)) lands, the only point of the power curve the paper gives is
12 m/s -> 0.5685 MW (sec. III-A); other wind speeds are refused with a clear message.
Pmin = k_del Po with k_del = 1 - deload_pct/100, eqs. (18)-(19).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from windcli.errors import InputError
from windcli.network.park import Park

FloatArray = npt.NDArray[np.float64]

#: (wind speed [m/s], available power [MW]) points the paper states, sec. III-A
PAPER_POWER_CURVE_MW = {12.0: 0.5685}


@dataclass(frozen=True)
class Availability:
    """Po and Pmin per turbine [MW], and where they came from."""

    p_max_mw: FloatArray
    p_min_mw: FloatArray
    source: str


def per_turbine(values: Sequence[float], park: Park, option: str, unit: str) -> FloatArray:
    """Broadcast one value to every turbine or check a per-turbine list's length and values."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 1:
        arr = np.full(park.n_turbine, arr.item())
    elif arr.size != park.n_turbine:
        raise InputError(
            option,
            "count",
            arr.size,
            f"1 value or one per turbine ({park.n_turbine} in {park.source})",
        )
    bad = np.flatnonzero(~np.isfinite(arr) | (arr < 0))
    if bad.size:
        i = int(bad[0])
        raise InputError(
            option,
            f"value for {park.turbine_names[i]}",
            float(arr[i]),
            f"a finite, non-negative power or speed [{unit}]",
        )
    return arr


def resolve_availability(
    park: Park,
    available_mw: Sequence[float] | None = None,
    wind_ms: Sequence[float] | None = None,
) -> Availability:
    """Po and Pmin for every turbine of ``park`` (default: 12 m/s everywhere)."""
    if available_mw is not None and wind_ms is not None:
        raise InputError("--available/--wind", "options", "both", "only one of them")
    if available_mw is not None:
        p_max = per_turbine(available_mw, park, "--available", "MW")
        source = "--available"
    else:
        wind = per_turbine([12.0] if wind_ms is None else wind_ms, park, "--wind", "m/s")
        unknown = [w for w in wind if float(w) not in PAPER_POWER_CURVE_MW]
        if unknown:
            raise InputError(
                "--wind",
                "wind speed",
                float(unknown[0]),
                "12 m/s, the only power-curve point the paper gives "
                "(use --available MW for other operating points)",
            )
        p_max = np.array([PAPER_POWER_CURVE_MW[float(w)] for w in wind])
        source = "--wind (paper power curve point)"
    p_min = (1.0 - park.turbine_deload_pct / 100.0) * p_max  # eqs. (18)-(19)
    return Availability(p_max_mw=p_max, p_min_mw=p_min, source=source)

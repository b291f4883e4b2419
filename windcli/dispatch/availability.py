"""Available power Po and minimum deloaded power Pmin of each turbine, eq. (6) and (19).

Po comes from ``--available`` (MW) or from ``--wind`` (m/s, one or per turbine) through each
turbine's model (``[[turbine]] model`` of the park, ``data/turbines/NAME.toml``): the optimum
power (10)-(16), capped at the rated power above rated wind, 0 where the turbine is stopped
(outside cut-in / cut-out). The paper's model is calibrated so that 12 m/s gives the paper's
0.5685 MW (sec. III-A; docs/turbine.md). Pmin = k_del Po with k_del = 1 - deload_pct/100,
eqs. (18)-(19).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from windcli.errors import InputError
from windcli.network.park import Park

FloatArray = npt.NDArray[np.float64]

#: (wind speed [m/s], available power [MW]) points the paper states, sec. III-A; the turbine
#: model reproduces them (tests/test_turbine.py)
PAPER_POWER_CURVE_MW = {12.0: 0.5685}


@dataclass(frozen=True)
class Availability:
    """Po and Pmin per turbine [MW], and where they came from."""

    p_max_mw: FloatArray
    p_min_mw: FloatArray
    source: str
    #: per turbine: wind speed [m/s] when Po came from --wind (else None)
    wind_ms: FloatArray | None = None
    #: per turbine: True where the turbine is stopped (wind outside cut-in / cut-out)
    stopped: npt.NDArray[np.bool_] | None = None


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
        p_max, stopped = turbine_power_curve_mw(park, wind)
        p_min = (1.0 - park.turbine_deload_pct / 100.0) * p_max  # eqs. (18)-(19)
        return Availability(
            p_max_mw=p_max,
            p_min_mw=p_min,
            source="--wind (turbine model: " + ", ".join(sorted(set(park.turbine_model))) + ")",
            wind_ms=wind,
            stopped=stopped,
        )
    p_min = (1.0 - park.turbine_deload_pct / 100.0) * p_max  # eqs. (18)-(19)
    return Availability(p_max_mw=p_max, p_min_mw=p_min, source=source)


def turbine_power_curve_mw(
    park: Park, wind_ms: FloatArray
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Po of every turbine from its model at its wind speed [MW], and the stopped mask.

    Vectorised per turbine model (one call per distinct model in the park, not per turbine).
    """
    from windcli.turbine.model import load_turbine_model
    from windcli.turbine.operating import optimum_point

    p_max = np.zeros(park.n_turbine)
    stopped = np.zeros(park.n_turbine, dtype=bool)
    models = np.asarray(park.turbine_model)
    for name in sorted(set(park.turbine_model)):
        sel = models == name
        try:
            model = load_turbine_model(name)
        except InputError as exc:
            i = int(np.flatnonzero(sel)[0])
            raise InputError(park.source, f"turbine[{i}].model", name, exc.expected) from None
        _, po_pu, _ = optimum_point(model, wind_ms[sel])
        stopped[sel] = np.isnan(po_pu)
        p_max[sel] = np.where(np.isnan(po_pu), 0.0, po_pu) * model.rated_power_mw
    return p_max, stopped

"""Available power Po and minimum deloaded power Pmin of each turbine, eq. (6) and (19).

Po comes from ``--available`` (MW) or from ``--wind`` (m/s, one or per turbine) through each
turbine's model (``[[turbine]] model`` of the park, ``data/turbines/NAME.toml``): the optimum
power (10)-(16), capped at the rated power above rated wind, 0 where the turbine is stopped
(outside cut-in / cut-out). The paper's model is calibrated so that 12 m/s gives the paper's
0.5685 MW (sec. III-A; docs/turbine.md). Pmin = k_del Po with k_del = 1 - deload_pct/100,
eqs. (18)-(19).

A stopped turbine (wind outside cut-in / cut-out, or an available power of 0) injects no P: its
limits (6) are 0..0. Its Q limits (7) are its model's reactive capability at standstill
(``[converter]`` of the model file, docs/turbine.md "Reactive power at standstill"): where the
grid-side converter may run as a STATCOM, |Q| up to its rating S within the park's eq. (7) limits,
[max(Qmin, -S), min(Qmax, S)], with P held at 0 (the converter's own consumption, about 1 % of
|Q|, is neglected: a departure said in docs/dispatch-problem.md); otherwise 0..0, as before. The
paper has no stopped turbines; a DFIG at standstill has no rotor current to control, so without
the STATCOM mode its reactive capability (7) is taken as zero (docs/crosscheck.md).
An available power above the turbine's rated power (its model's ``rated_power_mw``) is bad input.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from windcli.core.errors import InputError
from windcli.core.types import FloatArray
from windcli.network.park import Park

if TYPE_CHECKING:
    from windcli.turbine.fleet import Fleet


@dataclass(frozen=True)
class Availability:
    """Po, Pmin and the Q limits per turbine [MW, MVAr], the stopped mask, and their source.

    The fields are kept consistent on construction (also through ``dataclasses.replace``): a
    turbine with Po = 0 is stopped, and a stopped turbine has Po = Pmin = 0 and the Q limits of
    its converter at standstill (``standstill_q_min_mvar`` .. ``standstill_q_max_mvar``; 0..0
    where those are None or the model gives no STATCOM mode).
    """

    p_max_mw: FloatArray
    p_min_mw: FloatArray
    source: str
    #: per turbine: reactive power limits of eq. (7) [MVAr]: the park's, 0..0 where stopped
    q_min_mvar: FloatArray
    q_max_mvar: FloatArray
    #: per turbine: True where the turbine is stopped (wind outside cut-in / cut-out, or Po = 0)
    stopped: npt.NDArray[np.bool_]
    #: per turbine: wind speed [m/s] when Po came from --wind (else None)
    wind_ms: FloatArray | None = None
    #: per turbine: the Q limits (7) where stopped [MVAr]: the converter's STATCOM range within
    #: the park's limits (:func:`standstill_q_mvar`); None: 0..0
    standstill_q_min_mvar: FloatArray | None = None
    standstill_q_max_mvar: FloatArray | None = None

    def __post_init__(self) -> None:
        p_max = np.asarray(self.p_max_mw, dtype=float)
        stopped = np.asarray(self.stopped, dtype=bool) | (p_max <= 0.0)
        object.__setattr__(self, "stopped", stopped)
        object.__setattr__(self, "p_max_mw", np.where(stopped, 0.0, p_max))
        standstill = {
            "p_min_mw": None,
            "q_min_mvar": self.standstill_q_min_mvar,
            "q_max_mvar": self.standstill_q_max_mvar,
        }
        for name, at_rest in standstill.items():
            arr = np.asarray(getattr(self, name), dtype=float)
            rest = 0.0 if at_rest is None else np.asarray(at_rest, dtype=float)
            object.__setattr__(self, name, np.where(stopped, rest, arr))

    @property
    def running(self) -> npt.NDArray[np.bool_]:
        return ~self.stopped

    @classmethod
    def for_park(
        cls,
        park: Park,
        p_max_mw: FloatArray,
        source: str,
        *,
        stopped: npt.NDArray[np.bool_] | None = None,
        wind_ms: FloatArray | None = None,
    ) -> Availability:
        """Pmin from the park's deload (eqs. (18)-(19)) and the park's Q limits; where stopped,
        P = 0 and Q within the converter's range at standstill (:func:`standstill_q_mvar`)."""
        p_max = np.asarray(p_max_mw, dtype=float)
        base = park.s_mva
        q_rest = standstill_q_mvar(park)
        return cls(
            p_max_mw=p_max,
            p_min_mw=(1.0 - park.turbine_deload_pct / 100.0) * p_max,  # eqs. (18)-(19)
            source=source,
            q_min_mvar=park.turbine_q_min_pu * base,
            q_max_mvar=park.turbine_q_max_pu * base,
            stopped=np.zeros(park.n_turbine, dtype=bool) if stopped is None else stopped,
            wind_ms=wind_ms,
            standstill_q_min_mvar=None if q_rest is None else q_rest[0],
            standstill_q_max_mvar=None if q_rest is None else q_rest[1],
        )


def standstill_q_mvar(park: Park) -> tuple[FloatArray, FloatArray] | None:
    """Each turbine's Q limits (7) when stopped [MVAr]: its model's grid-side converter as a
    STATCOM (``[converter] q_at_standstill``, rating S), [max(Qmin, -S), min(Qmax, S)] of the
    park's limits, widened to hold 0; None where no model of the park has the STATCOM mode
    (every stopped turbine then has Q 0..0)."""
    s_max = park_fleet(park).per_turbine(lambda m: m.standstill_q_max_mvar)
    if not np.any(s_max > 0.0):
        return None
    base = park.s_mva
    lo = np.minimum(np.maximum(park.turbine_q_min_pu * base, -s_max), 0.0)
    hi = np.maximum(np.minimum(park.turbine_q_max_pu * base, s_max), 0.0)
    return lo, hi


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
        raise InputError("available_mw/wind_ms", "options", "both", "only one of them")
    if available_mw is not None:
        p_max = per_turbine(available_mw, park, "available_mw", "MW")
        rated = rated_power_mw(park)
        over = np.flatnonzero(p_max > rated)
        if over.size:
            i = int(over[0])
            raise InputError(
                "available_mw",
                f"value for {park.turbine_names[i]}",
                float(p_max[i]),
                f"at most its rated power, {rated[i]:g} MW (turbine model "
                f"{park.turbine_model[i]!r})",
            )
        return Availability.for_park(park, p_max, "available power given")
    wind = per_turbine([12.0] if wind_ms is None else wind_ms, park, "wind_ms", "m/s")
    p_max, stopped = turbine_power_curve_mw(park, wind)
    return Availability.for_park(
        park,
        p_max,
        f"wind {_speeds(wind)} (turbine model: " + ", ".join(park_fleet(park).model_names) + ")",
        stopped=stopped,
        wind_ms=wind,
    )


def park_fleet(park: Park) -> Fleet:
    """The turbine models of ``park``'s turbines as per-turbine arrays (built once per set of
    model names; a model that does not load is bad input of the park file)."""
    return _fleet(park.turbine_model, park.source)


@cache
def _fleet(turbine_model: tuple[str, ...], source: str) -> Fleet:
    from windcli.turbine.fleet import Fleet

    return Fleet.of(turbine_model, source)


def rated_power_mw(park: Park) -> FloatArray:
    """The rated power of every turbine's model [MW]."""
    return park_fleet(park).rated_power_mw.copy()


def turbine_power_curve_mw(
    park: Park, wind_ms: FloatArray
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Po of every turbine from its model at its wind speed [MW], and the stopped mask
    (:meth:`~windcli.turbine.fleet.Fleet.available_power_mw`; ``wind_ms`` may hold several
    steps, shape (..., n_turbine))."""
    return park_fleet(park).available_power_mw(wind_ms)


def _speeds(wind_ms: FloatArray) -> str:
    """'12 m/s', or '8-12 m/s' when the turbines' winds differ (a source's wording)."""
    lo, hi = float(np.min(wind_ms)), float(np.max(wind_ms))
    return f"{lo:g} m/s" if lo == hi else f"{lo:g}-{hi:g} m/s"

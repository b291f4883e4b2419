r"""A synthetic, seeded series of requests and winds for ``windcli sweep --series``.

The model (docs/scale.md, "A synthetic series"):

* **Winds at hub height**: a stationary Gaussian AR(1) process ``z`` mapped through the normal
  CDF and the Weibull quantile, so that every column has the Weibull(k, c) marginal and the
  asked lag-one autocorrelation (the method of HOMER's wind synthesis [2]):

  .. math:: z_t = \phi_z z_{t-1} + \sqrt{1 - \phi_z^2}\,\varepsilon_t, \quad
            U_t = c\,\bigl(-\ln(1 - \Phi(z_t))\bigr)^{1/k}

  The quantile map lowers a correlation a little (0.973 becomes 0.9722 at k = 2), so ``phi_z``
  is the Gaussian correlation whose image is the asked one (Gauss-Hermite quadrature, inverted
  by root finding). ``c = mean / Gamma(1 + 1/k)``. Per turbine: ``z_i = sqrt(r) z_park +
  sqrt(1 - r) e_i`` with ``e_i`` independent AR(1) processes of the same ``phi_z``, so every
  turbine keeps the marginal and the autocorrelation and two turbines correlate by the asked
  ``r`` (again corrected for the quantile map). No wakes (``windcli dispatch --wind-direction``
  has them), no diurnal or seasonal cycle.
* **Curtailment** as a P limit (``p_limit_mw``): daily windows (start hour, end hour, level in
  MW or % of the installed power) and random windows (Poisson starts at a rate per day, a fixed
  length, one level); where windows overlap the lowest level holds; outside every window the
  limit is the installed power (no cap).
* **A P set-point** (``p_request_mw``), when asked: a fixed value, or a share of the available
  power Po of the park (the turbines' models at the winds, as ``windcli dispatch --wind``).
* **A Q requirement** (``q_request_mvar``): a fixed value, or a fraction of the expected
  delivery ``min(sum Po, limit, set-point)`` (Q/P = tan(phi): 0.329 is a power factor of 0.95).

Reproducible: the same park, settings and seed give the same bytes (with the same numpy and
scipy versions: numpy's Generator streams are not promised across versions). The winds, the
turbine deviations and the random windows each draw from their own child of the seed
(``numpy.random.SeedSequence.spawn``), so adding windows or ``per_turbine`` leaves the park's
winds as they were.

References
----------
[1] IEC 61400-1 ed. 3 (2005), Wind turbines - Part 1: Design requirements, 6.3.1.1 (the
    10-minute mean wind speed at hub height Rayleigh-distributed, i.e. Weibull k = 2, with
    V_ave = 0.2 V_ref) and Table 1 (class II: V_ref = 42.5 m/s, so V_ave = 8.5 m/s).
[2] HOMER Pro 3.16 manual, "Generating Synthetic Wind Data" and "Autocorrelation" (Weibull k
    default 2.0, one-hour autocorrelation default 0.85, a first-order autoregressive Gaussian
    sequence transformed to the Weibull distribution); Windographer help, "One-Hour
    Autocorrelation Coefficient" (at 10-minute steps 0.85 per hour is r1 = 0.85^(1/6) = 0.973).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from windcli.core.errors import InputError, ParameterError
from windcli.core.types import FloatArray
from windcli.network.park import Park
from windcli.resource.measured import MEASURED, measured_wind_ms
from windcli.turbine.fleet import Fleet

#: one year of 10-minute steps (365 days)
YEAR_STEPS = 52_560
STEP_S = 600
#: Weibull shape: the Rayleigh distribution of IEC 61400-1 [1] and HOMER's default [2]
WEIBULL_K = 2.0
#: mean wind at hub height [m/s]: IEC 61400-1 class II, V_ave = 0.2 * 42.5 m/s [1]
MEAN_WIND_MS = 8.5
#: lag-one autocorrelation of 10-minute means: HOMER's default one-hour autocorrelation 0.85 as
#: an AR(1) at 10-minute steps, 0.85 ** (1 / 6) = 0.9733 [2]
AR1_10MIN = 0.973
#: correlation of two turbines' winds: an assumption, no source; the turbines of a park mostly
#: see the same 10-minute mean (at the defaults two turbines then differ by 0.85 m/s standard
#: deviation; wakes are not modelled here)
TURBINE_CORRELATION = 0.98
START = "2025-01-01T00:00"
#: the largest number of steps (ten years of 10-minute steps) and of cells written
MAX_STEPS = 525_600
MAX_CELLS = 50_000_000
#: Gauss-Hermite nodes of the correlation map (32 and 128 agree to 1e-6 at k = 1.2, 2 and 3)
_NODES = 64


@dataclass(frozen=True)
class Level:
    """A curtailment level: ``value`` MW, or ``value`` % of the installed power."""

    value: float
    percent: bool = False

    def mw(self, installed_mw: float) -> float:
        return self.value * installed_mw / 100.0 if self.percent else self.value

    def __str__(self) -> str:
        return f"{self.value:g}%" if self.percent else f"{self.value:g}"


@dataclass(frozen=True)
class DailyWindow:
    """A curtailment every day from ``start_h`` to ``end_h`` (clock hours in [0, 24]; an end
    before the start runs over midnight) at ``level``."""

    start_h: float
    end_h: float
    level: Level

    def __str__(self) -> str:
        return f"{self.start_h:g}-{self.end_h:g}:{self.level}"


def parse_level(text: str, where: str) -> Level:
    """``"2.0"`` (MW) or ``"60%"`` (of the installed power); an InputError names ``where``."""
    raw = str(text).strip()
    percent = raw.endswith("%")
    try:
        value = float(raw[:-1] if percent else raw)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0 or (percent and value > 100):
        raise InputError(
            where, "level", text, "a power in MW (2.0) or a share of the installed power (60%)"
        )
    return Level(value, percent)


def parse_window(text: str, where: str = "curtail") -> DailyWindow:
    """``"HH-HH:LEVEL"``: ``"10-16:2.0"`` (2.0 MW from 10:00 to 16:00), ``"22-6:50%"``."""
    hours, sep, level = str(text).partition(":")
    start, dash, end = hours.partition("-")
    expected = "HH-HH:LEVEL, e.g. 10-16:2.0 (MW) or 22-6:50% (of the installed power)"
    try:
        a, b = float(start), float(end)
    except ValueError:
        raise InputError(where, "window", text, expected) from None
    if not (sep and dash) or not all(math.isfinite(h) and 0 <= h <= 24 for h in (a, b)):
        raise InputError(where, "window", text, expected + "; hours in [0, 24]")
    if a % 24 == b % 24:
        raise InputError(where, "window", text, "a window with an end other than its start")
    return DailyWindow(a, b, parse_level(level, where))


@dataclass(frozen=True)
class SeriesSpec:
    """What to generate (module docstring); defaults with their sources at the constants.

    Every field is checked by :meth:`check` (an :class:`InputError` naming the field)."""

    steps: int = YEAR_STEPS
    step_s: int = STEP_S  #: [s]
    start: str = START  #: ISO 8601 date-time of the first step
    seed: int = 1
    weibull_k: float = WEIBULL_K  #: [-]
    mean_wind_ms: float = MEAN_WIND_MS  #: [m/s]
    ar1: float = AR1_10MIN  #: lag-one autocorrelation per 10 minutes [-]
    per_turbine: bool = False
    turbine_correlation: float = TURBINE_CORRELATION  #: [-]
    curtail: tuple[DailyWindow, ...] = ()
    curtail_rate_per_day: float = 0.0  #: random windows per day [1/day]
    curtail_hours: float = 2.0  #: length of each random window [h]
    curtail_level: Level = field(default_factory=lambda: Level(50.0, percent=True))
    p_request_mw: float | None = None  #: a fixed set-point [MW]
    p_request_share: float | None = None  #: a set-point as a share of Po [-]
    q_request_mvar: float | None = None  #: a fixed Q requirement [MVAr]
    q_fraction: float | None = None  #: Q / expected P [-]
    #: measured winds instead of the synthetic ones (a name of :data:`MEASURED`), 10-minute steps
    measured: str | None = None

    def check(self) -> None:
        _whole("steps", self.steps, 1, MAX_STEPS)
        _whole("step_s", self.step_s, 1, 7 * 86_400)
        _whole("seed", self.seed, 0, 2**63 - 1)
        _real("weibull_k", self.weibull_k, 0.5, 10.0)
        _real("mean_wind_ms", self.mean_wind_ms, 0.1, 50.0)
        _real("ar1", self.ar1, 0.0, 0.9999)
        _real("turbine_correlation", self.turbine_correlation, 0.0, 1.0)
        _real("curtail_rate_per_day", self.curtail_rate_per_day, 0.0, 1000.0)
        _real("curtail_hours", self.curtail_hours, 1e-3, 24.0 * 365)
        if self.p_request_mw is not None and self.p_request_share is not None:
            raise ParameterError("give {p_request_mw} or {p_request_share}, not both")
        if self.q_request_mvar is not None and self.q_fraction is not None:
            raise ParameterError("give {q_request_mvar} or {q_fraction}, not both")
        if self.p_request_mw is not None:
            _real("p_request_mw", self.p_request_mw, 0.0, 1e5)
        if self.p_request_share is not None:
            _real("p_request_share", self.p_request_share, 0.0, 1.0)
        if self.q_request_mvar is not None:
            _real("q_request_mvar", self.q_request_mvar, -1e5, 1e5)
        if self.q_fraction is not None:
            _real("q_fraction", self.q_fraction, -10.0, 10.0)
        if self.measured is not None:
            if self.measured not in MEASURED:
                raise InputError("measured", "value", self.measured, f"one of {sorted(MEASURED)}")
            n_max = MEASURED[self.measured][2]
            if self.steps > n_max:
                raise InputError(
                    "steps", "value", self.steps, f"at most the {n_max} steps measured"
                )
            if self.step_s != STEP_S:
                raise InputError(
                    "step_s", "value", self.step_s, f"{STEP_S} s, the measured winds' step"
                )
            if self.per_turbine:
                raise ParameterError("{per_turbine} needs the synthetic winds, not {measured}")
        try:
            np.datetime64(self.start, "s")
        except (TypeError, ValueError):
            raise InputError(
                "start", "value", self.start, "an ISO 8601 date-time such as 2025-01-01T00:00"
            ) from None

    @property
    def curtailed(self) -> bool:
        """Any curtailment window asked (daily or random)."""
        return bool(self.curtail) or self.curtail_rate_per_day > 0

    @property
    def writes_limit(self) -> bool:
        """A ``p_limit_mw`` column: with windows, or without any set-point (then the installed
        power at every step: the park free to deliver what the wind allows)."""
        return self.curtailed or (self.p_request_mw is None and self.p_request_share is None)


@dataclass(frozen=True)
class SyntheticSeries:
    """A generated series: per step the time, the winds, the P limit and set-point (each None
    when not written) and the Q requirement; ``curtailed`` marks the steps inside a window."""

    spec: SeriesSpec
    park_source: str
    time: npt.NDArray[np.datetime64]
    wind_columns: tuple[str, ...]
    wind_ms: FloatArray  #: (steps, columns) [m/s]
    p_limit_mw: FloatArray | None  #: [MW]
    p_request_mw: FloatArray | None  #: [MW]
    q_request_mvar: FloatArray  #: [MVAr]
    curtailed: npt.NDArray[np.bool_]
    installed_mw: float  #: the park's installed power, the sum of the rated powers [MW]
    random_windows: npt.NDArray[np.int64]  #: (windows, 2): first step, end step (exclusive)

    @property
    def n_step(self) -> int:
        return int(self.time.size)

    def columns(self) -> dict[str, Any]:
        """Column name -> values, in the order written."""
        out: dict[str, Any] = {"time": self.time}
        if self.p_request_mw is not None:
            out["p_request_mw"] = self.p_request_mw
        if self.p_limit_mw is not None:
            out["p_limit_mw"] = self.p_limit_mw
        out["q_request_mvar"] = self.q_request_mvar
        for j, name in enumerate(self.wind_columns):
            out[name] = self.wind_ms[:, j]
        return out

    def csv_text(self) -> str:
        """The series as CSV text (winds to 1 mm/s, powers to 1 W or 1 var)."""
        minutes = self.spec.step_s % 60 == 0 and _whole_minutes(self.spec.start)
        cells: list[Any] = [np.datetime_as_string(self.time, unit="m" if minutes else "s")]
        formats = ["%s"]
        for name, values in self.columns().items():
            if name == "time":
                continue
            cells.append(np.asarray(values, dtype=float) + 0.0)  # -0.0 written as 0
            formats.append("%.3f" if name.startswith("wind_ms") else "%.6f")
        header = ",".join(self.columns())
        fmt = ",".join(formats)
        rows = zip(*cells, strict=True)
        return header + "\n" + "\n".join(fmt % row for row in rows) + "\n"


def write_series_csv(series: SyntheticSeries, path: str | Path) -> Path:
    """Write ``series`` as a CSV, whole or not at all (core/io.py)."""
    from windcli.core.io import write_text_atomic

    return write_text_atomic(path, series.csv_text())


def generate_series(park: Park, spec: SeriesSpec | None = None) -> SyntheticSeries:
    """The series of ``spec`` for ``park`` (module docstring). Bad settings are an
    :class:`InputError` naming the field, before any work."""
    from windcli.resource.availability import park_fleet, rated_power_mw

    spec = spec or SeriesSpec()
    spec.check()
    n = spec.steps
    names = park.turbine_names
    n_col = len(names) if spec.per_turbine else 1
    if n * (n_col + 3) > MAX_CELLS:
        raise InputError(
            "steps", "value", n, f"at most {MAX_CELLS:g} cells ({n_col + 3} columns a step)"
        )
    installed = round(float(rated_power_mw(park).sum()), 9)  # 5 x 0.66 is 3.3000000000000003
    for window in spec.curtail:
        if window.level.mw(installed) > installed * (1 + 1e-12):
            raise InputError(
                "curtail",
                "level",
                str(window),
                f"at most the installed power of {park.source}, {installed:g} MW",
            )
    if spec.curtail_level.mw(installed) > installed * (1 + 1e-12):
        raise InputError(
            "curtail_level",
            "value",
            str(spec.curtail_level),
            f"at most the installed power of {park.source}, {installed:g} MW",
        )
    wind_seq, turbine_seq, curtail_seq = np.random.SeedSequence(spec.seed).spawn(3)
    time = np.datetime64(spec.start, "s") + np.arange(n) * np.timedelta64(spec.step_s, "s")
    if spec.measured is not None:
        wind = np.round(measured_wind_ms(spec.measured)[:n, None], 3)
    else:
        wind = _synthetic_wind_ms(spec, n, len(names), wind_seq, turbine_seq)
    limit, curtailed, windows = curtailment(
        time, spec, installed, np.random.default_rng(curtail_seq)
    )
    p_request: FloatArray | None = None
    expected = limit.copy()
    if spec.p_request_share is not None or spec.q_fraction is not None:
        po = park_available_mw(park_fleet(park), wind)
        expected = np.minimum(expected, po)
        if spec.p_request_share is not None:
            p_request = np.round(spec.p_request_share * po, 6)
    if spec.p_request_mw is not None:
        p_request = np.full(n, float(spec.p_request_mw))
    if p_request is not None:
        expected = np.minimum(expected, p_request)
    if spec.q_fraction is not None:
        q = np.round(spec.q_fraction * expected, 6)
    else:
        q = np.full(n, 0.0 if spec.q_request_mvar is None else float(spec.q_request_mvar))
    columns = tuple(f"wind_ms:{name}" for name in names) if spec.per_turbine else ("wind_ms",)
    return SyntheticSeries(
        spec=spec,
        park_source=park.source,
        time=time,
        wind_columns=columns,
        wind_ms=wind,
        p_limit_mw=limit if spec.writes_limit else None,
        p_request_mw=p_request,
        q_request_mvar=q,
        curtailed=curtailed,
        installed_mw=installed,
        random_windows=windows,
    )


# ---- the model's parts


def _synthetic_wind_ms(
    spec: SeriesSpec,
    n: int,
    n_turbine: int,
    wind_seq: np.random.SeedSequence,
    turbine_seq: np.random.SeedSequence,
) -> FloatArray:
    """The winds of the AR(1) Weibull model (module docstring), (steps, columns) [m/s]."""
    phi = spec.ar1 ** (spec.step_s / STEP_S)  # the same process sampled every step_s
    phi_z = gaussian_correlation(phi, spec.weibull_k)
    z = gaussian_ar1(np.random.default_rng(wind_seq), n, 1, phi_z)
    if spec.per_turbine:
        r = gaussian_correlation(spec.turbine_correlation, spec.weibull_k)
        e = gaussian_ar1(np.random.default_rng(turbine_seq), n, n_turbine, phi_z)
        z = math.sqrt(r) * z + math.sqrt(1.0 - r) * e
    scale = weibull_scale_ms(spec.mean_wind_ms, spec.weibull_k)
    return np.round(weibull_from_gaussian(z, spec.weibull_k, scale), 3)


def park_available_mw(fleet: Fleet, wind_ms: FloatArray) -> FloatArray:
    """The park's Po at every step [MW]: the sum over the turbines of each one's Po (eq. (6),
    its model at its wind; ``wind_ms`` has one column for the park or one per turbine). Each
    model is evaluated once per distinct wind speed (the winds are rounded to 1 mm/s: a year
    holds some 10^4 distinct values, against 10^5-10^6 cells)."""
    from windcli.turbine.operating import available_power_mw

    speeds, index = np.unique(wind_ms, return_inverse=True)
    index = index.reshape(wind_ms.shape)
    po = np.zeros(wind_ms.shape[0])
    for model, turbines in fleet.groups():  # one evaluation per distinct model
        table = available_power_mw(model, speeds)[0]
        if wind_ms.shape[1] == 1:
            po += turbines.size * table[index[:, 0]]
        else:
            po += table[index[:, turbines]].sum(axis=1)
    return po


def weibull_scale_ms(mean_wind_ms: float, k: float) -> float:
    """The Weibull scale c of a mean wind: mean = c Gamma(1 + 1/k) [m/s]."""
    return float(mean_wind_ms / math.gamma(1.0 + 1.0 / k))


def gaussian_ar1(rng: np.random.Generator, n: int, m: int, phi: float) -> FloatArray:
    """``m`` independent stationary AR(1) columns of unit variance and lag-one correlation
    ``phi``, ``n`` steps: z_0 = e_0, z_t = phi z_(t-1) + sqrt(1 - phi^2) e_t (a linear filter
    along time, scipy.signal.lfilter)."""
    from scipy.signal import lfilter

    e = rng.standard_normal((n, m))
    x = e * math.sqrt(1.0 - phi * phi)
    x[0] = e[0]  # the first value from the stationary distribution
    return np.asarray(lfilter([1.0], [1.0, -phi], x, axis=0), dtype=float)


def weibull_from_gaussian(z: FloatArray, k: float, scale_ms: float) -> FloatArray:
    """The Weibull(k, c) quantile of Phi(z): c (-ln(1 - Phi(z)))^(1/k), with 1 - Phi(z) =
    Phi(-z) taken as a logarithm (scipy.special.log_ndtr) so that no tail rounds to 0 or 1."""
    from scipy.special import log_ndtr

    return np.asarray(scale_ms * (-log_ndtr(-np.asarray(z))) ** (1.0 / k), dtype=float)


def weibull_correlation(rho_z: float, k: float) -> float:
    """The correlation of two Weibull(k) values whose Gaussian scores correlate by ``rho_z``
    (the scale does not matter), by Gauss-Hermite quadrature over the bivariate normal."""
    x, w = np.polynomial.hermite_e.hermegauss(_NODES)
    w = w / w.sum()
    g = weibull_from_gaussian(x, k, 1.0)
    mean = w @ g
    var = w @ g**2 - mean**2
    z2 = rho_z * x[:, None] + math.sqrt(max(0.0, 1.0 - rho_z * rho_z)) * x[None, :]
    cov = w @ (g[:, None] * weibull_from_gaussian(z2, k, 1.0)) @ w - mean**2
    return float(cov / var)


def gaussian_correlation(rho: float, k: float) -> float:
    """The Gaussian correlation whose Weibull(k) image is ``rho`` (inverse of
    :func:`weibull_correlation`, which is increasing, 0 at 0 and 1 at 1)."""
    from scipy.optimize import brentq

    if rho <= 0.0 or rho >= 1.0:
        return float(rho)
    return float(brentq(lambda r: weibull_correlation(r, k) - rho, rho, 1.0, xtol=1e-12))


def curtailment(
    time: npt.NDArray[np.datetime64],
    spec: SeriesSpec,
    installed_mw: float,
    rng: np.random.Generator,
) -> tuple[FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    """The P limit of every step [MW] (the lowest level of the windows it lies in, else the
    installed power), the curtailed mask, and the random windows (first step, end step)."""
    n = time.size
    limit = np.full(n, installed_mw)
    hour = (time - time.astype("datetime64[D]")).astype(np.float64) / 3600.0
    for window in spec.curtail:
        a, b = window.start_h % 24, window.end_h % 24
        inside = (hour >= a) & (hour < b) if a < b else (hour >= a) | (hour < b)
        limit = np.where(inside, np.minimum(limit, window.level.mw(installed_mw)), limit)
    windows = np.zeros((0, 2), dtype=np.int64)
    if spec.curtail_rate_per_day > 0:
        days = n * spec.step_s / 86_400.0
        count = int(rng.poisson(spec.curtail_rate_per_day * days))
        first = np.sort(rng.integers(0, n, count))
        length = max(1, round(spec.curtail_hours * 3600.0 / spec.step_s))
        windows = np.column_stack([first, np.minimum(first + length, n)]).astype(np.int64)
        edges = np.zeros(n + 1, dtype=np.int64)
        np.add.at(edges, windows[:, 0], 1)
        np.add.at(edges, windows[:, 1], -1)
        inside = np.cumsum(edges[:n]) > 0
        limit = np.where(inside, np.minimum(limit, spec.curtail_level.mw(installed_mw)), limit)
    return limit, limit < installed_mw, windows


# ---- checks


def _whole(name: str, value: Any, low: int, high: int) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | np.integer)
        or not low <= value <= high
    ):
        raise InputError(name, "value", value, f"a whole number in [{low}, {high:g}]")


def _real(name: str, value: Any, low: float, high: float) -> None:
    ok = isinstance(value, int | float | np.number) and not isinstance(value, bool)
    if not ok or not math.isfinite(float(value)) or not low <= float(value) <= high:
        raise InputError(name, "value", value, f"a number in [{low:g}, {high:g}]")


def _whole_minutes(start: str) -> bool:
    t = np.datetime64(start, "s")
    return bool((t - t.astype("datetime64[m]")) == np.timedelta64(0, "s"))


def spec_from_options(
    *, curtail: Sequence[str] = (), curtail_level: str | None = None, **values: Any
) -> SeriesSpec:
    """A :class:`SeriesSpec` from plain values (the windows and level as text); with measured
    winds and no number of steps, the whole record."""
    measured = values.get("measured")
    if measured is not None:
        defaults = SeriesSpec()
        for key in ("weibull_k", "mean_wind_ms", "ar1", "turbine_correlation"):
            # a value other than the default (the command line passes the defaults)
            if values.get(key) is not None and values[key] != getattr(defaults, key):
                raise ParameterError(f"{{{key}}} shapes the synthetic winds, not {{measured}}")
        if measured in MEASURED and values.get("steps") is None:
            values["steps"] = MEASURED[measured][2]
    windows = tuple(parse_window(w, "curtail") for w in curtail)
    extra: dict[str, Any] = {"curtail": windows}
    if curtail_level is not None:
        extra["curtail_level"] = parse_level(curtail_level, "curtail_level")
    return SeriesSpec(**{k: v for k, v in values.items() if v is not None}, **extra)

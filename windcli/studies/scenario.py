"""Study files of the scenario kind: a park, scenarios, the outputs wanted, and claims.

A study file (TOML, docs/studies.md) holds no physics: it names a park, a set of scenarios
(explicit ``[[scenario]]`` tables, a ``[grid]`` product of values, or a ``[series]`` of time
steps), the methods to compare (the optimum of eqs. (1)-(9), and today's rules of
:mod:`windcli.dispatch.rules`), figures, and claims that the runner checks and reports ("holds"
or "fails", with the figure that decides it). The runner calls the dispatch as any user would.

Every scenario key (and ``[defaults]``):

========================  ==============================================================
``name``                  scenario name (explicit scenarios; grid/series ones are generated)
``p_mw``, ``q_mvar``      the request at the PCC [MW, MVAr]
``case`` / ``weights``    the paper's case ("a", "b") or [p1, p2, p3]; ``p1``, ``p2``, ``p3``
                          override one weight (for a grid over p3)
``wind_ms``               wind speed, one value or one per turbine [m/s]
``wind_factors``          multiplies ``wind_ms`` per turbine (a wake deficit along a feeder)
``wind_direction_deg``    with one ``wind_ms`` (the free stream): each turbine's wind behind the
                          wakes of the others (windcli/resource/wake.py, PyWake; needs x_m, y_m)
``wake_model`` ...        with ``wind_direction_deg``: ``wake_model``, ``wake_superposition``,
                          ``wake_expansion``, ``direction_sigma_deg``, ``turbulence_intensity``
                          as the options of the same names (docs/wake.md)
``available_mw``          available power instead of wind, one value or per turbine [MW]
``solver``                a dispatch solver (ipm, scp, socp, ipopt)
``deload_search``         widen the deloaded range when the request is below it (sec. II-C)
``allow_stop``            start/stop turbines (windcli.dispatch.variants.startstop); ``min_running``
``rules``                 rules to evaluate beside the optimum (even, proportional, fixed_q)
``paper``                 a table of published numbers: column name -> value
========================  ==============================================================
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windcli.core import shipped
from windcli.core.errors import InputError
from windcli.core.io import check_name
from windcli.core.types import FloatArray
from windcli.core.validate import MAX_POINTS, check_work

SCENARIO_KEYS = {
    "name",
    "p_mw",
    "p_limit_mw",  # a curtailment cap (docs/dispatch-problem.md, "Request kinds")
    "q_mvar",
    "case",
    "weights",
    "p1",
    "p2",
    "p3",
    "wind_ms",
    "wind_factors",
    "wind_direction_deg",
    "wake_model",
    "wake_superposition",
    "wake_expansion",
    "direction_sigma_deg",
    "turbulence_intensity",
    "available_mw",
    "solver",
    "deload_search",
    "allow_stop",
    "min_running",
    "rules",
    "objective",
    "paper",
}
TOP_KEYS = {"study", "defaults", "grid", "scenario", "series", "chart", "figure", "claim"}
#: a P-Q chart at the PCC per wind speed (windcli/capability/chart.py, docs/capability.md)
CHART_KEYS = {"wind_ms", "v_grid_pu", "points", "q_capability"}
STUDY_KEYS = {"name", "kind", "title", "description", "park"}
#: what a scenario study writes in its --out folder (the folder is replaced as one set)
OUTPUT_FILES = (
    "results.csv",
    "results.md",
    "report.md",
    "claims.json",
    "energy.csv",
    "*.png",
    "*.svg",
    "*.pdf",
)
SERIES_KEYS = {
    "synthetic",
    "measured",
    "hours",
    "every",
    "seed",
    "curtailed_share",
    "curtailment",
    "pf",
}
FIGURE_KEYS = {"name", "title", "x", "y", "by", "xscale", "yscale", "xlabel", "ylabel"}
CLAIM_KEYS = {
    "text",
    "kind",
    "x",
    "y",
    "direction",
    "method",
    "column",
    "equals",
    "columns",
    "tol",
    "scenario",
    "items",
    "wind_ms",
    "p_mw",
    "q_mvar",
}
CLAIM_KINDS = ("monotone", "all", "includes", "optimum_best", "ordered", "inside")
#: the directions a claim kind reads (check_claim); any other word would be read as the other one
CLAIM_DIRECTIONS = {
    "monotone": ("increasing", "decreasing"),
    "ordered": ("non_increasing", "non_decreasing"),
}
#: matplotlib's axis scales a figure may name
AXIS_SCALES = ("linear", "log", "symlog", "logit")


@dataclass(frozen=True)
class Scenario:
    """One dispatch to run (already merged with the defaults)."""

    name: str
    values: Mapping[str, Any]
    paper: Mapping[str, float] = field(default_factory=dict)
    time_h: float | None = None  #: for series scenarios: hours from the start
    step_h: float | None = None  #: for series scenarios: the duration the step stands for


@dataclass(frozen=True)
class StudySpec:
    name: str
    title: str
    description: str
    source: str
    park_path: Path
    scenarios: tuple[Scenario, ...]
    figures: tuple[Mapping[str, Any], ...]
    claims: tuple[Mapping[str, Any], ...]
    series: bool
    chart: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Claim:
    text: str
    holds: bool
    detail: str


@dataclass(frozen=True)
class StudyRun:
    spec: StudySpec
    columns: tuple[str, ...]
    rows: tuple[dict[str, Any], ...]
    claims: tuple[Claim, ...]
    energy: tuple[dict[str, Any], ...] = ()

    @property
    def all_claims_hold(self) -> bool:
        return all(c.holds for c in self.claims)


# ---- reading


def _unknown(source: str, where: str, keys: Any, known: set[str]) -> None:
    import difflib

    for k in keys:
        if k not in known:
            near = difflib.get_close_matches(str(k), sorted(known), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise InputError(
                source, f"{where}{k}", k, f"a known key{hint}: {', '.join(sorted(known))}"
            )


def _table(source: str, doc: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    v = doc.get(key, {})
    if not isinstance(v, Mapping):
        raise InputError(source, key, v, "a table")
    return v


def _tables(source: str, doc: Mapping[str, Any], key: str) -> list[Mapping[str, Any]]:
    v = doc.get(key, [])
    if not isinstance(v, list) or not all(isinstance(t, Mapping) for t in v):
        raise InputError(source, key, v, f"an array of tables ([[{key}]])")
    return v


def read_study(doc: Mapping[str, Any], source: str, base_dir: Path | None) -> StudySpec:
    """A :class:`StudySpec` from a parsed study file; InputError names the key on bad input."""
    _unknown(source, "", doc.keys(), TOP_KEYS)
    study = _table(source, doc, "study")
    _unknown(source, "study.", study.keys(), STUDY_KEYS)
    name = check_name(source, "study.name", study.get("name"))  # a folder name: results/NAME
    park = study.get("park", "paper_park.toml")
    if not isinstance(park, str):
        raise InputError(source, "study.park", park, "a park file name or path")
    park_path = _resolve_park(park, base_dir)
    if park_path is None:
        raise InputError(source, "study.park", park, "a park in data/ or a path to a park file")
    defaults = dict(_table(source, doc, "defaults"))
    _unknown(source, "defaults.", defaults.keys(), SCENARIO_KEYS - {"name", "paper"})
    _check_objective(source, "defaults.objective", defaults)
    scenarios: list[Scenario] = []
    for i, sc in enumerate(_tables(source, doc, "scenario")):
        _unknown(source, f"scenario[{i}].", sc.keys(), SCENARIO_KEYS)
        _check_objective(source, f"scenario[{i}].objective", sc)
        paper = sc.get("paper", {})
        if not isinstance(paper, Mapping):
            raise InputError(source, f"scenario[{i}].paper", paper, "a table of numbers")
        values = {**defaults, **{k: v for k, v in sc.items() if k != "paper"}}
        scenarios.append(Scenario(str(sc.get("name", f"s{i + 1}")), values, dict(paper)))
    grid = _table(source, doc, "grid")
    if grid:
        _unknown(source, "grid.", grid.keys(), SCENARIO_KEYS - {"name", "paper"})
        axes = {k: _grid_values(source, k, v) for k, v in grid.items()}
        check_work(source, "grid", math.prod(len(a) for a in axes.values()), MAX_POINTS, "cells")
        for combo in itertools.product(*axes.values()):
            point = dict(zip(axes, combo, strict=True))
            label = ", ".join(f"{k}={_fmt(v)}" for k, v in point.items())
            scenarios.append(Scenario(label, {**defaults, **point}))
    series = _table(source, doc, "series")
    if series:
        _unknown(source, "series.", series.keys(), SERIES_KEYS)
        scenarios.extend(_series_scenarios(source, series, defaults))
    chart = dict(_table(source, doc, "chart"))
    if chart:
        _unknown(source, "chart.", chart.keys(), CHART_KEYS)
        winds = chart.get("wind_ms", [12.0])
        winds = winds if isinstance(winds, list) else [winds]
        for w in winds:
            _number(source, "chart.wind_ms", w, 0.0, 100.0)
        chart["wind_ms"] = [float(w) for w in winds]
        v = chart.get("v_grid_pu", 1.0)
        chart["v_grid_pu"] = _number(source, "chart.v_grid_pu", v, 0.5, 1.5)
        chart["points"] = int(_number(source, "chart.points", chart.get("points", 9), 2, 200))
        if chart.get("q_capability", "box") not in ("box", "machine"):
            raise InputError(
                source, "chart.q_capability", chart["q_capability"], '"box" or "machine"'
            )
    if not scenarios and not chart:
        scenarios.append(Scenario("default", defaults))
    for scen in scenarios:
        _check_scenario(source, scen)
    _check_per_turbine(source, scenarios, park_path)
    figures = _tables(source, doc, "figure")
    for i, f in enumerate(figures):
        _unknown(source, f"figure[{i}].", f.keys(), FIGURE_KEYS)
        for key in ("name", "x", "y"):
            if key not in f:
                raise InputError(source, f"figure[{i}].{key}", None, "a value (it is required)")
        check_name(source, f"figure[{i}].name", f["name"])  # figure NAME.png in --out
        for key in ("xscale", "yscale"):
            if key in f and f[key] not in AXIS_SCALES:
                raise InputError(source, f"figure[{i}].{key}", f[key], f"one of {AXIS_SCALES}")
    claims = _tables(source, doc, "claim")
    for i, c in enumerate(claims):
        _unknown(source, f"claim[{i}].", c.keys(), CLAIM_KEYS)
        if c.get("kind") not in CLAIM_KINDS:
            raise InputError(source, f"claim[{i}].kind", c.get("kind"), f"one of {CLAIM_KINDS}")
        if not isinstance(c.get("text"), str):
            raise InputError(source, f"claim[{i}].text", c.get("text"), "a sentence")
        directions = CLAIM_DIRECTIONS.get(c["kind"], ())
        if "direction" in c and c["direction"] not in directions:
            expected = f"one of {directions}" if directions else f"no direction for {c['kind']}"
            raise InputError(source, f"claim[{i}].direction", c["direction"], expected)
    return StudySpec(
        name=name,
        title=str(study.get("title", name)),
        description=str(study.get("description", "")),
        source=source,
        park_path=park_path,
        scenarios=tuple(scenarios),
        figures=tuple(figures),
        claims=tuple(claims),
        series=bool(series),
        chart=chart,
    )


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _resolve_park(name: str, base_dir: Path | None) -> Path | None:
    candidates = [Path(name)] if Path(name).is_absolute() else []
    if base_dir is not None:
        candidates.append(base_dir / name)
    candidates.append(Path(str(shipped.files("windcli.data").joinpath(name))))
    for p in candidates:
        if p.is_file():
            return p
    return None


def _grid_values(source: str, key: str, v: Any) -> list[Any]:
    if isinstance(v, list) and v:
        check_work(source, f"grid.{key}", len(v), MAX_POINTS, "values")
        return v
    for lo, hi, space, top in (
        ("log_from", "log_to", np.logspace, 300.0),
        ("from", "to", np.linspace, 1e9),
    ):
        if isinstance(v, Mapping) and {lo, hi, "num"} <= set(v):
            _unknown(source, f"grid.{key}.", v.keys(), {lo, hi, "num"})
            a = _number(source, f"grid.{key}.{lo}", v[lo], -top, top)
            b = _number(source, f"grid.{key}.{hi}", v[hi], -top, top)
            num = v["num"]
            if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= MAX_POINTS:
                raise InputError(
                    source, f"grid.{key}.num", num, f"a whole number of points in [1, {MAX_POINTS}]"
                )
            return [float(x) for x in space(a, b, num)]
    raise InputError(
        source, f"grid.{key}", v, "a non-empty list, {from, to, num} or {log_from, log_to, num}"
    )


def _wake_settings(v: Mapping[str, Any]) -> Any:
    """The WakeSettings of a scenario's wake keys (None: none given, the default)."""
    from windcli.resource.wake import WAKE_PARAMETERS, settings_from

    return settings_from(**{k: v[k] for k in WAKE_PARAMETERS if k in v})


def _check_wake(source: str, where: str, v: Mapping[str, Any]) -> None:
    """The wake keys: only with ``wind_direction_deg``, each a valid setting."""
    from windcli.resource.wake import WAKE_PARAMETERS

    given = [k for k in WAKE_PARAMETERS if k in v]
    if given and "wind_direction_deg" not in v:
        raise InputError(source, where + given[0], v[given[0]], "only with wind_direction_deg")
    try:
        _wake_settings(v)
    except InputError as e:  # named by the library's parameter: the key of the same name
        raise InputError(source, where + e.source, e.value, e.expected) from None


def _number(source: str, key: str, v: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(source, key, v, "a finite number")
    if not lo <= v <= hi:
        raise InputError(source, key, v, f"a number in [{lo:g}, {hi:g}]")
    return float(v)


def _check_scenario(source: str, sc: Scenario) -> None:
    where = f"scenario '{sc.name}'."
    v = sc.values
    for key in ("p_mw", "q_mvar"):
        if key in v:
            _number(source, where + key, v[key], -1e5, 1e5)
    if "p_limit_mw" in v:
        _number(source, where + "p_limit_mw", v["p_limit_mw"], 0.0, 1e5)
    for key in ("p1", "p2", "p3"):
        if key in v:
            _number(source, where + key, v[key], 0.0, 1e9)
    if "case" in v and v["case"] not in ("a", "b"):
        raise InputError(source, where + "case", v["case"], '"a" or "b"')
    if "weights" in v:
        w = v["weights"]
        if not isinstance(w, list) or len(w) != 3:
            raise InputError(source, where + "weights", w, "three numbers [p1, p2, p3]")
        for x in w:
            _number(source, where + "weights", x, 0.0, 1e9)
    for key in ("wind_ms", "available_mw", "wind_factors"):
        if key in v:
            vals = v[key] if isinstance(v[key], list) else [v[key]]
            top = 200.0 if key == "wind_ms" else 1e5  # m/s: the bound of windcli dispatch --wind
            for x in vals:
                _number(source, where + key, x, 0.0, top)
    if "wind_direction_deg" in v:
        _number(source, where + "wind_direction_deg", v["wind_direction_deg"], 0.0, 360.0)
        if isinstance(v.get("wind_ms", 12.0), list):
            raise InputError(source, where + "wind_ms", v["wind_ms"], "one free-stream speed")
    _check_wake(source, where, v)
    if "wind_ms" in v and "available_mw" in v:
        raise InputError(source, where + "available_mw", v["available_mw"], "not with wind_ms")
    for key in ("deload_search", "allow_stop"):
        if key in v and not isinstance(v[key], bool):
            raise InputError(source, where + key, v[key], "true or false")
    if "rules" in v:
        from windcli.dispatch.rules import RULES

        rules = v["rules"]
        if not isinstance(rules, list) or any(r not in RULES for r in rules):
            raise InputError(source, where + "rules", rules, f"a list of {', '.join(RULES)}")
    if "min_running" in v and (
        isinstance(v["min_running"], bool) or not isinstance(v["min_running"], int)
    ):
        raise InputError(source, where + "min_running", v["min_running"], "a whole number")


def _check_per_turbine(source: str, scenarios: Sequence[Scenario], park_path: Path) -> None:
    """A list of wind speeds, available powers or wind factors has one value, or one per turbine
    of the park."""
    lists = [
        (sc, key)
        for sc in scenarios
        for key in ("wind_ms", "available_mw", "wind_factors")
        if isinstance(sc.values.get(key), list) and len(sc.values[key]) != 1
    ]
    if not lists:
        return
    from windcli.network.park import load_park

    n = load_park(park_path).n_turbine
    for sc, key in lists:
        if len(sc.values[key]) != n:
            raise InputError(
                source,
                f"scenario '{sc.name}'.{key}",
                sc.values[key],
                f"one value or one per turbine of {park_path.name} ({n})",
            )


# ---- a synthetic year


def synthetic_wind_ms(hours: int, seed: int) -> np.ndarray:
    """A synthetic hourly wind speed series [m/s]: Weibull(k = 2, c = 8.5 m/s) marginal with an
    hourly autocorrelation of 0.95 (a Gaussian AR(1) mapped through the Weibull quantile), a
    common onshore/offshore-coast shape. Synthetic, seeded and reproducible; it stands in for a
    measured year (none is shipped)."""
    from scipy import special

    rng = np.random.default_rng(seed)
    rho = 0.95
    z = np.empty(hours)
    z[0] = rng.standard_normal()
    eps = rng.standard_normal(hours) * math.sqrt(1.0 - rho**2)
    for t in range(1, hours):  # AR(1): a loop over time steps, not over turbines
        z[t] = rho * z[t - 1] + eps[t]
    u = 0.5 * (1.0 + special.erf(z / math.sqrt(2.0)))
    u = np.clip(u, 1e-12, 1 - 1e-12)
    return 8.5 * (-np.log1p(-u)) ** 0.5


def _check_objective(source: str, field: str, table: Mapping[str, Any]) -> None:
    """A study's ``objective`` is one of the dispatch's (windcli/dispatch/solve.py)."""
    from windcli.dispatch.least_loss import OBJECTIVES

    if "objective" in table and table["objective"] not in OBJECTIVES:
        raise InputError(source, field, table["objective"], f"one of {', '.join(OBJECTIVES)}")


def _series_scenarios(
    source: str, series: Mapping[str, Any], defaults: Mapping[str, Any]
) -> list[Scenario]:
    wind, step_h = _series_wind(source, series)
    n = wind.size
    every = int(_number(source, "series.every", series.get("every", 1), 1, n))
    seed = int(_number(source, "series.seed", series.get("seed", 1), 0, 2**31))
    share = _number(source, "series.curtailed_share", series.get("curtailed_share", 0.2), 0, 1)
    curtail = _number(source, "series.curtailment", series.get("curtailment", 0.8), 0, 1)
    pf = _number(source, "series.pf", series.get("pf", 0.95), 0.01, 1.0)
    rng = np.random.default_rng(seed + 1)
    curtailed = rng.random(n) < share
    tan_phi = math.tan(math.acos(pf))
    out = []
    for t in range(0, n, every):
        out.append(
            Scenario(
                f"t={t * step_h:g}h",
                {
                    **defaults,
                    "wind_ms": float(wind[t]),
                    "_p_share": curtail if curtailed[t] else 1.0,
                    "_tan_phi": tan_phi,
                },
                time_h=float(t * step_h),
                step_h=float(every * step_h),
            )
        )
    return out


def _series_wind(source: str, series: Mapping[str, Any]) -> tuple[np.ndarray, float]:
    """The series' winds [m/s] and their step [h]: the synthetic hourly year (``synthetic =
    "year-hourly"``, ``hours`` of it) or, with ``measured = "pywake"``, PyWake's measured
    10-minute record (windcli/resource/measured.py; ``hours`` of it, default all)."""
    if "measured" in series:
        from windcli.resource.measured import MEASURED, measured_wind_ms

        if "synthetic" in series:
            raise InputError(source, "series.measured", series["measured"], "no series.synthetic")
        if series["measured"] not in MEASURED:
            raise InputError(source, "series.measured", series["measured"], f"{sorted(MEASURED)}")
        wind = measured_wind_ms(series["measured"])
        hours = _number(
            source, "series.hours", series.get("hours", wind.size / 6), 1, wind.size / 6
        )
        return wind[: round(hours * 6)], 1.0 / 6.0
    if series.get("synthetic", "year-hourly") != "year-hourly":
        raise InputError(source, "series.synthetic", series.get("synthetic"), '"year-hourly"')
    hours = int(_number(source, "series.hours", series.get("hours", 8760), 1, 87600))
    seed = int(_number(source, "series.seed", series.get("seed", 1), 0, 2**31))
    return synthetic_wind_ms(hours, seed), 1.0


# ---- running


def is_scenario_study(doc: Mapping[str, Any]) -> bool:
    """A study document of the scenario kind (``[study] kind = "scenarios"``)."""
    meta = doc.get("study")
    return isinstance(meta, Mapping) and meta.get("kind") == "scenarios"


def load_study_doc(name_or_path: str) -> tuple[dict[str, Any], str, Path | None]:
    """A shipped study by name or a study file by path: (document, source, folder)."""
    from windcli.core.io import read_input_text
    from windcli.core.validate import parse_toml
    from windcli.studies.runner import study_names

    path = Path(name_or_path)
    if path.suffix == ".toml" and (path.exists() or path.is_symlink()):
        text, source, base = read_input_text(path, "study file (TOML)"), str(path), path.parent
    elif name_or_path in study_names():
        res = shipped.files("windcli.studydefs").joinpath(f"{name_or_path}.toml")
        text, source, base = res.read_text(encoding="utf-8"), f"studies/{name_or_path}.toml", None
    else:
        raise InputError(
            "study", "name", name_or_path, f"one of {study_names()} or a study file path (.toml)"
        )
    return parse_toml(text, source), source, base


def load_study_file(name_or_path: str) -> StudySpec:
    """A study of the scenario kind, checked (an InputError names the first bad key)."""
    doc, source, base = load_study_doc(name_or_path)
    if not is_scenario_study(doc):
        raise InputError(source, "study.kind", doc.get("study", {}).get("kind"), '"scenarios"')
    return read_study(doc, source, base)


def _weights(v: Mapping[str, Any]) -> Any:
    from windcli.dispatch import Weights

    w = Weights(*v["weights"]) if "weights" in v else Weights.case(v.get("case", "a"))
    return Weights(float(v.get("p1", w.p1)), float(v.get("p2", w.p2)), float(v.get("p3", w.p3)))


def run_study(spec: StudySpec) -> StudyRun:
    """Run every scenario with every method; check the claims."""
    from windcli.dispatch import Request, resolve_availability
    from windcli.network.park import load_park

    park = load_park(spec.park_path)
    from windcli.dispatch.tolerance import default_tolerance

    tol = default_tolerance(park)
    rows: list[dict[str, Any]] = []
    for sc in spec.scenarios:
        v = sc.values
        weights = _weights(v)
        wind = v.get("wind_ms")
        avail_mw = v.get("available_mw")
        if avail_mw is None and wind is None:
            wind = 12.0
        if wind is not None and "wind_direction_deg" in v:
            from windcli.resource.wake import wake_availability

            wa = wake_availability(
                park, float(wind), float(v["wind_direction_deg"]), wake=_wake_settings(v)
            )
            avail = resolve_availability(park, wind_ms=list(wa.effective_wind_ms))
        elif wind is not None:
            w_arr = np.broadcast_to(np.asarray(wind, dtype=float), (park.n_turbine,)).copy()
            if "wind_factors" in v:
                w_arr = w_arr * np.broadcast_to(
                    np.asarray(v["wind_factors"], dtype=float), (park.n_turbine,)
                )
            avail = resolve_availability(park, wind_ms=list(w_arr))
        else:
            a = np.broadcast_to(np.asarray(avail_mw, dtype=float), (park.n_turbine,))
            avail = resolve_availability(park, available_mw=list(a))
        if "_p_share" in v:  # a series step: the request follows the available power
            p_req = float(v["_p_share"]) * float(np.sum(avail.p_max_mw)) * 0.97  # ~3 % losses
            request = Request(p_req, v["_tan_phi"] * p_req)
        else:
            limit = v.get("p_limit_mw")
            p_set = v.get("p_mw", None if limit is not None else 2.5)
            request = Request.of(
                None if p_set is None else float(p_set),
                float(v.get("q_mvar", 1.0)),
                None if limit is None else float(limit),
            )
        # judged as windcli dispatch judges: the grid codes' set-point accuracy
        # (windcli/dispatch/tolerance.py), the optimum and the rules alike
        met = {"met_tol_mw": tol.p_mw, "met_tol_mvar": tol.q_mvar}
        rows.append(_optimum_row(park, sc, request, weights, avail, v, met))
        from windcli.dispatch.rules import apply_rule

        for rule in v.get("rules", []):
            r = apply_rule(
                park,
                request,
                weights,
                avail,
                rule,
                met_tol_mw=met["met_tol_mw"],
                met_tol_mvar=met["met_tol_mvar"],
            )
            rows.append(_rule_row(park, sc, request, weights, avail, r))
    if spec.chart:
        rows.extend(_chart_rows(park, spec.chart))
    columns = _columns(rows)
    claims = tuple(check_claim(c, rows) for c in spec.claims)
    energy = tuple(_energy(rows)) if spec.series else ()
    return StudyRun(spec, columns, tuple(rows), claims, energy)


def _chart_rows(park: Any, chart: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row per (wind speed, PCC P) of the P-Q chart: the Q range and its binding limits."""
    from windcli.capability.chart import capability_chart
    from windcli.dispatch import resolve_availability

    rows: list[dict[str, Any]] = []
    nan = float("nan")
    for w in chart["wind_ms"]:
        avail = resolve_availability(park, wind_ms=[w])
        c = capability_chart(
            park,
            avail,
            v_grid_pu=(chart["v_grid_pu"],),
            n_points=chart["points"],
            q_capability=chart.get("q_capability", "box"),
        )
        for pt in c.points:
            rows.append(
                {
                    "scenario": f"wind_ms={w:g}",
                    "method": "chart",
                    "wind_ms": w,
                    "v_grid_pu": pt.v_grid_pu,
                    "p_mw": pt.p_mw,
                    "q_min_mvar": nan if pt.q_min_mvar is None else pt.q_min_mvar,
                    "q_max_mvar": nan if pt.q_max_mvar is None else pt.q_max_mvar,
                    "limit_q_min": "" if pt.limit_q_min is None else _limit_name(pt.limit_q_min),
                    "limit_q_max": "" if pt.limit_q_max is None else _limit_name(pt.limit_q_max),
                    "delivered": pt.delivered,
                    "status": "optimal" if pt.delivered else (pt.reason or "not delivered"),
                }
            )
    return rows


def _limit_name(lim: Any) -> str:
    return f"{getattr(lim, 'kind', lim)}@{getattr(lim, 'where', '')}"


def _base_row(sc: Scenario, request: Any, weights: Any, method: str) -> dict[str, Any]:
    row: dict[str, Any] = {"scenario": sc.name, "method": method}
    if sc.time_h is not None:
        row["time_h"] = sc.time_h
        row["step_h"] = sc.step_h
    row.update(
        p1=weights.p1,
        p2=weights.p2,
        p3=weights.p3,
        p_request_mw=request.p_mw,
        q_request_mvar=request.q_mvar,
    )
    return row


def _optimum_row(
    park: Any,
    sc: Scenario,
    request: Any,
    weights: Any,
    avail: Any,
    v: Mapping[str, Any],
    met: Mapping[str, float],
) -> dict[str, Any]:
    from windcli.dispatch import solve_dispatch

    # eq. (1) with no losses burnt (the default, docs/dispatch-problem.md) or as written
    # ("paper"): a study whose claims compare eq. (1) across methods asks for the latter
    kwargs: dict[str, Any] = {
        "solver": v.get("solver", "ipm"),
        "objective": v.get("objective", "least-loss"),
        **met,
    }
    extra: dict[str, Any] = {}
    if v.get("allow_stop"):
        from windcli.dispatch.variants.startstop import dispatch_with_start_stop

        s = dispatch_with_start_stop(
            park, request, weights, avail, min_running=int(v.get("min_running", 1)), **kwargs
        )
        r = s.result
        extra["stopped"] = ";".join(s.stopped_names)
    elif v.get("deload_search"):
        from windcli.dispatch.variants.deload import dispatch_with_deload_search

        r, search = dispatch_with_deload_search(park, request, weights, avail, **kwargs)
        extra["moved_to_deeper_curve"] = ";".join(search.moved)
    else:
        r = solve_dispatch(park, request, weights, avail, **kwargs)
    row = _base_row(sc, request, weights, "optimum")
    ok = r.success
    nan = float("nan")
    limits = "" if r.verdict is None else ";".join(f"{x.label}@{x.where}" for x in r.verdict.limits)
    row.update(
        status=r.status.value,
        request_met=r.request_met,
        shortfall_p_mw=r.shortfall_p_mw if ok else nan,
        shortfall_q_mvar=r.shortfall_q_mvar if ok else nan,
        abs_shortfall_p_mw=abs(r.shortfall_p_mw) if ok else nan,
        abs_shortfall_q_mvar=abs(r.shortfall_q_mvar) if ok else nan,
        pcc_p_mw=r.pcc_p_mw if ok else nan,
        pcc_q_mvar=r.pcc_q_mvar if ok else nan,
        losses_kw=r.losses_kw if ok else nan,
        objective=r.objective if ok else nan,
        # the two sides of eq. (1): p1 dP^2 + p2 dQ^2, and sum L^2 unweighted [pu^2]
        deviation_pu2=r.objective_terms[0] + r.objective_terms[1] if ok else nan,
        loss_sq_pu2=float(np.sum(np.square(r.x[problem_loss_slice(park)])))
        if (ok and r.x is not None)
        else nan,
        v_max_pu=float(np.max(r.bus_v_pu)) if ok else nan,
        v_min_pu=float(np.min(r.bus_v_pu)) if ok else nan,
        n_running=int(np.count_nonzero(r.is_running)),
        available_mw=float(np.sum(avail.p_max_mw)),
        limits=limits,
        **extra,
    )
    _turbine_columns(row, park, r.p_mw if ok else None, r.q_mvar if ok else None, avail)
    return row


def problem_loss_slice(park: Any) -> slice:
    """The line-loss variables L_k in the dispatch problem's layout."""
    from windcli.dispatch.problem import Layout

    n_line = int(np.count_nonzero(park.branch_is_line))
    return Layout(park.n_bus - 1, park.n_turbine, n_line).loss


def _rule_row(
    park: Any, sc: Scenario, request: Any, weights: Any, avail: Any, r: Any
) -> dict[str, Any]:
    row = _base_row(sc, request, weights, r.rule)
    row.update(
        status="power_flow" if r.converged else "power_flow_failed",
        request_met=r.request_met,
        shortfall_p_mw=r.shortfall_p_mw,
        shortfall_q_mvar=r.shortfall_q_mvar,
        abs_shortfall_p_mw=abs(r.shortfall_p_mw),
        abs_shortfall_q_mvar=abs(r.shortfall_q_mvar),
        pcc_p_mw=r.pcc_p_mw,
        pcc_q_mvar=r.pcc_q_mvar,
        losses_kw=r.losses_kw,
        objective=r.objective,
        v_max_pu=r.v_max_pu,
        v_min_pu=r.v_min_pu,
        n_running=int(np.count_nonzero(avail.running)),
        available_mw=float(np.sum(avail.p_max_mw)),
        limits="voltage outside limits at " + ";".join(r.buses_out_of_limits)
        if r.buses_out_of_limits
        else "",
    )
    _turbine_columns(row, park, r.p_mw, r.q_mvar, avail)
    return row


def _turbine_columns(row: dict[str, Any], park: Any, p: Any, q: Any, avail: Any) -> None:
    for i, n in enumerate(park.turbine_names):
        row[f"p_mw:{n}"] = float(p[i]) if p is not None else float("nan")
        row[f"q_mvar:{n}"] = float(q[i]) if q is not None else float("nan")
        po = float(avail.p_max_mw[i])
        row[f"p_share:{n}"] = float(p[i]) / po if (p is not None and po > 0) else float("nan")


def _columns(rows: Sequence[Mapping[str, Any]]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(k for r in rows for k in r))


def _energy(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Energy over the series per method [MWh]: requested, delivered, losses, |deviation|."""
    out = []
    for method in dict.fromkeys(r["method"] for r in rows):
        sel = [r for r in rows if r["method"] == method]
        h = np.array([r["step_h"] for r in sel], dtype=float)

        def mwh(
            key: str,
            absolute: bool = False,
            sel: list[Mapping[str, Any]] = sel,
            h: np.ndarray = h,
        ) -> float:
            x = np.array([r[key] for r in sel], dtype=float)
            x = np.abs(x) if absolute else x
            return float(np.nansum(x * h))

        out.append(
            {
                "method": method,
                "steps": len(sel),
                "hours": float(h.sum()),
                "requested_mwh": mwh("p_request_mw"),
                "delivered_mwh": mwh("pcc_p_mw"),
                "losses_mwh": mwh("losses_kw") / 1e3,
                "deviation_mwh": mwh("shortfall_p_mw", absolute=True),
                "steps_not_met": sum(1 for r in sel if not r["request_met"]),
            }
        )
    return out


# ---- claims


def _first_break(y: FloatArray, up: bool, tol: float) -> int | None:
    """The first i where ``y`` falls from y[i] to y[i + 1] by more than ``tol`` (``up``: it
    should not fall) or rises by more (not ``up``: it should not rise); None if nowhere."""
    d = np.diff(y)
    bad = np.flatnonzero(d < -tol) if up else np.flatnonzero(d > tol)
    return int(bad[0]) if bad.size else None


def _select(rows: Sequence[Mapping[str, Any]], claim: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    method = claim.get("method", "optimum")
    sel = [r for r in rows if r["method"] == method]
    if "scenario" in claim:
        sel = [r for r in sel if r["scenario"] == claim["scenario"]]
    return sel


def check_claim(claim: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> Claim:
    """Evaluate one claim on the rows; the detail says which figure decides it."""
    kind, text = claim["kind"], claim["text"]
    tol = float(claim.get("tol", 1e-9))
    try:
        if kind == "monotone":
            sel = sorted(_select(rows, claim), key=lambda r: r[claim["x"]])
            y = np.array([r[claim["y"]] for r in sel], dtype=float)
            up = claim.get("direction", "increasing") == "increasing"
            i = _first_break(y, up, tol)
            if i is not None:
                return Claim(
                    text,
                    False,
                    f"{claim['y']} goes {y[i]:.6g} -> {y[i + 1]:.6g} between "
                    f"{claim['x']} = {sel[i][claim['x']]:g} and {sel[i + 1][claim['x']]:g}",
                )
            return Claim(text, True, f"{claim['y']} {y[0]:.6g} -> {y[-1]:.6g} over {len(y)} points")
        if kind == "all":
            sel = _select(rows, claim)
            want = claim["equals"]
            col = claim["column"]
            bad_rows = [
                r
                for r in sel
                if not (
                    r[col] == want
                    if isinstance(want, bool | str)
                    else abs(float(r[col]) - float(want)) <= tol
                )
            ]
            if bad_rows:
                first = bad_rows[0]
                return Claim(text, False, f"{col} = {first[col]!r} in '{first['scenario']}'")
            return Claim(text, True, f"{col} = {want!r} in all {len(sel)} scenarios")
        if kind == "includes":
            col, items = claim["column"], list(claim["items"])
            for r in _select(rows, claim):
                cell = set(str(r[col]).split(";"))
                missing = [i for i in items if i not in cell]
                if missing:
                    return Claim(
                        text, False, f"'{r['scenario']}': {col} lacks {', '.join(missing)}"
                    )
            return Claim(text, True, f"{col} includes {', '.join(items)}")
        if kind == "inside":
            w = float(claim["wind_ms"])
            pts = sorted(
                (
                    r
                    for r in rows
                    if r["method"] == "chart" and r["wind_ms"] == w and r["delivered"]
                ),
                key=lambda r: r["p_mw"],
            )
            if not pts:
                return Claim(text, False, f"no chart at {w:g} m/s")
            p, q = float(claim["p_mw"]), float(claim["q_mvar"])
            ps = np.array([r["p_mw"] for r in pts])
            want = bool(claim.get("equals", True))  # equals = false: the point must lie outside
            if not ps[0] <= p <= ps[-1]:
                detail = f"P = {p:g} MW outside {ps[0]:.4g}..{ps[-1]:.4g} MW at {w:g} m/s"
                return Claim(text, not want, detail)
            # between chart points the range is interpolated linearly: the chart's Q ends are
            # concave in P over a point spacing, so this is conservative to O(spacing^2)
            lo = float(np.interp(p, ps, [r["q_min_mvar"] for r in pts]))
            hi = float(np.interp(p, ps, [r["q_max_mvar"] for r in pts]))
            inside = lo - tol <= q <= hi + tol
            detail = f"Q range at {p:g} MW, {w:g} m/s: {lo:.4f}..{hi:.4f} MVAr"
            return Claim(text, inside == want, detail)
        if kind == "optimum_best":
            col = claim["column"]
            worst = -math.inf
            where = ""
            for sc in dict.fromkeys(r["scenario"] for r in rows):
                group = [r for r in rows if r["scenario"] == sc]
                opt = [r for r in group if r["method"] == "optimum"]
                others = [
                    r for r in group if r["method"] != "optimum" and r.get("limits", "") == ""
                ]
                for o in others:
                    margin = float(opt[0][col]) - float(o[col])
                    if margin > worst:
                        worst, where = margin, f"{sc} vs {o['method']}"
            if worst > tol:
                return Claim(text, False, f"the optimum's {col} exceeds {where} by {worst:.3g}")
            return Claim(text, True, f"largest optimum - rule {col}: {worst:.3g} ({where})")
        if kind == "ordered":
            cols = list(claim["columns"])
            up = claim.get("direction", "non_increasing") == "non_decreasing"
            for r in _select(rows, claim):
                y = np.array([r[c] for c in cols], dtype=float)
                i = _first_break(y, up, tol)
                if i is not None:
                    return Claim(
                        text,
                        False,
                        f"'{r['scenario']}': {cols[i]} = {y[i]:.6g}, "
                        f"{cols[i + 1]} = {y[i + 1]:.6g}",
                    )
            sep = " <= " if up else " >= "
            return Claim(text, True, f"{sep.join(cols)} in every scenario")
    except KeyError as exc:
        return Claim(text, False, f"column {exc.args[0]!r} is not in the results")
    return Claim(text, False, f"unknown claim kind {kind!r}")


# ---- outputs


def rows_csv(run: StudyRun) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(run.columns), lineterminator="\n", restval="")
    w.writeheader()
    for r in run.rows:
        w.writerow({k: _cell(v) for k, v in r.items()})
    return buf.getvalue()


def _cell(v: Any) -> Any:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.10g}"
    return v


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def c(v: Any) -> str:
        if isinstance(v, float):
            return "-" if not math.isfinite(v) else f"{v:.6g}"
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(c(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


SUMMARY_COLUMNS = (
    "scenario",
    "method",
    "p_request_mw",
    "q_request_mvar",
    "status",
    "request_met",
    "shortfall_p_mw",
    "shortfall_q_mvar",
    "losses_kw",
    "objective",
    "v_max_pu",
    "limits",
)


CHART_COLUMNS = (
    "scenario",
    "v_grid_pu",
    "p_mw",
    "q_min_mvar",
    "q_max_mvar",
    "limit_q_min",
    "limit_q_max",
    "status",
)


def summary_markdown(run: StudyRun, most: int = 60) -> str:
    chart_only = all(r["method"] == "chart" for r in run.rows)
    cols = [c for c in (CHART_COLUMNS if chart_only else SUMMARY_COLUMNS) if c in run.columns]
    rows = run.rows[:most]
    table = _md_table(cols, [[r.get(c, "") for c in cols] for r in rows])
    if len(run.rows) > most:
        table += f"\n\n({len(run.rows) - most} more rows in results.csv)"
    return table


def report_markdown(run: StudyRun, figures: Sequence[str]) -> str:
    spec = run.spec
    out = [f"# {spec.title}", ""]
    if spec.description:
        out += [spec.description, ""]
    out += [f"Study `{spec.name}` ({spec.source}), park `{spec.park_path.name}`.", ""]
    if run.claims:
        out += ["## Claims", ""]
        out += [f"- {'holds' if c.holds else 'FAILS'}: {c.text} ({c.detail})" for c in run.claims]
        out.append("")
    paper_rows = []
    for sc in spec.scenarios:
        for key, value in sc.paper.items():
            mine = next(
                (
                    r.get(key)
                    for r in run.rows
                    if r["scenario"] == sc.name and r["method"] == "optimum"
                ),
                None,
            )
            diff = (float(mine) - float(value)) if isinstance(mine, int | float) else float("nan")
            paper_rows.append([sc.name, key, float(value), mine, diff])
    if paper_rows:
        out += ["## Beside the paper", ""]
        out += [
            _md_table(["scenario", "quantity", "paper", "windcli", "windcli - paper"], paper_rows),
            "",
        ]
    if run.energy:
        out += ["## Energy over the series", ""]
        keys = list(run.energy[0])
        out += [_md_table(keys, [[e[k] for k in keys] for e in run.energy]), ""]
        opt = next((e for e in run.energy if e["method"] == "optimum"), None)
        if opt is not None:
            for e in run.energy:
                if e["method"] != "optimum":
                    d_loss = e["losses_mwh"] - opt["losses_mwh"]
                    d_dev = e["deviation_mwh"] - opt["deviation_mwh"]
                    out.append(
                        f"- {e['method']} minus optimum: losses {d_loss:+.3f} MWh, "
                        f"deviation from the request {d_dev:+.3f} MWh"
                    )
            out.append("")
    out += ["## Results", "", summary_markdown(run), ""]
    if figures:
        out += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    return "\n".join(out)


def render_figures(run: StudyRun, output: Any = None) -> dict[str, bytes]:
    """The bytes of each figure by file name (windcli/studies/figures.py; matplotlib imported
    there only); ``output``: a :class:`~windcli.core.plotting.FigureOutput` (default png)."""
    from windcli.studies.figures import render_figures as draw

    return draw(run, output)

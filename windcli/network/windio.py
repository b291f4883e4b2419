"""windIO plant files (IEA Wind Task 37's ``wind_farm`` schema) as windcli parks.

A windIO plant file holds the layout (turbine and substation coordinates), the collection array's
tree (``electrical_collection_array.edges``: ``[a, b, cable_type]`` between turbine indices,
``-1`` and below meaning substation ``-1 - index``) and its cable types (cross-section, current
capacity), and the turbines' performance (rated power, power and Ct curves, rotor, hub). It does
not hold what a power flow needs beyond that: the array voltage, the cables' electrical data, the
transformers and the grid connection. :class:`Electrical` says what windcli takes for them, each
default with its source; the cables' R, X and C come from the cable library
(:mod:`windcli.network.cables`, docs/cables.md) at the file's cross-sections.

The shipped parks ``data/rowp_regular.toml`` and ``data/rowp_irregular.toml`` are written by
:func:`plant_park_toml` from the IEA Wind 740-10-MW reference offshore plants (Kainz et al. 2024,
github.com/IEAWindTask37/IEA-Wind-740-10-ROWP, Apache-2.0; copies in tests/data/windio/rowp).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray, IntArray

if TYPE_CHECKING:
    from windcli.network.park import Park


#: the deepest chain of ``!include`` files read (windIO's examples: 2, a system including a farm
#: including a turbine)
MAX_INCLUDE_DEPTH = 8


def _yaml_loader(root: Path, chain: tuple[Path, ...]) -> Any:
    """A PyYAML safe loader that resolves windIO's ``!include FILE`` relative to ``root`` and
    reads no aliases (``*name``: windIO files need none, and a document of nested aliases is
    exponentially large once walked)."""
    import yaml

    class Loader(yaml.SafeLoader):
        def compose_node(self, parent: Any, index: Any) -> Any:
            if self.check_event(yaml.events.AliasEvent):
                mark = self.peek_event().start_mark
                raise yaml.YAMLError(f"a YAML alias (*name) at line {mark.line + 1}: not read")
            return super().compose_node(parent, index)

    def include(loader: Any, node: Any) -> Any:
        name = loader.construct_scalar(node)
        path = root / name
        if path.suffix.lower() in {".yaml", ".yml"}:
            if path.resolve() in chain or len(chain) >= MAX_INCLUDE_DEPTH:
                raise InputError(
                    str(chain[-1]),
                    "!include",
                    name,
                    f"a file not already being read, at most {MAX_INCLUDE_DEPTH} deep",
                )
            return read_yaml(path, _chain=chain)
        return {"!include": str(path)}  # netCDF and other binary data: the path, not read

    Loader.add_constructor("!include", include)
    return Loader


def _require_yaml(source: str) -> None:
    try:
        import yaml  # noqa: F401
    except ImportError:
        raise InputError(
            source, "windIO", "PyYAML not installed", "pip install 'windcli[windio]'"
        ) from None


def read_yaml(path: str | Path, *, _chain: tuple[Path, ...] = ()) -> Any:
    """A windIO YAML file with its ``!include`` files (YAML ones read, others left as paths)."""
    _require_yaml(str(path))
    import yaml

    from windcli.core.io import read_input_text

    p = Path(path)
    text = read_input_text(p, "windIO YAML file")  # a regular file, bounded, UTF-8
    try:
        loader = _yaml_loader(p.parent, (*_chain, p.resolve()))
        return yaml.load(text, Loader=loader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise InputError(str(p), "YAML", str(exc).splitlines()[0], "valid YAML") from None


@dataclass(frozen=True)
class WindioTurbine:
    """A windIO turbine (``turbines`` or one of ``turbine_types``): performance and geometry, SI
    units as in windIO; ``power_source`` says where the power curve came from."""

    name: str
    rated_power_mw: float
    rotor_diameter_m: float
    hub_height_m: float
    cut_in_ms: float
    cut_out_ms: float
    power_wind_speeds_ms: FloatArray
    power_mw: FloatArray
    ct_wind_speeds_ms: FloatArray
    ct: FloatArray
    power_source: str = "the file's power_curve"


@dataclass(frozen=True)
class WindioPlant:
    """A windIO ``wind_farm``: layout, substations, collection tree and its cable types.

    ``edges`` is empty where the file has no ``electrical_collection_array`` (:func:`routed`
    designs one), and the substation arrays are empty where it has no ``electrical_substations``.
    """

    name: str
    source: str
    x_m: FloatArray
    y_m: FloatArray
    substation_x_m: FloatArray
    substation_y_m: FloatArray
    #: (n_edges, 3): node a, node b, cable type; a node < 0 is substation -1 - node
    edges: IntArray
    cable_cross_section_mm2: FloatArray
    cable_current_capacity_a: FloatArray
    #: the first (or only) turbine type
    turbine: WindioTurbine
    #: every turbine type, and each turbine's index into it (all 0 for a plant of one type)
    turbine_types: tuple[WindioTurbine, ...] = ()
    turbine_type: IntArray | None = None
    #: what the reader did that the file does not say (older windIO forms read, a tree routed)
    notes: tuple[str, ...] = ()
    #: how :func:`routed` made the tree and placed the substation (empty: the file's tree)
    routing: tuple[str, ...] = ()
    #: the layout's ``turbine_identifiers`` (the park's turbine names), or empty: WT01, WT02, ...
    identifiers: tuple[str, ...] = ()

    @property
    def n_turbine(self) -> int:
        return int(self.x_m.size)

    @property
    def has_tree(self) -> bool:
        return bool(self.edges.shape[0])

    def types(self) -> tuple[tuple[WindioTurbine, ...], IntArray]:
        """The turbine types and each turbine's type index."""
        kinds = self.turbine_types or (self.turbine,)
        index = self.turbine_type
        return kinds, np.zeros(self.n_turbine, np.int64) if index is None else index

    def rated_power_mw(self) -> FloatArray:
        """Each turbine's rated power [MW]."""
        kinds, index = self.types()
        return np.array([k.rated_power_mw for k in kinds], dtype=float)[index]


def _field(source: str, doc: Any, path: str) -> Any:
    cur = doc
    for key in path.split("."):
        if not isinstance(cur, dict) or key not in cur:
            raise InputError(source, path, None, "a value (the windIO wind_farm schema needs it)")
        cur = cur[key]
    return cur


def _array(source: str, doc: Any, path: str, *, dtype: Any = float) -> Any:
    value = _field(source, doc, path)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(source, path, value, "a list of numbers") from None
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > 1e12):
        raise InputError(source, path, value, "finite numbers (at most 1e12)")
    if dtype is not float:
        if np.any(arr != np.round(arr)):
            raise InputError(source, path, value, "whole numbers (indices)")
        return arr.astype(dtype)
    return arr


#: the IEA Wind Task 37 case studies' power curve where a file gives only rated power and rated
#: wind: P = P_rated ((U - U_in) / (U_rated - U_in))^3 from cut-in to rated, P_rated to cut-out
#: (Baker et al., "Best practices for wake model and optimization algorithm selection in wind
#: farm layout optimization", AIAA SciTech 2019, the IEA37 case studies' turbine definition)
CUBIC_POINTS = 41


def _power_curve(source: str, doc: Any, rated_mw: float) -> tuple[Any, Any, str]:
    """The power curve of a turbine's ``performance`` block [m/s, MW] and where it came from."""
    perf = "performance"
    block = doc[perf] if isinstance(doc, dict) and isinstance(doc.get(perf), dict) else {}
    if "power_curve" in block:
        u = _array(source, doc, f"{perf}.power_curve.power_wind_speeds")
        p = _array(source, doc, f"{perf}.power_curve.power_values") / 1e6
        if u.shape != p.shape or u.ndim != 1 or u.size < 2 or np.any(np.diff(u) <= 0):
            raise InputError(
                source,
                f"{perf}.power_curve.power_wind_speeds",
                u.size,
                "increasing wind speeds, one per power value",
            )
        return u, p, "the file's power_curve"
    if "Cp_curve" in block:
        u = _array(source, doc, f"{perf}.Cp_curve.Cp_wind_speeds")
        cp = _array(source, doc, f"{perf}.Cp_curve.Cp_values")
        d = float(_field(source, doc, "rotor_diameter"))
        rho = 1.225  # ISO standard air (the windIO file holds no density)
        p = np.minimum(0.5 * rho * math.pi * d**2 / 4 * cp * u**3 / 1e6, rated_mw)
        return u, p, "the file's Cp_curve at 1.225 kg/m^3, capped at rated power"
    u_in = float(_field(source, doc, f"{perf}.cutin_wind_speed"))
    u_r = float(_field(source, doc, f"{perf}.rated_wind_speed"))
    if not u_r > u_in:
        raise InputError(source, f"{perf}.rated_wind_speed", u_r, f"more than cut-in {u_in:g}")
    u = np.linspace(u_in, u_r, CUBIC_POINTS)
    return u, rated_mw * ((u - u_in) / (u_r - u_in)) ** 3, "the IEA37 cubic (rated wind)"


def _turbine(source: str, doc: Any) -> WindioTurbine:
    perf = "performance"
    block = doc.get(perf) if isinstance(doc, dict) else None
    block = block if isinstance(block, dict) else {}
    given = "rated_power" in block
    rated_mw = float(_field(source, doc, f"{perf}.rated_power")) / 1e6 if given else math.inf
    u, p, how = _power_curve(source, doc, rated_mw)
    if not given:  # windIO's Cp_curve form needs no rated power: the curve's highest power
        rated_mw = float(p.max())
        how += "; rated power = the curve's highest"
    running = u[p > 0]
    if not running.size:
        raise InputError(source, f"{perf}", None, "a power curve with some power above 0")
    cut_in = block.get("cutin_wind_speed", float(running.min()))
    cut_out = block.get("cutout_wind_speed", float(running.max()))
    if "cutin_wind_speed" not in block or "cutout_wind_speed" not in block:
        how += "; cut-in / cut-out = the curve's first / last wind with power"
    return WindioTurbine(
        name=str(_field(source, doc, "name")),
        rated_power_mw=rated_mw,
        rotor_diameter_m=float(_field(source, doc, "rotor_diameter")),
        hub_height_m=float(_field(source, doc, "hub_height")),
        cut_in_ms=float(cut_in),
        cut_out_ms=float(cut_out),
        power_wind_speeds_ms=u,
        power_mw=p,
        ct_wind_speeds_ms=_array(source, doc, f"{perf}.Ct_curve.Ct_wind_speeds"),
        ct=_array(source, doc, f"{perf}.Ct_curve.Ct_values"),
        power_source=how,
    )


def _windio_2(doc: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """The document in windIO 2.x form, and what was changed: the ROWP files (written for
    windIO 1.x) name their layout (``layouts: {initial_layout: ...}``), give the substations as
    one ``coordinates`` mapping, and their cables a ``current_capacity`` and no ``cost``."""
    import copy

    out, said = copy.deepcopy(doc), []
    lay = out.get("layouts")
    if isinstance(lay, dict) and "coordinates" not in lay and lay:
        out["layouts"] = list(lay.values())
        said.append(f"layouts named {list(lay)} (windIO 1.x) read as a list")
    subs = out.get("electrical_substations")
    if isinstance(subs, dict) and "coordinates" in subs:
        out["electrical_substations"] = [{"electrical_substation": subs}]
        said.append("electrical_substations as one coordinates mapping (windIO 1.x)")
    cab = out.get("electrical_collection_array", {}).get("cables")
    if isinstance(cab, dict):
        if "capacity" not in cab and "current_capacity" in cab:
            cab["capacity"] = cab["current_capacity"]
            said.append("cables' current_capacity (windIO 1.x) as their capacity [A]")
        if "cost" not in cab:
            cab["cost"] = []  # windcli does not read cable costs
            said.append("cables without cost (not used)")
        cab.setdefault("cable_type", list(range(len(cab.get("cross_section", [])))))
    return out, said


def validate_plant(doc: dict[str, Any], source: str) -> bool:
    """Check a ``wind_farm`` document against windIO's schema with the windio package's schema
    and reference registry (``windIO.validator``, its non-restrictive mode: keys the schema does
    not name are allowed, as windIO.validate(restrictive=False)). The first error (jsonschema's
    best match) is one :class:`InputError` naming the field. False where windio is not installed.
    """
    try:
        import jsonschema
        from windIO.schemas import schemaPath
        from windIO.validator import registry
        from windIO.yaml import load_yaml
    except ImportError:
        return False
    schema = load_yaml(schemaPath / "plant" / "wind_farm.yaml")
    validator = jsonschema.validators.validator_for(schema)(schema, registry=registry)
    err = jsonschema.exceptions.best_match(validator.iter_errors(doc))
    if err is None:
        return True
    where = ".".join(str(k) for k in err.absolute_path) or "wind_farm"
    expected = {
        "required": f"its required fields ({err.message})",
        "type": f"of type {err.validator_value}",
        "oneOf": "one of the schema's forms",
    }.get(str(err.validator), err.message[:160])
    value = err.instance if not isinstance(err.instance, dict | list) else type(err.instance)
    raise InputError(source, where, value, f"{expected} (windIO schema plant/wind_farm)")


def read_plant(path: str | Path, *, validate: bool = True) -> WindioPlant:
    """A windIO plant (a ``wind_farm`` file, or a system file whose ``wind_farm`` it includes),
    checked against windIO's schema when the windio package is installed (``validate``)."""
    source = str(path)
    doc = read_yaml(path)
    if isinstance(doc, dict) and isinstance(doc.get("wind_farm"), dict):
        doc = doc["wind_farm"]
    if not isinstance(doc, dict):
        raise InputError(source, "wind_farm", type(doc).__name__, "a windIO wind_farm mapping")
    doc, said = _windio_2(doc)
    if validate:
        validate_plant(doc, source)
    layouts = _field(source, doc, "layouts")
    if isinstance(layouts, list):
        if not layouts:
            raise InputError(source, "layouts", layouts, "at least one layout")
        if len(layouts) > 1:
            said.append(f"the first of {len(layouts)} layouts")
        layout = layouts[0]
    else:
        layout = layouts
    x = _array(source, {"l": layout}, "l.coordinates.x")
    y = _array(source, {"l": layout}, "l.coordinates.y")
    if x.shape != y.shape or x.ndim != 1 or x.size == 0:
        raise InputError(source, "layouts.coordinates", (x.shape, y.shape), "x and y of one length")
    kinds, index = _turbine_types(source, doc, layout, x.size)
    ids = layout.get("turbine_identifiers", []) if isinstance(layout, dict) else []
    if ids and (
        not isinstance(ids, list)
        or len(ids) != x.size
        or not all(isinstance(t, str) and t.strip() for t in ids)
        or len(set(ids)) != len(ids)
    ):
        raise InputError(
            source, "layouts.turbine_identifiers", ids, f"{x.size} distinct names, one a turbine"
        )
    sx, sy = _substations(source, doc)
    cab = "electrical_collection_array.cables"
    if "electrical_collection_array" in doc:
        edges = _array(source, doc, "electrical_collection_array.edges", dtype=np.int64)
        sizes = _array(source, doc, f"{cab}.cross_section")
        amps = _array(source, doc, f"{cab}.capacity")
    else:
        edges, sizes, amps = np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    plant = WindioPlant(
        name=str(doc.get("name", Path(path).stem)),
        source=source,
        x_m=x,
        y_m=y,
        substation_x_m=sx,
        substation_y_m=sy,
        edges=edges.reshape(-1, 3) if edges.size else edges.reshape(0, 3),
        cable_cross_section_mm2=sizes,
        cable_current_capacity_a=amps,
        turbine=kinds[0],
        turbine_types=kinds,
        turbine_type=index,
        notes=tuple(said),
        identifiers=tuple(str(t).strip() for t in ids),
    )
    if plant.has_tree:
        if not sx.size:
            raise InputError(
                source, "electrical_substations", None, "the substations the tree's -1.. name"
            )
        _check_tree(plant)
    return plant


def _substations(source: str, doc: dict[str, Any]) -> tuple[FloatArray, FloatArray]:
    subs = doc.get("electrical_substations")
    if subs is None:
        return np.zeros(0), np.zeros(0)
    xs, ys = [], []
    for k, item in enumerate(subs if isinstance(subs, list) else [subs]):
        where = {"s": item}
        path = "s.electrical_substation.coordinates" if "electrical_substation" in item else ""
        path = path or "s.coordinates"
        xs.append(np.atleast_1d(_array(source, where, f"{path}.x")))
        ys.append(np.atleast_1d(_array(source, where, f"{path}.y")))
        if xs[-1].shape != ys[-1].shape:
            raise InputError(source, f"electrical_substations[{k}]", None, "x and y of one length")
    return np.concatenate(xs), np.concatenate(ys)


def _turbine_types(
    source: str, doc: dict[str, Any], layout: Any, n: int
) -> tuple[tuple[WindioTurbine, ...], IntArray]:
    """The turbine types and each turbine's type: ``turbines`` (one type), or ``turbine_types``
    with the layout's ``turbine_types`` per position."""
    if "turbines" in doc:
        return (_turbine(source, _field(source, doc, "turbines")),), np.zeros(n, np.int64)
    table = _field(source, doc, "turbine_types")
    if not isinstance(table, dict) or not table:
        raise InputError(source, "turbine_types", table, "a mapping of turbine types")
    keys = sorted(table, key=lambda k: int(k))
    kinds = tuple(_turbine(source, table[k]) for k in keys)
    per = _array(source, {"l": layout}, "l.turbine_types", dtype=np.int64)
    pos = {int(k): i for i, k in enumerate(keys)}
    if per.shape != (n,) or not set(per.tolist()) <= set(pos):
        raise InputError(
            source, "layouts.turbine_types", per.tolist()[:5], f"{n} keys of {sorted(pos)}"
        )
    return kinds, np.array([pos[int(t)] for t in per], dtype=np.int64)


def routed(
    plant: WindioPlant,
    electrical: Electrical | None = None,
    substation_xy_m: tuple[float, float] | None = None,
    router: str = "auto",
) -> WindioPlant:
    """``plant`` with a collection tree: its own, or one routed by Esau-Williams
    (:mod:`windcli.network.routing`) under the capacity of the library's largest cable at the
    array voltage, each section sized from the library. A plant without substations gets one at
    ``substation_xy_m`` (default: the centroid of the layout, an ASSUMPTION)."""
    import dataclasses

    from windcli.network import routing

    if plant.has_tree:
        return plant
    el = electrical or Electrical()
    said: list[str] = []
    sx, sy = plant.substation_x_m, plant.substation_y_m
    if substation_xy_m is not None:
        sx, sy = np.array([substation_xy_m[0]]), np.array([substation_xy_m[1]])
        said.append(f"substation at ({sx[0]:g}, {sy[0]:g}) m as given")
    elif not sx.size:
        sx, sy = np.array([plant.x_m.mean()]), np.array([plant.y_m.mean()])
        said.append("substation at the layout's centroid (the file has none)")
        clear_m = plant.turbine.rotor_diameter_m
        if np.hypot(plant.x_m - sx[0], plant.y_m - sy[0]).min() < clear_m:
            sy = sy - clear_m  # a turbine stands there: one rotor diameter south of it
            said[-1] += f", moved {clear_m:g} m (a rotor diameter) south clear of a turbine"
    rated = plant.rated_power_mw()
    cap = routing.string_capacity_mw(el.array_kv, el.material)
    up, how = routing.route_tree(plant.x_m, plant.y_m, sx, sy, rated, cap, router)
    edges, sizes, amps = routing.sized_edges(up, rated, el.array_kv, el.material)
    said.append(
        f"collection tree routed by {how} under {cap:.1f} MW per string "
        f"(the largest {el.array_kv:g} kV {el.material} library cable)"
    )
    out = dataclasses.replace(
        plant,
        substation_x_m=sx,
        substation_y_m=sy,
        edges=edges,
        cable_cross_section_mm2=sizes,
        cable_current_capacity_a=amps,
        routing=tuple(said),
    )
    _check_tree(out)
    return out


def _check_tree(plant: WindioPlant) -> None:
    """The edges form a forest rooted at the substations that reaches every turbine once."""
    src, n = plant.source, plant.n_turbine
    e = plant.edges
    n_sub = plant.substation_x_m.size
    if e.shape[0] != n:
        raise InputError(
            src,
            "electrical_collection_array.edges",
            e.shape[0],
            f"{n} edges (a tree: one per turbine)",
        )
    nodes = e[:, :2]
    if nodes.max() >= n or nodes.min() < -n_sub:
        raise InputError(
            src,
            "electrical_collection_array.edges",
            int(nodes.max()),
            f"turbine indices 0..{n - 1} or -1..-{n_sub}",
        )
    kinds = e[:, 2]
    n_types = plant.cable_cross_section_mm2.size
    if kinds.min() < 0 or kinds.max() >= n_types:
        raise InputError(
            src,
            "electrical_collection_array.edges",
            int(kinds.max()),
            f"cable types 0..{n_types - 1}",
        )
    if plant.cable_current_capacity_a.size != n_types:
        raise InputError(
            src,
            "electrical_collection_array.cables.capacity",
            plant.cable_current_capacity_a.size,
            f"{n_types} current capacities [A], one per cross_section",
        )


@dataclass(frozen=True)
class Electrical:
    """What a windIO plant does not hold, with the defaults windcli takes (each an ASSUMPTION
    of typical values unless a source is named)."""

    #: the collection array's voltage [kV] (ASSUMPTION for the ROWP, whose file gives none: its
    #: cable capacities 300/480/655 A are the 66 kV copper ratings of the cable library's source)
    array_kv: float = 66.0
    #: conductor of the cable library's cables at the file's cross-sections (the ROWP's current
    #: capacities 300/480/655 A are the library's copper 95/240/500 mm^2 ratings exactly)
    material: str = "copper"
    #: the export voltage at the substation's HV busbar, the grid bus [kV] (export cable not
    #: modelled; ASSUMPTION: 220 kV, as the Dutch offshore grid's Borssele connections)
    grid_kv: float = 220.0
    #: substation transformers: number, rating [MVA], short-circuit reactance and resistance
    #: [% on their rating] (ASSUMPTION, typical of 220/66 kV offshore units)
    substation_transformers: int = 2
    substation_mva: float = 400.0
    substation_x_pct: float = 14.0
    substation_r_pct: float = 0.25
    #: turbine transformers 66/0.69 kV [MVA, % on their rating] (ASSUMPTION, typical)
    turbine_transformer_mva_per_mw: float = 1.1
    turbine_x_pct: float = 9.0
    turbine_r_pct: float = 0.6
    #: turbine Q limits at this power factor of the rated power (as data/horns_rev1.toml)
    power_factor: float = 0.95
    deload_pct: float = 20.0
    #: the windcli turbine model the park's turbines use
    model: str = "iea-10mw"
    s_base_mva: float = 100.0


#: the side file's fields that are numbers, and the least each may be (exclusive: >)
_POSITIVE = {
    "array_kv",
    "grid_kv",
    "substation_mva",
    "substation_x_pct",
    "turbine_transformer_mva_per_mw",
    "turbine_x_pct",
    "power_factor",
    "s_base_mva",
}


def electrical_from_file(path: str | Path) -> Electrical:
    """The ``Electrical`` of a side file (TOML, its field names as keys, any subset; the rest
    keep their defaults): ``park import --format windio --electrical FILE``."""
    import dataclasses

    from windcli.core.io import read_input_text
    from windcli.core.validate import check_known_keys, checked_number, parse_toml

    source = str(path)
    doc = parse_toml(read_input_text(Path(path), "electrical side file (TOML)"), source)
    fields = {f.name: f for f in dataclasses.fields(Electrical)}
    check_known_keys(source, doc, frozenset(fields), "")
    values: dict[str, Any] = {}
    for key, raw in doc.items():
        default = fields[key].default
        if isinstance(default, str):
            if not isinstance(raw, str) or not raw:
                raise InputError(source, key, raw, "a non-empty string")
            values[key] = raw
            continue
        v = checked_number(source, key, raw, positive=key in _POSITIVE, nonnegative=True)
        if isinstance(default, int) and not isinstance(default, bool):
            if v != int(v) or not 1 <= v <= 20:  # 20: beyond any substation's transformer count
                raise InputError(source, key, raw, "a whole number from 1 to 20")
            v = int(v)
        elif v > 1e6:  # every number: at most 1e6 (kV, MVA, %), as a turbine model file's
            raise InputError(source, key, raw, "a number of at most 1e6")
        values[key] = v
    el = dataclasses.replace(Electrical(), **values)
    if not 0.0 < el.power_factor <= 1.0:
        raise InputError(source, "power_factor", el.power_factor, "a power factor in (0, 1]")
    if el.deload_pct >= 100.0:
        raise InputError(source, "deload_pct", el.deload_pct, "a percentage in [0, 100)")
    return el


def _tree_order(plant: WindioPlant) -> tuple[IntArray, IntArray, IntArray]:
    """For each turbine, its upstream node (a turbine index, or -1 - substation) and the
    cable type of the edge to it; and a breadth-first order from the substations."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import breadth_first_order

    n, n_sub = plant.n_turbine, plant.substation_x_m.size
    a, b = plant.edges[:, 0], plant.edges[:, 1]
    # graph nodes: turbines 0..n-1, substations n..n+n_sub-1, a virtual root n+n_sub
    ga = np.where(a < 0, n - 1 - a, a)
    gb = np.where(b < 0, n - 1 - b, b)
    root = n + n_sub
    rows = np.concatenate([ga, np.full(n_sub, root)])
    cols = np.concatenate([gb, np.arange(n, n + n_sub)])
    size = root + 1
    g = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(size, size)).tocsr()
    order, pred = breadth_first_order(g, root, directed=False, return_predecessors=True)
    if order.size != size:
        missing = sorted(set(range(n)) - set(order.tolist()))
        raise InputError(
            plant.source,
            "electrical_collection_array.edges",
            missing[:5],
            "a tree reaching every turbine",
        )
    up = pred[:n]
    kind = np.empty(n, dtype=np.int64)
    key = {(int(p), int(q)): int(k) for p, q, k in zip(ga, gb, plant.edges[:, 2], strict=True)}
    for i in range(n):  # building the file once: not a hot path
        u = int(up[i])
        kind[i] = key.get((u, i), key.get((i, u), -1))
    up = np.where(up >= n, -1 - (up - n), up)
    turbine_order = order[(order < n)]
    return up.astype(np.int64), kind, turbine_order.astype(np.int64)


def plant_park_doc(
    plant: WindioPlant,
    electrical: Electrical | None = None,
    models: list[str] | None = None,
) -> dict[str, Any]:
    """The park document (docs/park-format.md) of a windIO plant (its tree routed by
    :func:`routed` where it has none); ``models``: the windcli turbine model of each turbine type
    (default: ``electrical.model`` for every type)."""
    from windcli.network import cables as lib

    el = electrical or Electrical()
    plant = routed(plant, el)
    routing_notes = "".join(f"; {t}" for t in plant.routing)
    n = plant.n_turbine
    kinds, type_index = plant.types()
    names = models if models is not None else [el.model] * len(kinds)
    up, kind, order = _tree_order(plant)
    x0, y0 = float(plant.x_m.min()), float(plant.y_m.min())
    x, y = plant.x_m - x0, plant.y_m - y0
    sx, sy = plant.substation_x_m - x0, plant.substation_y_m - y0
    s = el.s_base_mva
    width = max(2, len(str(n)))
    wt = list(plant.identifiers) or [f"WT{i + 1:0{width}d}" for i in range(n)]
    node = [f"C{i + 1:0{width}d}" for i in range(n)]
    subs = [f"OSS{j + 1}" for j in range(sx.size)]
    buses: list[dict[str, Any]] = [{"name": "PCC", "kv": el.grid_kv}]
    buses += [{"name": name, "kv": el.array_kv} for name in subs]
    branches: list[dict[str, Any]] = []
    for name in subs:
        for t in range(el.substation_transformers):
            branches.append(
                {
                    "name": f"{name}-T{t + 1}",
                    "from": "PCC",
                    "to": name,
                    "r_pu": round(el.substation_r_pct / 100 * s / el.substation_mva, 12),
                    "x_pu": round(el.substation_x_pct / 100 * s / el.substation_mva, 12),
                    "kind": "transformer",
                    "rating_mva": el.substation_mva,
                }
            )
    by_size = {c.cross_section_mm2: c for c in lib.cables(el.array_kv, el.material)}
    turbines: list[dict[str, Any]] = []
    for i in order.tolist():
        rated_mw = kinds[int(type_index[i])].rated_power_mw
        trafo_mva = el.turbine_transformer_mva_per_mw * rated_mw
        q_mvar = rated_mw * math.tan(math.acos(el.power_factor))
        u = int(up[i])
        size = float(plant.cable_cross_section_mm2[kind[i]])
        if size not in by_size:
            raise InputError(
                plant.source,
                "electrical_collection_array.cables.cross_section",
                size,
                f"a cross-section of the {el.array_kv:g} kV {el.material} library "
                f"({sorted(by_size)} mm^2, docs/cables.md)",
            )
        c = by_size[size]
        frm, fx, fy = (subs[-1 - u], sx[-1 - u], sy[-1 - u]) if u < 0 else (node[u], x[u], y[u])
        km = math.hypot(float(x[i] - fx), float(y[i] - fy)) / 1e3
        r, xx, b = lib.per_unit(c, km, el.array_kv, s)
        amps = float(plant.cable_current_capacity_a[kind[i]])
        buses += [{"name": node[i], "kv": el.array_kv}, {"name": wt[i], "kv": 0.69}]
        branches.append(
            {
                "name": f"Z{i + 1:0{width}d}",
                "from": frm,
                "to": node[i],
                "r_pu": round(r, 12),
                "x_pu": round(xx, 12),
                "b_pu": round(b, 12),
                "kind": "line",
                "length_km": round(km, 6),
                "rating_mva": round(math.sqrt(3.0) * el.array_kv * amps / 1000.0, 6),
            }
        )
        branches.append(
            {
                "name": f"Xt{i + 1:0{width}d}",
                "from": node[i],
                "to": wt[i],
                "r_pu": round(el.turbine_r_pct / 100 * s / trafo_mva, 12),
                "x_pu": round(el.turbine_x_pct / 100 * s / trafo_mva, 12),
                "kind": "transformer",
                "rating_mva": round(trafo_mva, 6),
            }
        )
        turbines.append(
            {
                "name": wt[i],
                "bus": wt[i],
                "x_m": round(float(x[i]), 3),
                "y_m": round(float(y[i]), 3),
                "q_min_mvar": -round(q_mvar, 6),
                "q_max_mvar": round(q_mvar, 6),
                "deload_pct": el.deload_pct,
                "model": names[int(type_index[i])],
            }
        )
    turbines.sort(key=lambda t: t["name"])
    return {
        "park": {
            "name": Path(plant.source).stem.lower().replace("_", "-"),
            "notes": (
                f"{plant.name}; imported from windIO {Path(plant.source).name}: {n} turbines, "
                f"{el.array_kv:g} kV {el.material} cables of the cable library at the "
                f"{'routed tree' if plant.routing else 'file'}'s cross-sections; "
                f"origin E {x0:.3f} m, N {y0:.3f} m of the file's coordinates" + routing_notes
            ),
        },
        "base": {"s_mva": s},
        "grid": {"bus": "PCC", "v_pu": 1.0, "theta_rad": 0.0},
        "limits": {"v_min_pu": 0.9, "v_max_pu": 1.1},
        "bus": buses,
        "branch": branches,
        "turbine": turbines,
    }


def read_layout(path: str | Path, turbine_model: str = "iea-10mw") -> WindioPlant:
    """A layout to route (``park generate --layout``): a windIO plant's positions and substations
    (a tree it has is set aside), or a CSV file with columns ``x_m,y_m`` and optionally ``kind``
    (``turbine``, the default, or ``substation``) [m], whose turbines are ``turbine_model``'s."""
    import csv
    import dataclasses

    from windcli.turbine.model import load_turbine_model

    p = Path(path)
    if p.suffix.lower() in {".yaml", ".yml"}:
        plant = read_plant(p)
        return dataclasses.replace(
            plant,
            edges=np.zeros((0, 3), np.int64),
            cable_cross_section_mm2=np.zeros(0),
            cable_current_capacity_a=np.zeros(0),
            notes=(*plant.notes, "positions only: any collection array of the file set aside"),
        )
    from windcli.core.io import read_input_text

    rows = list(csv.DictReader(read_input_text(p, "layout file (CSV)").splitlines()))
    if not rows or not {"x_m", "y_m"} <= set(rows[0]):
        raise InputError(str(p), "columns", list(rows[0]) if rows else [], "x_m,y_m[,kind]")
    xy: dict[str, list[tuple[float, float]]] = {"turbine": [], "substation": []}
    for i, row in enumerate(rows):
        kind = (row.get("kind") or "turbine").strip()
        if kind not in xy:
            raise InputError(str(p), f"row {i + 2}.kind", kind, "turbine or substation")
        try:
            x, y = float(row["x_m"]), float(row["y_m"])
        except (TypeError, ValueError):
            raise InputError(str(p), f"row {i + 2}", row, "numbers x_m, y_m [m]") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(str(p), f"row {i + 2}", row, "finite x_m, y_m [m]")
        xy[kind].append((x, y))
    if not xy["turbine"]:
        raise InputError(str(p), "rows", 0, "at least one turbine")
    m = load_turbine_model(turbine_model)
    empty = np.zeros(0)
    turbine = WindioTurbine(
        m.name, m.rated_power_mw, m.diameter_printed_m, m.hub_height_m, m.cut_in_ms,
        m.cut_out_ms, empty, empty, empty, empty, f"the turbine model {turbine_model}",
    )  # fmt: skip
    t, s = np.array(xy["turbine"]), np.array(xy["substation"]).reshape(-1, 2)
    return WindioPlant(
        name=p.stem,
        source=str(p),
        x_m=t[:, 0],
        y_m=t[:, 1],
        substation_x_m=s[:, 0],
        substation_y_m=s[:, 1],
        edges=np.zeros((0, 3), np.int64),
        cable_cross_section_mm2=empty,
        cable_current_capacity_a=empty,
        turbine=turbine,
    )


def _toml_list(values: Any, per_line: int = 6) -> str:
    items = [repr(float(v)) for v in np.asarray(values, dtype=float)]
    rows = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return "[\n    " + ",\n    ".join(rows) + ",\n]"


def curve_model_toml(
    turbine: WindioTurbine, name: str, source: str, deload_pct: float = 20.0
) -> str:
    """A power-curve turbine model file (docs/turbine.md "Power-curve turbines") of a windIO
    turbine: its power and Ct curves as given, rated power, rotor, hub, cut-in and cut-out."""
    notes = f"{turbine.name}: power and Ct curves as windIO gives them ({turbine.power_source})"
    lines = [
        f"# {turbine.name}",
        '# A power-curve turbine model (docs/turbine.md, "Power-curve turbines"), GENERATED by',
        "# windcli.network.windio.curve_model_toml (do not edit by hand) from",
        f"# {source}",
        "# Po: the power curve (linear interpolation, 0 outside cut-in..cut-out, capped at rated);",
        "# Pmin: (1 - deload_pct/100) Po (eqs. (18)-(19), a departure: docs/turbine.md); Ct: the",
        "# thrust curve.",
        "",
        "[turbine]",
        f"name = {json.dumps(name)}",
        f"notes = {json.dumps(notes)}",
        "",
        "[generator]",
        f"rated_power_kw = {turbine.rated_power_mw * 1e3!r}",
        "",
        "[rotor]",
        f"diameter_m = {turbine.rotor_diameter_m!r}",
        f"hub_height_m = {turbine.hub_height_m!r}",
        f"cut_in_ms = {turbine.cut_in_ms!r}",
        f"cut_out_ms = {turbine.cut_out_ms!r}",
        "",
        "[control]",
        f"deload_pct = {float(deload_pct)!r}",
        "",
        "[power_curve]",
        f"wind_speeds_ms = {_toml_list(turbine.power_wind_speeds_ms)}",
        f"power_kw = {_toml_list(np.asarray(turbine.power_mw) * 1e3)}",
        f"ct_wind_speeds_ms = {_toml_list(turbine.ct_wind_speeds_ms)}",
        f"ct = {_toml_list(turbine.ct)}",
    ]
    return "\n".join(lines) + "\n"


def cp_model_for(turbine: WindioTurbine, source: str) -> str:
    """The shipped Cp-model turbine (data/turbines) of the same rated power and rotor as a windIO
    turbine (``--turbine-model cp``): rated power equal to 1e-6 and printed diameter to 1 %."""
    from windcli.turbine.model import load_turbine_model, model_names

    for name in model_names():
        try:
            m = load_turbine_model(name)
        except InputError:  # a power-curve model (windcli/turbine/power_curve.py): not a Cp one
            continue
        if (
            m.power_curve is None
            and math.isclose(m.rated_power_mw, turbine.rated_power_mw, rel_tol=1e-6)
            and math.isclose(m.diameter_printed_m, turbine.rotor_diameter_m, rel_tol=0.01)
        ):
            return name
    raise InputError(
        source,
        "turbines",
        f"{turbine.name} ({turbine.rated_power_mw:g} MW, {turbine.rotor_diameter_m:g} m)",
        f"a turbine with a shipped Cp model of its rated power and rotor ({model_names()}); "
        "give a turbine model by name or file",
    )


def import_plant(
    path: str | Path,
    electrical: Electrical | None = None,
    turbine_model: str = "cp",
    substation_xy_m: tuple[float, float] | None = None,
    router: str = "auto",
) -> tuple[dict[str, Any], WindioPlant]:
    """``windcli park import --format windio``: the park document of a windIO plant and the
    plant as read (its tree routed where the file has none). ``turbine_model``: ``cp`` (each
    turbine type's shipped Cp model, :func:`cp_model_for`) or a model name or file for all."""
    el = electrical or Electrical()
    plant = routed(read_plant(path), el, substation_xy_m, router)
    kinds, _ = plant.types()
    if turbine_model == "cp":
        models = [cp_model_for(k, str(path)) for k in kinds]
    elif turbine_model == "curve":
        models = [f"turbine-{i}.toml" for i in range(len(kinds))]  # see curve_model_files
    else:
        models = [turbine_model] * len(kinds)
    return plant_park_doc(plant, el, models), plant


def curve_model_files(plant: WindioPlant, park_path: Path, deload_pct: float) -> dict[Path, str]:
    """``park import --turbine-model curve``: a power-curve model file per turbine type, beside
    the park (``PARK-turbine-K.toml``), and the park's ``model`` names they replace."""
    kinds, _ = plant.types()
    return {
        park_path.with_name(f"{park_path.stem}-turbine-{i}.toml"): curve_model_toml(
            k, f"{park_path.stem}-turbine-{i}", plant.source, deload_pct
        )
        for i, k in enumerate(kinds)
    }


def route_layout(
    path: str | Path,
    electrical: Electrical | None = None,
    turbine_model: str = "iea-10mw",
    substation_xy_m: tuple[float, float] | None = None,
    *,
    meshed: bool = False,
    router: str = "auto",
) -> tuple[dict[str, Any], WindioPlant]:
    """``windcli park generate --layout``: the park of a layout (:func:`read_layout`) with a
    routed tree (:func:`routed`); a windIO plant's turbines take ``turbine_model``, or with
    ``cp`` each type's shipped Cp model."""
    if meshed:
        raise InputError("meshed", "value", True, "a radial tree (a layout is routed as one)")
    el = electrical or Electrical()
    csv_model = "iea-10mw" if turbine_model == "cp" else turbine_model
    plant = routed(read_layout(path, csv_model), el, substation_xy_m, router)
    kinds, _ = plant.types()
    if turbine_model == "cp" and plant.turbine.power_source.startswith("the turbine model"):
        models = [csv_model]
    elif turbine_model == "cp":
        models = [cp_model_for(k, str(path)) for k in kinds]
    else:
        models = [turbine_model] * len(kinds)
    return plant_park_doc(plant, el, models), plant


HEADER = """\
# {name}
# GENERATED by windcli.network.windio.plant_park_toml from the windIO plant file
# {file} of github.com/IEAWindTask37/IEA-Wind-740-10-ROWP (commit e88ba1d, Apache-2.0;
# Kainz et al., The IEA Wind 740-10-MW Reference Offshore Wind Plants, NREL/TP-5000-87923, 2024;
# a copy in tests/data/windio/rowp). tests/network/test_windio.py checks that this file is what
# the importer writes. Do not edit by hand:
#   python -m windcli.network.windio tests/data/windio/rowp/{file} > data/{out}
#
# From the file: 74 turbine positions (EPSG:25831, shifted to the array's south-west corner), the
# substation, the collection tree (its edges) and the cable types (95/240/500 mm^2, 300/480/655 A:
# the branch ratings). Cable R, X, C: the cable library's 66 kV copper cables at those
# cross-sections (data/cables/xlpe3c-66kv-cu.toml); lengths are straight lines between positions.
# NOT in the file, windcli's ASSUMPTIONS (windcli.network.windio.Electrical): the 220 kV grid bus at
# the substation's HV side (export cable not modelled), two 400 MVA 220/66 kV transformers (14 %,
# 0.25 %), 11 MVA 66/0.69 kV turbine transformers (9 %, 0.6 %), Q limits at power factor 0.95 of
# 10 MW, turbine model iea-10mw (data/turbines/iea-10mw.toml). Impedances in pu on 100 MVA.

"""


def plant_park_toml(path: str | Path, electrical: Electrical | None = None, out: str = "") -> str:
    """The text of a shipped park written from a windIO plant file."""
    from windcli.network.generate import dumps_park

    plant = read_plant(path)
    head = HEADER.format(name=plant.name, file=Path(path).name, out=out or "PARK.toml")
    return head + dumps_park(plant_park_doc(plant, electrical))


# --- park -> windIO (``windcli park export --format windio``) -----------------------------------


def turbine_block(
    name: str,
    rated_power_mw: float,
    rotor_diameter_m: float,
    hub_height_m: float,
    cut_in_ms: float,
    cut_out_ms: float,
    wind_ms: Any,
    power_mw: Any,
    ct: Any,
) -> dict[str, Any]:
    """A windIO ``turbines`` block (SI units: W, m, m/s) from tabulated power [MW] and Ct."""
    u = np.asarray(wind_ms, dtype=float)
    return {
        "name": name,
        "performance": {
            "rated_power": float(rated_power_mw * 1e6),
            "cutin_wind_speed": float(cut_in_ms),
            "cutout_wind_speed": float(cut_out_ms),
            "power_curve": {
                "power_values": [round(float(p) * 1e6, 6) for p in np.asarray(power_mw)],
                "power_wind_speeds": [round(float(v), 10) for v in u],
            },
            "Ct_curve": {
                "Ct_values": [round(float(c), 9) for c in np.asarray(ct)],
                "Ct_wind_speeds": [round(float(v), 10) for v in u],
            },
        },
        "hub_height": float(hub_height_m),
        "rotor_diameter": float(rotor_diameter_m),
    }


def _node_of_turbines(park: Park) -> dict[int, int]:
    """Each bus that is a turbine's node in windIO's sense (the turbine bus, or the bus across
    its turbine transformer where lines meet the collection array) -> the turbine's index."""
    node = {int(b): i for i, b in enumerate(park.turbine_bus)}
    line = park.branch_is_line
    touches_line = set(park.branch_from[line].tolist()) | set(park.branch_to[line].tolist())
    for k in np.flatnonzero(~line).tolist():
        a, b = int(park.branch_from[k]), int(park.branch_to[k])
        for t_bus, other in ((a, b), (b, a)):
            if t_bus in node and t_bus not in touches_line and other not in node:
                node[other] = node[t_bus]
    return node


def _cable_type(park: Park, k: int) -> tuple[float, float]:
    """(cross-section [mm^2], current capacity [A]) of line ``k``: the library cable whose R per
    km matches the line's at its voltage (within 1 %), and its rating's current."""
    from windcli.network import cables as lib

    where = f"branch[{k}] ({park.branch_names[k]})"
    kv = float(park.bus_kv[park.branch_from[k]])
    km = float(park.branch_length_km[k])
    rating = None if park.branch_rating_mva is None else float(park.branch_rating_mva[k])
    if not (math.isfinite(km) and km > 0):
        raise InputError(park.source, f"{where}.length_km", km, "a length (windIO: positions)")
    if rating is None or not math.isfinite(rating):
        raise InputError(park.source, f"{where}.rating_mva", None, "a rating (windIO: capacity)")
    r_ohm_km = float(park.branch_r_pu[k]) * kv**2 / park.s_mva / km
    fits = [c for c in lib.cables(kv) if math.isclose(c.r_ohm_per_km, r_ohm_km, rel_tol=0.01)]
    if not fits:
        raise InputError(
            park.source,
            f"{where}.r_pu",
            f"{r_ohm_km:.4g} ohm/km",
            f"the R of a {kv:g} kV library cable (windIO cables are cross-sections; "
            "docs/cables.md)",
        )
    amps = rating * 1e3 / (math.sqrt(3.0) * kv)
    # copper and aluminium cables of different sizes can share an R: the rating's current
    # (the cable's ampacity, where the park came from the library) decides, then the nearer R
    best = min(
        fits,
        key=lambda c: (
            not math.isclose(c.ampacity_a, amps, rel_tol=1e-3),
            abs(c.r_ohm_per_km - r_ohm_km),
        ),
    )
    return float(best.cross_section_mm2), round(amps, 6)


def _trilaterated(xy: FloatArray, d_m: FloatArray) -> tuple[float, float]:
    """The point at distances ``d_m`` from the points ``xy`` (n, 2): the least-squares solution
    of |p - c_i|^2 = d_i^2 less the first (linear), refined by Gauss-Newton. A substation the park
    file holds no position of is where its cables' lengths put it. [m]"""
    if xy.shape[0] < 3:  # not determined: at the first cable's length south of its turbine
        return float(xy[0, 0]), float(xy[0, 1] - d_m[0])
    a = 2 * (xy[1:] - xy[0])
    rhs = d_m[0] ** 2 - d_m[1:] ** 2 + (xy[1:] ** 2).sum(1) - (xy[0] ** 2).sum()
    p = np.linalg.lstsq(a, rhs, rcond=None)[0]
    for _ in range(20):  # Gauss-Newton on |p - c_i| - d_i
        diff = p - xy
        dist = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-9)
        jac = diff / dist[:, None]
        p = p - np.linalg.lstsq(jac, dist - d_m, rcond=None)[0]
    return float(p[0]), float(p[1])


def park_plant_doc(park: Park, turbine_types: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The windIO ``wind_farm`` of a park: its turbine positions, the substations (where the
    lines to them put them), the collection tree and its cable types (cross-sections of the
    library cables, current capacities from the ratings); ``turbine_types``: a windIO turbine
    block (:func:`turbine_block`) per model name of the park."""
    src = park.source
    if park.turbine_x_m is None or park.turbine_y_m is None:
        raise InputError(src, "turbine.x_m", None, "turbine positions (windIO: a layout)")
    x, y = park.turbine_x_m, park.turbine_y_m
    node = _node_of_turbines(park)
    lines = np.flatnonzero(park.branch_is_line).tolist()
    subs: list[int] = []  # bus indices of the substations, in order of first use
    ends: list[tuple[int, int]] = []
    for k in lines:
        pair = []
        for b in (int(park.branch_from[k]), int(park.branch_to[k])):
            if b not in node and b not in subs:
                subs.append(b)
            pair.append(node[b] if b in node else -1 - subs.index(b))
        if pair[0] < 0 and pair[1] < 0:
            raise InputError(
                src,
                f"branch[{k}] ({park.branch_names[k]})",
                "between two buses without turbines",
                "lines between turbines and substations (windIO's edges)",
            )
        ends.append((pair[0], pair[1]))
    types: list[tuple[float, float]] = []
    edges = []
    for k, (a, b) in zip(lines, ends, strict=True):
        t = _cable_type(park, k)
        if t not in types:
            types.append(t)
        edges.append([a, b, types.index(t)])
    xy = np.column_stack([x, y])
    sub_xy = []
    for j in range(len(subs)):
        near = [
            (a + b + 1 + j, k)  # the other end: a turbine
            for k, (a, b) in zip(lines, ends, strict=True)
            if -1 - j in (a, b)
        ]
        if not near:
            raise InputError(src, "bus", park.bus_names[subs[j]], "a line to a turbine")
        idx = np.array([t for t, _ in near])
        d = np.array([park.branch_length_km[k] * 1e3 for _, k in near])
        sub_xy.append(_trilaterated(xy[idx], d))
    names = sorted(set(park.turbine_model))
    layout: dict[str, Any] = {
        "coordinates": {"x": [float(v) for v in x], "y": [float(v) for v in y]},
        "turbine_identifiers": list(park.turbine_names),
    }
    doc: dict[str, Any] = {"name": park.name, "layouts": layout}
    if len(names) == 1:
        doc["turbines"] = turbine_types[names[0]]
    else:
        doc["turbine_types"] = {i: turbine_types[m] for i, m in enumerate(names)}
        layout["turbine_types"] = [names.index(m) for m in park.turbine_model]
    doc["electrical_substations"] = [
        {"electrical_substation": {"coordinates": {"x": [round(sx, 3)], "y": [round(sy, 3)]}}}
        for sx, sy in sub_xy
    ]
    doc["electrical_collection_array"] = {
        "edges": edges,
        "cables": {
            "cable_type": list(range(len(types))),
            "cross_section": [t[0] for t in types],
            "capacity": [t[1] for t in types],
            "cost": [],  # not in a park file; the schema requires the list
        },
    }
    return doc


def dumps_plant(doc: dict[str, Any]) -> str:
    """A windIO document as YAML (lists of numbers on one line, as windIO's examples)."""
    _require_yaml("windIO")
    import yaml

    class Dumper(yaml.SafeDumper):
        pass

    def seq(dumper: Any, data: list[Any]) -> Any:
        flow = all(isinstance(v, int | float) for v in data) or all(
            isinstance(v, list) for v in data
        )
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow or None)

    Dumper.add_representer(list, seq)
    head = "# windIO wind_farm written by windcli park export --format windio\n"
    return head + yaml.dump(doc, Dumper=Dumper, sort_keys=False, width=100)


#: the source lines of data/turbines/iea-10mw-curve.toml
IEA10_SOURCE = (
    "tests/data/windio/rowp/IEA37_10MW_turbine.yaml\n# (github.com/IEAWindTask37/"
    "IEA-Wind-740-10-ROWP, commit e88ba1d, Apache-2.0):\n#   python -m windcli.network.windio "
    "--curve tests/data/windio/rowp/IEA37_10MW_turbine.yaml iea-10mw-curve\n#   > "
    "data/turbines/iea-10mw-curve.toml"
)


def turbine_curve_toml(path: str | Path, name: str) -> str:
    """The power-curve model file of a windIO turbine file (data/turbines/iea-10mw-curve.toml)."""
    source = str(path)
    return curve_model_toml(_turbine(source, read_yaml(path)), name, IEA10_SOURCE)


if __name__ == "__main__":  # python -m windcli.network.windio [--curve] FILE.yaml [NAME]
    import sys

    args = sys.argv[1:]
    if args[:1] == ["--curve"]:
        print(turbine_curve_toml(args[1], args[2]), end="")
    else:
        print(plant_park_toml(args[0], out=args[1] if len(args) > 1 else ""), end="")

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

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray, IntArray


def _yaml_loader(root: Path) -> Any:
    """A PyYAML safe loader that resolves windIO's ``!include FILE`` relative to ``root``."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def include(loader: Any, node: Any) -> Any:
        name = loader.construct_scalar(node)
        path = root / name
        if path.suffix.lower() in {".yaml", ".yml"}:
            return read_yaml(path)
        return {"!include": str(path)}  # netCDF and other binary data: the path, not read

    Loader.add_constructor("!include", include)
    return Loader


def read_yaml(path: str | Path) -> Any:
    """A windIO YAML file with its ``!include`` files (YAML ones read, others left as paths)."""
    import yaml

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(str(p), "file", str(p), f"a readable windIO YAML file ({exc})") from None
    try:
        return yaml.load(text, Loader=_yaml_loader(p.parent))  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise InputError(str(p), "YAML", str(exc).splitlines()[0], "valid YAML") from None


@dataclass(frozen=True)
class WindioTurbine:
    """The ``turbines`` block of a plant: performance and geometry, SI units as in windIO."""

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


@dataclass(frozen=True)
class WindioPlant:
    """A windIO ``wind_farm``: layout, substations, collection tree and its cable types."""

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
    turbine: WindioTurbine

    @property
    def n_turbine(self) -> int:
        return int(self.x_m.size)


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
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise InputError(source, path, value, "a list of numbers") from None
    if dtype is float and not np.all(np.isfinite(arr)):
        raise InputError(source, path, value, "finite numbers")
    return arr


def _turbine(source: str, doc: Any) -> WindioTurbine:
    perf = "performance"
    return WindioTurbine(
        name=str(_field(source, doc, "name")),
        rated_power_mw=float(_field(source, doc, f"{perf}.rated_power")) / 1e6,
        rotor_diameter_m=float(_field(source, doc, "rotor_diameter")),
        hub_height_m=float(_field(source, doc, "hub_height")),
        cut_in_ms=float(_field(source, doc, f"{perf}.cutin_wind_speed")),
        cut_out_ms=float(_field(source, doc, f"{perf}.cutout_wind_speed")),
        power_wind_speeds_ms=_array(source, doc, f"{perf}.power_curve.power_wind_speeds"),
        power_mw=_array(source, doc, f"{perf}.power_curve.power_values") / 1e6,
        ct_wind_speeds_ms=_array(source, doc, f"{perf}.Ct_curve.Ct_wind_speeds"),
        ct=_array(source, doc, f"{perf}.Ct_curve.Ct_values"),
    )


def read_plant(path: str | Path) -> WindioPlant:
    """A windIO plant (a ``wind_farm`` file, or a system file whose ``wind_farm`` it includes)."""
    source = str(path)
    doc = read_yaml(path)
    if isinstance(doc, dict) and isinstance(doc.get("wind_farm"), dict):
        doc = doc["wind_farm"]
    if not isinstance(doc, dict):
        raise InputError(source, "wind_farm", type(doc).__name__, "a windIO wind_farm mapping")
    layout = _field(source, doc, "layouts")
    if isinstance(layout, dict) and "coordinates" not in layout and len(layout) >= 1:
        layout = next(iter(layout.values()))  # ROWP: layouts.initial_layout.coordinates
    x = _array(source, {"l": layout}, "l.coordinates.x")
    y = _array(source, {"l": layout}, "l.coordinates.y")
    if x.shape != y.shape or x.ndim != 1 or x.size == 0:
        raise InputError(source, "layouts.coordinates", (x.shape, y.shape), "x and y of one length")
    edges = _array(source, doc, "electrical_collection_array.edges", dtype=np.int64)
    cab = "electrical_collection_array.cables"
    plant = WindioPlant(
        name=str(doc.get("name", Path(path).stem)),
        source=source,
        x_m=x,
        y_m=y,
        substation_x_m=_array(source, doc, "electrical_substations.coordinates.x"),
        substation_y_m=_array(source, doc, "electrical_substations.coordinates.y"),
        edges=edges.reshape(-1, 3) if edges.size else edges.reshape(0, 3),
        cable_cross_section_mm2=_array(source, doc, f"{cab}.cross_section"),
        cable_current_capacity_a=_array(source, doc, f"{cab}.current_capacity"),
        turbine=_turbine(source, _field(source, doc, "turbines")),
    )
    _check_tree(plant)
    return plant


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


def plant_park_doc(plant: WindioPlant, electrical: Electrical | None = None) -> dict[str, Any]:
    """The park document (docs/park-format.md) of a windIO plant."""
    from windcli.network import cables as lib

    el = electrical or Electrical()
    n = plant.n_turbine
    up, kind, order = _tree_order(plant)
    x0, y0 = float(plant.x_m.min()), float(plant.y_m.min())
    x, y = plant.x_m - x0, plant.y_m - y0
    sx, sy = plant.substation_x_m - x0, plant.substation_y_m - y0
    s = el.s_base_mva
    width = max(2, len(str(n)))
    wt = [f"WT{i + 1:0{width}d}" for i in range(n)]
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
    trafo_mva = el.turbine_transformer_mva_per_mw * plant.turbine.rated_power_mw
    q_mvar = plant.turbine.rated_power_mw * math.tan(math.acos(el.power_factor))
    for i in order.tolist():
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
                "model": el.model,
            }
        )
    turbines.sort(key=lambda t: t["name"])
    return {
        "park": {
            "name": Path(plant.source).stem.lower().replace("_", "-"),
            "notes": (
                f"{plant.name}; imported from windIO {Path(plant.source).name}: {n} turbines, "
                f"{el.array_kv:g} kV {el.material} cables of the cable library at the file's "
                f"cross-sections; origin E {x0:.3f} m, N {y0:.3f} m of the file's coordinates"
            ),
        },
        "base": {"s_mva": s},
        "grid": {"bus": "PCC", "v_pu": 1.0, "theta_rad": 0.0},
        "limits": {"v_min_pu": 0.9, "v_max_pu": 1.1},
        "bus": buses,
        "branch": branches,
        "turbine": turbines,
    }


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


if __name__ == "__main__":  # python -m windcli.network.windio PLANT.yaml [OUT_NAME]
    import sys

    print(plant_park_toml(sys.argv[1], out=sys.argv[2] if len(sys.argv) > 2 else ""), end="")

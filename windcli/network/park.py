"""The park data model and its TOML file format.

The schema is documented in docs/park-format.md. Files carry MW, MVAr, kV and per-unit
impedances on ``[base] s_mva``; :class:`Park` holds everything per unit on that base (conversion
happens here, at the edge). Sign convention: generation positive.

Validation gives one :class:`~windcli.core.errors.InputError` per problem, naming the file, the
field
(``turbine[3].q_min_mvar``) and the value.
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_array
from scipy.sparse.csgraph import connected_components

from windcli.core import shipped
from windcli.core.errors import InputError
from windcli.core.types import BoolArray, FloatArray, IntArray
from windcli.core.validate import check_known_keys, checked_number

PAPER_PARK = "paper_park.toml"


def paper_park_path() -> Path:
    """Path of the paper's park (Fig. 1, Table I), shipped as ``windcli.data``."""
    return Path(str(shipped.files("windcli.data").joinpath(PAPER_PARK)))


@dataclass(frozen=True)
class Park:
    """A wind park: buses, branches, turbines, per unit on ``s_mva``.

    Arrays are indexed by bus, branch or turbine in file order. ``grid_bus`` is the index of the
    infinite bus (slack), the point of common coupling where the request is measured.
    """

    name: str
    source: str
    s_mva: float
    bus_names: tuple[str, ...]
    bus_kv: FloatArray
    grid_bus: int
    grid_v_pu: float
    grid_theta_rad: float
    v_min_pu: float
    v_max_pu: float
    theta_min_rad: float
    theta_max_rad: float
    branch_names: tuple[str, ...]
    branch_from: IntArray
    branch_to: IntArray
    branch_r_pu: FloatArray
    branch_x_pu: FloatArray
    branch_b_pu: FloatArray
    branch_tap: FloatArray
    branch_shift_rad: FloatArray
    branch_is_line: BoolArray
    branch_length_km: FloatArray
    turbine_names: tuple[str, ...]
    turbine_bus: IntArray
    turbine_q_min_pu: FloatArray
    turbine_q_max_pu: FloatArray
    turbine_deload_pct: FloatArray
    turbine_model: tuple[str, ...]
    notes: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)
    #: optional reactive shunt bank at each turbine bus (sec. II-A): MVAr per step at 1 pu
    #: (> 0), number of steps (0 = no bank), +1 capacitive (generates Q) / -1 inductive / 0 none
    turbine_shunt_step_mvar: FloatArray | None = None
    turbine_shunt_steps: IntArray | None = None
    turbine_shunt_sign: FloatArray | None = None
    #: optional turbine positions [m] (x east, y north, any origin), for wake models
    #: (windcli.resource.wake); both None unless every turbine gives x_m and y_m
    turbine_x_m: FloatArray | None = None
    turbine_y_m: FloatArray | None = None
    #: optional Thevenin grid behind the grid bus (docs/control-modes.md): the short-circuit
    #: power at the grid bus [MVA] and the X/R ratio of the grid impedance. Both None: the grid
    #: bus is an infinite bus (the paper's, the default)
    grid_s_sc_mva: float | None = None
    grid_x_over_r: float | None = None
    #: optional thermal rating of each branch [MVA] at 1 pu voltage (nan: none given; a cable's
    #: sqrt(3) V I_max, a transformer's rated power): the loading every result reports
    branch_rating_mva: FloatArray | None = None
    #: ---- reactive compensation and transformer core losses (issue 20, items 4-5;
    #: docs/park-format.md "Shunt reactors and capacitors", "Transformer no-load losses")
    #: optional no-load (core) losses of each branch at 1 pu voltage [kW] (pandapower's
    #: ``pfe_kw``), a magnetising conductance g = no_load_kw / (1e3 s_mva) [pu] split half at
    #: each end of the branch's pi model (pandapower's ``trafo_model="pi"``); 0 for lines; None
    #: where no branch gives one
    branch_no_load_kw: FloatArray | None = None
    #: optional ``[[shunt]]`` reactors and capacitors at any bus, one entry per shunt: its name,
    #: bus, MVAr per step at 1 pu (> 0), number of steps, +1 capacitive / -1 inductive, whether
    #: it is switched, and the steps in service (fixed: all of them; switched: chosen by
    #: :mod:`windcli.dispatch.shunts`, 0 as read). The steps in service enter the admittance
    #: matrix as a bus shunt susceptance (eqs. (2)-(3)); None: no [[shunt]] table
    shunt_names: tuple[str, ...] | None = None
    shunt_bus: IntArray | None = None
    shunt_step_mvar: FloatArray | None = None
    shunt_steps: IntArray | None = None
    shunt_sign: FloatArray | None = None
    shunt_switched: BoolArray | None = None
    shunt_steps_on: IntArray | None = None
    #: the branches of eq. (1)'s loss term: "lines" (the paper's, the default) or "all" (every
    #: branch, transformers too: ``losses="all"`` in windcli.api, ``--losses all``); not a key of
    #: the park file
    loss_term: str = "lines"

    @property
    def n_shunt(self) -> int:
        """The number of ``[[shunt]]`` entries."""
        return 0 if self.shunt_names is None else len(self.shunt_names)

    def bus_shunt_pu(self) -> npt.NDArray[np.complex128]:
        """Each bus's shunt admittance G + jB [pu on s_mva] of the ``[[shunt]]`` steps in
        service (MATPOWER's bus Gs + j Bs over baseMVA: capacitive B > 0 injects V^2 B), shape
        (n_bus,); zeros without shunts."""
        y = np.zeros(self.n_bus, dtype=complex)
        if self.n_shunt:
            assert self.shunt_bus is not None and self.shunt_steps_on is not None
            assert self.shunt_step_mvar is not None and self.shunt_sign is not None
            b = self.shunt_sign * self.shunt_steps_on * self.shunt_step_mvar / self.s_mva
            np.add.at(y, self.shunt_bus, 1j * b)
        return y

    @property
    def has_thevenin(self) -> bool:
        """True when the grid is a Thevenin source behind Z_th, not an infinite bus."""
        return self.grid_s_sc_mva is not None

    @property
    def thevenin_z_pu(self) -> complex:
        """Z_th = R + jX [pu on s_mva]: |Z_th| = s_mva / s_sc_mva (the short-circuit power is
        taken at the nominal voltage, 1 pu), X/R = x_over_r (docs/control-modes.md)."""
        if self.grid_s_sc_mva is None or self.grid_x_over_r is None:
            raise ValueError("the park has no Thevenin grid ([grid] s_sc_mva)")
        z = self.s_mva / self.grid_s_sc_mva
        r = z / math.sqrt(1.0 + self.grid_x_over_r**2)
        return complex(r, self.grid_x_over_r * r)

    @property
    def has_shunts(self) -> bool:
        return self.turbine_shunt_steps is not None and bool(np.any(self.turbine_shunt_steps > 0))

    @property
    def n_bus(self) -> int:
        return len(self.bus_names)

    @property
    def n_branch(self) -> int:
        return len(self.branch_names)

    @property
    def n_turbine(self) -> int:
        return len(self.turbine_names)

    def turbine_bus_names(self) -> tuple[str, ...]:
        return tuple(self.bus_names[i] for i in self.turbine_bus)


#: the keys windcli knows in each table of a park file (docs/park-format.md); any other key is an
#: error naming the nearest known one (a misspelt ``R_pu`` must not make a line lossless)
KNOWN_KEYS: dict[str, frozenset[str]] = {
    "": frozenset({"park", "base", "grid", "limits", "bus", "branch", "turbine", "shunt"}),
    "park": frozenset({"name", "notes"}),
    "base": frozenset({"s_mva"}),
    "grid": frozenset({"bus", "v_pu", "theta_rad", "s_sc_mva", "x_over_r"}),
    "limits": frozenset({"v_min_pu", "v_max_pu", "theta_min_rad", "theta_max_rad"}),
    "bus": frozenset({"name", "kv"}),
    "branch": frozenset(
        {
            "name",
            "from",
            "to",
            "r_pu",
            "x_pu",
            "b_pu",
            "kind",
            "tap",
            "shift_deg",
            "length_km",
            "rating_mva",
        }
    ),
    "turbine": frozenset(
        {
            "name",
            "bus",
            "q_min_mvar",
            "q_max_mvar",
            "deload_pct",
            "model",
            "shunt_step_mvar",
            "shunt_steps",
            "shunt_kind",
            "x_m",  # position [m] (informative: park draw)
            "y_m",
        }
    ),
    #: a reactor or capacitor bank at any bus (docs/park-format.md, "Shunt reactors and
    #: capacitors")
    "shunt": frozenset({"name", "bus", "kind", "step_mvar", "steps", "switched"}),
}

#: the keys of each ``[[branch]]`` that this module reads besides KNOWN_KEYS["branch"]: a
#: transformer's no-load (core) losses (docs/park-format.md, "Transformer no-load losses")
BRANCH_LOSS_KEYS = frozenset({"no_load_kw"})
KNOWN_KEYS["branch"] = KNOWN_KEYS["branch"] | BRANCH_LOSS_KEYS
#: the largest no-load loss of one branch [kW] (1 GW: beyond any transformer)
MAX_NO_LOAD_KW = 1e6

#: the smallest series impedance |r + jx| accepted [pu]: a smaller one makes the admittance
#: matrix numerically singular (1/|z| beyond 1e6 next to the paper's 1e-1..1e1); join the two
#: buses into one instead of modelling a near-zero branch
MIN_IMPEDANCE_PU = 1e-6
#: ranges of the numbers in a park file: physical, and far from overflow in eqs. (1)-(9)
S_MVA_RANGE = (1e-3, 1e6)
GRID_V_RANGE = (0.5, 1.5)
LIMIT_V_RANGE = (0.1, 2.0)
MAX_IMPEDANCE_PU = 1e4
MAX_SUSCEPTANCE_PU = 1e3
TAP_RANGE = (0.5, 2.0)
MAX_Q_MVAR = 1e4
MAX_LENGTH_KM = 1e4
MAX_POSITION_M = 1e7
MAX_SHUNT_STEPS = 1000
MAX_NAME_CHARS = 200
#: X/R of a Thevenin grid: from a nearly resistive distribution feeder to a nearly reactive EHV
#: grid (typical 3..15 at HV; docs/control-modes.md)
X_OVER_R_RANGE = (0.01, 1e3)
#: the smallest Thevenin impedance |Z_th| [pu]: s_sc_mva <= 1e3 s_mva (100 GVA on the paper's
#: 100 MVA base, beyond any real grid); a stiffer grid is the infinite bus to within |Z_th| |S|
MIN_THEVENIN_Z_PU = 1e-3


def load_park(path: str | Path | None = None) -> Park:
    """Read and validate a park file; ``None`` gives the paper's park.

    A relative turbine ``model = "file.toml"`` is found beside the park file.
    """
    from windcli.core.io import read_input_text
    from windcli.core.validate import parse_toml

    path = paper_park_path() if path is None else Path(path)
    source = str(path)
    doc = parse_toml(read_input_text(path, "park file (TOML)"), source)
    return park_from_dict(doc, source=source, base_dir=path.parent)


def park_from_dict(
    doc: Mapping[str, Any], source: str = "<park>", base_dir: str | Path | None = None
) -> Park:
    """Build and validate a :class:`Park` from a parsed park document.

    ``base_dir`` is the folder relative turbine model paths are found in (the park file's;
    default: the working folder). The tables are read in the order of the file format
    (docs/park-format.md): park, base, bus, grid, limits, branch, turbine; the first problem
    found is the one reported.
    """
    r = _Reader(source)
    if not isinstance(doc, Mapping):
        raise InputError(source, "document", type(doc).__name__, "a TOML document (a table)")
    r.known(doc, "", "")
    park_name, notes = _read_header(r, doc)
    s_mva = r.number(r.table(doc, "base"), "base.s_mva", within=S_MVA_RANGE)
    buses = _read_buses(r, doc)
    grid = _read_grid(r, doc, buses, s_mva)
    v_min, v_max, th_min, th_max = _read_limits(r, doc)
    br = _read_branches(r, doc, buses)
    _check_connected(source, buses.names, grid.bus, br.from_bus, br.to_bus)
    tu = _read_turbines(r, doc, buses, grid.bus, s_mva, base_dir)
    compensation = _read_compensation(r, doc, buses, br.is_line)
    return Park(
        name=park_name,
        source=source,
        s_mva=s_mva,
        bus_names=buses.names,
        bus_kv=buses.kv,
        grid_bus=grid.bus,
        grid_v_pu=grid.v_pu,
        grid_theta_rad=grid.theta_rad,
        v_min_pu=v_min,
        v_max_pu=v_max,
        theta_min_rad=th_min,
        theta_max_rad=th_max,
        branch_names=br.names,
        branch_from=br.from_bus,
        branch_to=br.to_bus,
        branch_r_pu=br.r_pu,
        branch_x_pu=br.x_pu,
        branch_b_pu=br.b_pu,
        branch_tap=br.tap,
        branch_shift_rad=br.shift_rad,
        branch_is_line=br.is_line,
        branch_length_km=br.length_km,
        branch_rating_mva=br.rating_mva if np.isfinite(br.rating_mva).any() else None,
        turbine_names=tu.names,
        turbine_bus=tu.bus,
        turbine_q_min_pu=tu.q_min_pu,
        turbine_q_max_pu=tu.q_max_pu,
        turbine_deload_pct=tu.deload_pct,
        turbine_model=tu.model,
        notes=notes,
        turbine_shunt_step_mvar=tu.shunt_step_mvar,
        turbine_shunt_steps=tu.shunt_steps,
        turbine_shunt_sign=tu.shunt_sign,
        turbine_x_m=tu.x_m,
        turbine_y_m=tu.y_m,
        grid_s_sc_mva=grid.s_sc_mva,
        grid_x_over_r=grid.x_over_r,
        **compensation,
    )


def _read_compensation(
    r: _Reader, doc: Mapping[str, Any], buses: _Buses, is_line: BoolArray
) -> dict[str, Any]:
    """The ``[[shunt]]`` table and the branches' ``no_load_kw``: the Park's ``shunt_*`` and
    ``branch_no_load_kw`` fields (absent: None, the park as before)."""
    out: dict[str, Any] = {}
    branches = doc.get("branch", [])
    if any("no_load_kw" in b for b in branches):
        no_load = np.zeros(len(branches))
        for k, b in enumerate(branches):
            if "no_load_kw" in b:
                where = f"branch[{k}].no_load_kw"
                if is_line[k]:
                    raise InputError(
                        r.source,
                        where,
                        b["no_load_kw"],
                        "no key no_load_kw on a line (kind = 'transformer' has core losses)",
                    )
                no_load[k] = r.number(b, where, within=(0.0, MAX_NO_LOAD_KW))
        out["branch_no_load_kw"] = no_load
    if "shunt" not in doc:
        return out
    shunts = r.array_of_tables(doc, "shunt", min_len=1)
    names, bus, step, steps, sign, switched = [], [], [], [], [], []
    for i, t in enumerate(shunts):
        where = f"shunt[{i}]"
        r.known(t, "shunt", where)
        bus.append(buses.of(r, r.string(t, f"{where}.bus"), f"{where}.bus"))
        names.append(r.name(t, f"{where}.name") if "name" in t else f"shunt-{i + 1}")
        kind = r.string(t, f"{where}.kind")
        if kind not in ("capacitive", "inductive"):
            raise InputError(r.source, f"{where}.kind", kind, "'capacitive' or 'inductive'")
        sign.append(1.0 if kind == "capacitive" else -1.0)
        step.append(r.number(t, f"{where}.step_mvar", within=(0.0, MAX_Q_MVAR), positive=True))
        n = r.number(t, f"{where}.steps", default=1.0)
        if n != int(n) or not 1 <= n <= MAX_SHUNT_STEPS:
            raise InputError(
                r.source, f"{where}.steps", t["steps"], f"a whole number in [1, {MAX_SHUNT_STEPS}]"
            )
        steps.append(int(n))
        sw = t.get("switched", False)
        if not isinstance(sw, bool):
            raise InputError(r.source, f"{where}.switched", sw, "true or false")
        switched.append(sw)
    r.unique(names, "shunt", "name")
    n_steps = np.array(steps, dtype=np.int64)
    is_switched = np.array(switched, dtype=bool)
    out.update(
        shunt_names=tuple(names),
        shunt_bus=np.array(bus, dtype=np.int64),
        shunt_step_mvar=np.array(step, dtype=float),
        shunt_steps=n_steps,
        shunt_sign=np.array(sign, dtype=float),
        shunt_switched=is_switched,
        shunt_steps_on=np.where(is_switched, 0, n_steps),  # fixed: every step in service
    )
    return out


def _read_header(r: _Reader, doc: Mapping[str, Any]) -> tuple[str, str]:
    """The optional ``[park]`` table: the park's name (default: the file's stem) and notes."""
    meta = doc.get("park", {})
    if not isinstance(meta, dict):
        raise InputError(r.source, "[park]", meta, "a table")
    r.known(meta, "park", "park")
    park_name = r.name(meta, "park.name") if "name" in meta else (Path(r.source).stem or "park")
    return park_name, r.text(meta, "park.notes")


@dataclass(frozen=True)
class _Buses:
    """The ``[[bus]]`` tables: unique names (in file order) and nominal voltages [kV]."""

    names: tuple[str, ...]
    kv: FloatArray
    index: Mapping[str, int]

    def of(self, r: _Reader, name: str, where: str) -> int:
        """The index of the bus called ``name`` (the value of field ``where``)."""
        if name not in self.index:
            raise InputError(r.source, where, name, f"one of the bus names {_names(self.names)}")
        return self.index[name]


def _read_buses(r: _Reader, doc: Mapping[str, Any]) -> _Buses:
    buses = r.array_of_tables(doc, "bus", min_len=2)
    bus_names = tuple(r.name(b, f"bus[{i}].name") for i, b in enumerate(buses))
    r.unique(bus_names, "bus", "name")
    for i, b in enumerate(buses):
        r.known(b, "bus", f"bus[{i}]")
    bus_kv = np.array(
        [r.number(b, f"bus[{i}].kv", within=(0.0, 1e4), positive=True) for i, b in enumerate(buses)]
    )
    return _Buses(bus_names, bus_kv, {n: i for i, n in enumerate(bus_names)})


@dataclass(frozen=True)
class _Grid:
    """The ``[grid]`` table: the grid (slack) bus, its voltage and the optional Thevenin grid."""

    bus: int
    v_pu: float
    theta_rad: float
    s_sc_mva: float | None
    x_over_r: float | None


def _read_grid(r: _Reader, doc: Mapping[str, Any], buses: _Buses, s_mva: float) -> _Grid:
    grid = r.table(doc, "grid")
    grid_bus = buses.of(r, r.string(grid, "grid.bus"), "grid.bus")
    grid_v = r.number(grid, "grid.v_pu", within=GRID_V_RANGE)
    grid_theta = r.number(grid, "grid.theta_rad", default=0.0, within=(-math.pi, math.pi))
    s_sc, x_over_r = _thevenin(r, grid, s_mva)
    return _Grid(grid_bus, grid_v, grid_theta, s_sc, x_over_r)


def _read_limits(r: _Reader, doc: Mapping[str, Any]) -> tuple[float, float, float, float]:
    """The ``[limits]`` table: eq. (8)'s voltage band [pu] and the angle band [rad]."""
    limits = r.table(doc, "limits")
    v_min = r.number(limits, "limits.v_min_pu", within=LIMIT_V_RANGE)
    v_max = r.number(limits, "limits.v_max_pu", within=LIMIT_V_RANGE)
    r.ordered(v_min, v_max, "limits.v_min_pu", "limits.v_max_pu")
    angle = (-math.pi, math.pi)
    th_min = r.number(limits, "limits.theta_min_rad", default=-math.pi, within=angle)
    th_max = r.number(limits, "limits.theta_max_rad", default=math.pi, within=angle)
    r.ordered(th_min, th_max, "limits.theta_min_rad", "limits.theta_max_rad")
    return v_min, v_max, th_min, th_max


@dataclass(frozen=True)
class _Branches:
    """The ``[[branch]]`` tables, per unit on s_mva, in file order (the Park's branch_* fields)."""

    names: tuple[str, ...]
    from_bus: IntArray
    to_bus: IntArray
    r_pu: FloatArray
    x_pu: FloatArray
    b_pu: FloatArray
    tap: FloatArray
    shift_rad: FloatArray
    is_line: BoolArray
    length_km: FloatArray
    rating_mva: FloatArray


def _read_branches(r: _Reader, doc: Mapping[str, Any], buses: _Buses) -> _Branches:
    source, bus_names = r.source, buses.names
    branches = r.array_of_tables(doc, "branch", min_len=1)
    n_br = len(branches)
    br_from = np.empty(n_br, dtype=np.int64)
    br_to = np.empty(n_br, dtype=np.int64)
    br_r, br_x, br_b = np.zeros(n_br), np.zeros(n_br), np.zeros(n_br)
    br_tap, br_shift = np.ones(n_br), np.zeros(n_br)
    br_line = np.zeros(n_br, dtype=bool)
    br_len = np.full(n_br, np.nan)
    br_rating = np.full(n_br, np.nan)
    br_names: list[str] = []
    z_max = (-MAX_IMPEDANCE_PU, MAX_IMPEDANCE_PU)
    for k, b in enumerate(branches):
        where = f"branch[{k}]"
        r.known(b, "branch", where)
        for end, out in (("from", br_from), ("to", br_to)):
            name = r.string(b, f"{where}.{end}")
            out[k] = buses.of(r, name, f"{where}.{end}")
        if br_from[k] == br_to[k]:
            raise InputError(source, f"{where}.to", bus_names[br_to[k]], "a bus other than 'from'")
        br_r[k] = r.number(b, f"{where}.r_pu", default=0.0, within=(0.0, MAX_IMPEDANCE_PU))
        br_x[k] = r.number(b, f"{where}.x_pu", within=z_max)
        if math.hypot(br_r[k], br_x[k]) < MIN_IMPEDANCE_PU:
            raise InputError(
                source,
                f"{where}.x_pu",
                float(br_x[k]),
                f"an impedance |r_pu + j x_pu| of at least {MIN_IMPEDANCE_PU:g} pu (r_pu = "
                f"{br_r[k]:g}; join the two buses instead of a near-zero branch)",
            )
        br_b[k] = r.number(
            b, f"{where}.b_pu", default=0.0, within=(-MAX_SUSCEPTANCE_PU, MAX_SUSCEPTANCE_PU)
        )
        kind = r.string(b, f"{where}.kind", default="line")
        if kind not in ("line", "transformer"):
            raise InputError(source, f"{where}.kind", kind, "'line' or 'transformer'")
        br_line[k] = kind == "line"
        br_tap[k] = r.number(b, f"{where}.tap", default=1.0, within=TAP_RANGE)
        br_shift[k] = math.radians(
            r.number(b, f"{where}.shift_deg", default=0.0, within=(-180.0, 180.0))
        )
        if "length_km" in b:
            br_len[k] = r.number(b, f"{where}.length_km", within=(0.0, MAX_LENGTH_KM))
        if "rating_mva" in b:
            br_rating[k] = r.number(b, f"{where}.rating_mva", within=(1e-6, 1e5))
        if "name" in b:
            br_names.append(r.name(b, f"{where}.name"))
        else:  # default name; parallel branches get #2, #3, ...
            base_name = f"{bus_names[br_from[k]]}-{bus_names[br_to[k]]}"
            name, count = base_name, 1
            while name in br_names:
                count += 1
                name = f"{base_name}#{count}"
            br_names.append(name)
    r.unique(br_names, "branch", "name")
    return _Branches(
        tuple(br_names),
        br_from,
        br_to,
        br_r,
        br_x,
        br_b,
        br_tap,
        br_shift,
        br_line,
        br_len,
        br_rating,
    )


@dataclass(frozen=True)
class _Turbines:
    """The ``[[turbine]]`` tables, per unit on s_mva, in file order (the Park's turbine_*
    fields)."""

    names: tuple[str, ...]
    bus: IntArray
    q_min_pu: FloatArray
    q_max_pu: FloatArray
    deload_pct: FloatArray
    model: tuple[str, ...]
    shunt_step_mvar: FloatArray
    shunt_steps: IntArray
    shunt_sign: FloatArray
    x_m: FloatArray | None
    y_m: FloatArray | None


def _read_turbines(
    r: _Reader,
    doc: Mapping[str, Any],
    buses: _Buses,
    grid_bus: int,
    s_mva: float,
    base_dir: str | Path | None,
) -> _Turbines:
    source = r.source
    turbines = r.array_of_tables(doc, "turbine", min_len=1)
    n_t = len(turbines)
    t_bus = np.empty(n_t, dtype=np.int64)
    q_min, q_max, deload = np.empty(n_t), np.empty(n_t), np.empty(n_t)
    t_names, t_model = [], []
    sh_step, sh_sign = np.zeros(n_t), np.zeros(n_t)
    sh_steps = np.zeros(n_t, dtype=np.int64)
    q_range = (-MAX_Q_MVAR, MAX_Q_MVAR)
    models: dict[str, str] = {}
    for i, t in enumerate(turbines):
        where = f"turbine[{i}]"
        r.known(t, "turbine", where)
        t_names.append(r.name(t, f"{where}.name"))
        t_bus[i] = buses.of(r, r.string(t, f"{where}.bus"), f"{where}.bus")
        if t_bus[i] == grid_bus:
            raise InputError(
                source, f"{where}.bus", t["bus"], "a bus other than the grid (slack) bus"
            )
        q_lo_mvar = r.number(t, f"{where}.q_min_mvar", within=q_range)
        q_hi_mvar = r.number(t, f"{where}.q_max_mvar", within=q_range)
        r.ordered(q_lo_mvar, q_hi_mvar, f"{where}.q_min_mvar", f"{where}.q_max_mvar")
        q_min[i], q_max[i] = q_lo_mvar / s_mva, q_hi_mvar / s_mva  # MVAr -> pu
        deload[i] = r.number(t, f"{where}.deload_pct", default=20.0, nonnegative=True)
        if deload[i] >= 100.0:
            raise InputError(source, f"{where}.deload_pct", deload[i], "a percentage in [0, 100)")
        model = r.string(t, f"{where}.model", default="paper-660kW")
        if model not in models:
            models[model] = _turbine_model_ref(source, f"{where}.model", model, base_dir)
        t_model.append(models[model])
        for key in ("x_m", "y_m"):
            if key in t:
                r.number(t, f"{where}.{key}", within=(-MAX_POSITION_M, MAX_POSITION_M))
        if any(k in t for k in ("shunt_step_mvar", "shunt_steps", "shunt_kind")):
            sh_step[i], sh_steps[i], sh_sign[i] = _shunt_bank(r, t, where)
    r.unique(t_names, "turbine", "name")
    t_x, t_y = _positions(r, turbines)
    return _Turbines(
        tuple(t_names),
        t_bus,
        q_min,
        q_max,
        deload,
        tuple(t_model),
        sh_step,
        sh_steps,
        sh_sign,
        t_x,
        t_y,
    )


def _shunt_bank(r: _Reader, t: Mapping[str, Any], where: str) -> tuple[float, int, float]:
    """A turbine's shunt bank (sec. II-A): MVAr per step, number of steps, +1 capacitive or -1
    inductive."""
    step_mvar = r.number(t, f"{where}.shunt_step_mvar", within=(0.0, MAX_Q_MVAR), positive=True)
    steps = r.number(t, f"{where}.shunt_steps")
    if steps != int(steps) or not 1 <= steps <= MAX_SHUNT_STEPS:
        raise InputError(
            r.source,
            f"{where}.shunt_steps",
            t["shunt_steps"],
            f"a whole number in [1, {MAX_SHUNT_STEPS}]",
        )
    kind = r.string(t, f"{where}.shunt_kind", default="capacitive")
    if kind not in ("capacitive", "inductive"):
        raise InputError(r.source, f"{where}.shunt_kind", kind, "'capacitive' or 'inductive'")
    return step_mvar, int(steps), 1.0 if kind == "capacitive" else -1.0


def _thevenin(r: _Reader, grid: Mapping[str, Any], s_mva: float) -> tuple[Any, Any]:
    """Optional ``[grid] s_sc_mva`` and ``x_over_r``: both or neither (no default X/R: it
    decides how much the voltage moves with P, and a guess would hide that)."""
    if "s_sc_mva" not in grid and "x_over_r" not in grid:
        return None, None
    if "s_sc_mva" not in grid:
        raise InputError(
            r.source, "grid.s_sc_mva", None, "a short-circuit power [MVA] with grid.x_over_r"
        )
    # |Z_th| = s_mva / s_sc_mva >= MIN_THEVENIN_Z_PU: a stiffer grid is an infinite bus to
    # within |Z_th| |S| (leave s_sc_mva out); below it the IPM measured iteration limits and
    # inaccurate KKT points on the paper park (docs/control-modes.md). s_sc_mva >=
    # s_mva / MAX_IMPEDANCE_PU keeps it a network, not an open end
    s_sc = r.number(
        grid,
        "grid.s_sc_mva",
        within=(s_mva / MAX_IMPEDANCE_PU, s_mva / MIN_THEVENIN_Z_PU),
        positive=True,
    )
    if "x_over_r" not in grid:
        raise InputError(
            r.source, "grid.x_over_r", None, "the X/R ratio of the grid impedance (with s_sc_mva)"
        )
    x_over_r = r.number(grid, "grid.x_over_r", within=X_OVER_R_RANGE)
    return s_sc, x_over_r


def _positions(r: _Reader, turbines: Sequence[Mapping[str, Any]]) -> tuple[Any, Any]:
    """Optional ``x_m``, ``y_m`` of every turbine [m]: given together, for all turbines or none."""
    has = [("x_m" in t) or ("y_m" in t) for t in turbines]
    if not any(has):
        return None, None
    missing = has.index(False) if not all(has) else -1
    if missing >= 0:
        raise InputError(
            r.source, f"turbine[{missing}].x_m", None, "x_m and y_m for every turbine (or none)"
        )
    x = np.array([r.number(t, f"turbine[{i}].x_m") for i, t in enumerate(turbines)])
    y = np.array([r.number(t, f"turbine[{i}].y_m") for i, t in enumerate(turbines)])
    return x, y


def _turbine_model_ref(source: str, field_name: str, name: str, base_dir: str | Path | None) -> str:
    """A shipped model name (data/turbines/NAME.toml) as it is, or a model file's path (a
    relative path is taken from ``base_dir``, the park file's folder); the model is loaded, so
    that a bad model file is reported when the park is read."""
    from windcli.turbine.model import load_turbine_model, model_names

    if name in model_names():
        return name
    path = Path(name)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if path.suffix != ".toml" or not path.exists():
        raise InputError(
            source,
            field_name,
            name,
            f"one of the turbine models {model_names()} or a model file (.toml; a relative path "
            "is taken from the park file's folder)",
        )
    load_turbine_model(str(path))
    return str(path)


def _names(names: Sequence[str]) -> str:
    shown = ", ".join(repr(n) for n in names[:8])
    return f"[{shown}{', ...' if len(names) > 8 else ''}]"


def _check_connected(
    source: str, bus_names: Sequence[str], grid_bus: int, f: IntArray, t: IntArray
) -> None:
    """Every bus must be reachable from the grid bus (no islands): the buses outside the grid
    bus's connected component, in index order, are the islands."""
    n = len(bus_names)
    graph = coo_array((np.ones(len(f)), (np.asarray(f), np.asarray(t))), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    island = np.flatnonzero(labels != labels[grid_bus])
    if island.size:
        raise InputError(
            source,
            "bus",
            bus_names[island[0]],
            f"a bus connected to the grid bus (island of {island.size} bus(es) found)",
        )


class _Reader:
    """Typed field access that raises :class:`InputError` with the field's full name."""

    def __init__(self, source: str) -> None:
        self.source = source

    def table(self, doc: Mapping[str, Any], key: str) -> Mapping[str, Any]:
        value = doc.get(key)
        if not isinstance(value, dict):
            raise InputError(self.source, f"[{key}]", value, "a table")
        self.known(value, key, key)
        return value

    def array_of_tables(self, doc: Mapping[str, Any], key: str, min_len: int) -> list[Any]:
        value = doc.get(key)
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise InputError(self.source, f"[[{key}]]", value, "an array of tables")
        if len(value) < min_len:
            raise InputError(self.source, f"[[{key}]]", len(value), f"at least {min_len} entries")
        return value

    def string(self, table: Mapping[str, Any], name: str, default: str | None = None) -> str:
        key = name.rsplit(".", 1)[-1]
        if key not in table:
            if default is not None:
                return default
            raise InputError(self.source, name, None, "a string (missing)")
        value = table[key]
        if not isinstance(value, str) or not value:
            raise InputError(self.source, name, value, "a non-empty string")
        return value

    def known(self, table: Mapping[str, Any], kind: str, where: str) -> None:
        """Every key of ``table`` is one windcli knows in a ``kind`` table (KNOWN_KEYS)."""
        check_known_keys(self.source, table, KNOWN_KEYS[kind], where)

    def name(self, table: Mapping[str, Any], name: str) -> str:
        """A name: a non-empty string without control characters, at most MAX_NAME_CHARS."""
        value = self.string(table, name)
        if len(value) > MAX_NAME_CHARS or any(
            unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp") for c in value
        ):
            raise InputError(
                self.source,
                name,
                value,
                f"a name of at most {MAX_NAME_CHARS} characters without control characters",
            )
        return value

    def text(self, table: Mapping[str, Any], name: str) -> str:
        key = name.rsplit(".", 1)[-1]
        value = table.get(key, "")
        if not isinstance(value, str):
            raise InputError(self.source, name, value, "a string")
        return value

    def number(
        self,
        table: Mapping[str, Any],
        name: str,
        default: float | None = None,
        positive: bool = False,
        nonnegative: bool = False,
        within: tuple[float, float] | None = None,
    ) -> float:
        key = name.rsplit(".", 1)[-1]
        if key not in table:
            if default is not None:
                return default
            raise InputError(self.source, name, None, "a number (missing)")
        value = checked_number(
            self.source, name, table[key], positive=positive, nonnegative=nonnegative
        )
        if within is not None and not within[0] <= value <= within[1]:
            raise InputError(
                self.source, name, value, f"a number in [{within[0]:g}, {within[1]:g}]"
            )
        return value

    def ordered(self, lo: float, hi: float, lo_name: str, hi_name: str) -> None:
        if lo > hi:
            raise InputError(self.source, lo_name, lo, f"at most {hi_name} = {hi}")

    def unique(self, names: Sequence[str], what: str, key: str) -> None:
        seen: set[str] = set()
        for i, n in enumerate(names):
            if n in seen:
                raise InputError(self.source, f"{what}[{i}].{key}", n, f"a unique {what} name")
            seen.add(n)

"""Park files to and from other tools: pandapower's JSON network and MATPOWER case files (.m).

Mapping (docs/park-tools.md has the full table):

- buses -> pandapower ``bus`` (``vn_kv``, ``min_vm_pu``/``max_vm_pu`` = eq. (8)); MATPOWER bus rows
  (type 3 at the grid bus, 1 elsewhere; ``mpc.bus_name``);
- the grid bus -> ``ext_grid`` (``vm_pu``, ``va_degree``); MATPOWER: a generator at the ref bus;
- lines -> pandapower ``line`` with ohm/km data: Z [ohm] = z [pu] * kV_from^2 / s_mva,
  C [nF] = b [pu] / (2 pi f Z_base) * 1e9, over ``length_km`` (1 km when the park gives none);
- transformers -> ``trafo`` rated at their ``rating_mva`` where they have one, else at the
  park's base (``sn_mva = s_mva``), with ``vk_percent = 100 |z_pu| sn_mva / s_mva`` and
  ``vkr_percent = 100 r_pu sn_mva / s_mva`` (exact at the base), hv = our from bus,
  lv = our to bus; an off-nominal ``tap`` at the from end -> ``tap_side = "hv"``, one step of
  ``100 (tap - 1)`` percent at position 1; the magnetising branch is the no-load losses alone
  (``pfe_kw = no_load_kw``, ``i0_percent`` its current: no magnetising susceptance; pandapower's
  power flow is ours with ``trafo_model="pi"``);
- ``[[shunt]]`` banks -> pandapower ``shunt`` (``q_mvar`` per step, consumption positive,
  ``step`` in service, ``max_step``; ``windcli_switched``);
- turbines -> static generators (``sgen``, generation positive), ``min_q_mvar``/``max_q_mvar`` =
  eq. (7); windcli's own fields (deload, model, position, shunt bank) as extra ``windcli_*``
  columns that pandapower keeps and ignores.

Importing reads the same tables from any pandapower network and also takes ``impedance`` elements
(per unit on their own ``sn_mva``, converted to the park base) and ``shunt`` elements (as
``[[shunt]]`` banks; one with active power is refused). Anything the park model cannot hold
(loads, PV generators, three-winding transformers, closed bus-bus switches, conductances,
asymmetric impedances) is refused with the table, row and field named. A transformer's
``pfe_kw`` becomes its ``no_load_kw``; a magnetising susceptance (``i0_percent`` beyond the loss
current) is dropped and said in the park's notes.

pandapower is imported only here and only when a conversion is asked for.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray
from windcli.network.park import S_MVA_RANGE, Park

#: default Q range of an imported static generator without min/max_q_mvar: power factor 0.95 on
#: its rating (a common grid-code requirement); documented in docs/park-tools.md
DEFAULT_POWER_FACTOR = 0.95

#: pandapower tables the park model cannot hold: an in-service row is refused
UNSUPPORTED_TABLES = (
    "load",
    "gen",
    "trafo3w",
    "ward",
    "xward",
    "dcline",
    "storage",
    "motor",
    "asymmetric_load",
    "asymmetric_sgen",
    "svc",
    "tcsc",
    "ssc",
    "vsc",
)


def _pandapower(option: str) -> Any:
    try:
        import pandapower
    except ImportError:  # pragma: no cover - pandapower is in the reference/interop extras
        raise InputError(
            option, "pandapower", "not installed", "pip install 'windcli[interop]'"
        ) from None
    return pandapower


def _injections(park: Park, p_mw: Any, q_mvar: Any) -> tuple[FloatArray, FloatArray]:
    p = np.zeros(park.n_turbine) if p_mw is None else np.broadcast_to(p_mw, park.n_turbine)
    q = np.zeros(park.n_turbine) if q_mvar is None else np.broadcast_to(q_mvar, park.n_turbine)
    return np.asarray(p, dtype=float), np.asarray(q, dtype=float)


# ---- pandapower ----------------------------------------------------------------------------------


def _max_i_ka(park: Park, k: int, bus: int) -> float:
    """Branch ``k``'s rating as a current [kA] at ``bus``'s voltage (nan without a rating)."""
    if park.branch_rating_mva is None or not np.isfinite(park.branch_rating_mva[k]):
        return math.nan
    return float(park.branch_rating_mva[k]) / (math.sqrt(3.0) * float(park.bus_kv[bus]))


def _rated_mva(park: Park, k: int) -> float:
    """Branch ``k``'s rating [MVA], or the park's base where it has none."""
    rating = park.branch_rating_mva
    return park.s_mva if rating is None or not np.isfinite(rating[k]) else float(rating[k])


def park_to_pandapower(park: Park, p_mw: Any = None, q_mvar: Any = None, f_hz: float = 50.0) -> Any:
    """A pandapower network of ``park``; static generators inject ``p_mw``, ``q_mvar`` (default 0).

    The network's ``sn_mva`` is the park's base, so per-unit values carry over unchanged.
    """
    pp = _pandapower("park export")
    p, q = _injections(park, p_mw, q_mvar)
    net = pp.create_empty_network(name=park.name, sn_mva=park.s_mva, f_hz=f_hz)
    buses = [
        pp.create_bus(
            net,
            vn_kv=float(kv),
            name=name,
            min_vm_pu=park.v_min_pu,
            max_vm_pu=park.v_max_pu,
        )
        for name, kv in zip(park.bus_names, park.bus_kv, strict=True)
    ]
    pp.create_ext_grid(
        net,
        buses[park.grid_bus],
        vm_pu=park.grid_v_pu,
        va_degree=math.degrees(park.grid_theta_rad),
        name="grid",
    )
    for k, name in enumerate(park.branch_names):
        f, t = int(park.branch_from[k]), int(park.branch_to[k])
        r, x, b = (float(a[k]) for a in (park.branch_r_pu, park.branch_x_pu, park.branch_b_pu))
        if park.branch_is_line[k] and park.branch_tap[k] == 1.0 and park.branch_shift_rad[k] == 0:
            length = float(park.branch_length_km[k])
            length = 1.0 if not np.isfinite(length) or length <= 0 else length
            z_base = float(park.bus_kv[f]) ** 2 / park.s_mva  # [ohm] at the from bus
            pp.create_line_from_parameters(
                net,
                buses[f],
                buses[t],
                length_km=length,
                r_ohm_per_km=r * z_base / length,
                x_ohm_per_km=x * z_base / length,
                c_nf_per_km=b / (2 * math.pi * f_hz * z_base) * 1e9 / length,
                # the rating [MVA at the from bus's kV] as pandapower's current limit (nan: none)
                max_i_ka=_max_i_ka(park, k, f),
                name=name,
                windcli_index=k,
            )
        elif not park.branch_is_line[k] and b == 0.0 and x > 0.0:
            tap = float(park.branch_tap[k])
            # rated at its rating_mva where it has one (pandapower's loading_percent is then
            # ours, the current at each end over sn / (sqrt(3) vn)), else at the park base; the
            # impedance per unit on sn_mva: vk = 100 |z_pu| sn / s_mva
            sn = _rated_mva(park, k)
            pp.create_transformer_from_parameters(
                net,
                hv_bus=buses[f],
                lv_bus=buses[t],
                sn_mva=sn,
                vn_hv_kv=float(park.bus_kv[f]),
                vn_lv_kv=float(park.bus_kv[t]),
                vkr_percent=100.0 * r * sn / park.s_mva,
                vk_percent=100.0 * math.hypot(r, x) * sn / park.s_mva,
                # the no-load losses as the magnetising conductance alone (i0 = its current, so
                # that pandapower's b_m = sqrt(i0^2 - g^2) is 0); pandapower's power flow agrees
                # with ours with trafo_model="pi" (g/2 at each end, windcli/network/ybus.py)
                pfe_kw=_no_load_kw(park, k),
                i0_percent=_no_load_kw(park, k) / (10.0 * sn),
                shift_degree=math.degrees(float(park.branch_shift_rad[k])),
                tap_side="hv",
                tap_neutral=0,
                tap_min=0,
                tap_max=1,
                tap_pos=1,
                tap_step_percent=100.0 * (tap - 1.0),
                tap_step_degree=0.0,
                tap_changer_type="Ratio",
                name=name,
                windcli_index=k,
            )
        else:
            raise InputError(
                park.source,
                f"branch[{k}]",
                name,
                "a line (tap 1, no shift) or a transformer (no charging, x_pu > 0) to export",
            )
    for i, name in enumerate(park.turbine_names):
        extra: dict[str, Any] = {
            "windcli_deload_pct": float(park.turbine_deload_pct[i]),
            "windcli_model": park.turbine_model[i],
        }
        if park.turbine_x_m is not None and park.turbine_y_m is not None:
            extra["windcli_x_m"] = float(park.turbine_x_m[i])
            extra["windcli_y_m"] = float(park.turbine_y_m[i])
        if park.turbine_shunt_steps is not None and park.turbine_shunt_steps[i] > 0:
            assert park.turbine_shunt_step_mvar is not None
            assert park.turbine_shunt_sign is not None
            extra["windcli_shunt_step_mvar"] = float(park.turbine_shunt_step_mvar[i])
            extra["windcli_shunt_steps"] = int(park.turbine_shunt_steps[i])
            extra["windcli_shunt_sign"] = float(park.turbine_shunt_sign[i])
        pp.create_sgen(
            net,
            buses[park.turbine_bus[i]],
            p_mw=float(p[i]),
            q_mvar=float(q[i]),
            name=name,
            type="WP",
            min_q_mvar=float(park.turbine_q_min_pu[i] * park.s_mva),
            max_q_mvar=float(park.turbine_q_max_pu[i] * park.s_mva),
            controllable=True,
            **extra,
        )
    _export_shunts(pp, net, park, buses)
    return net


def _no_load_kw(park: Park, k: int) -> float:
    """Branch ``k``'s no-load losses [kW at 1 pu] (0 without ``no_load_kw``)."""
    return 0.0 if park.branch_no_load_kw is None else float(park.branch_no_load_kw[k])


def _export_shunts(pp: Any, net: Any, park: Park, buses: list[Any]) -> None:
    """The ``[[shunt]]`` banks as pandapower ``shunt`` elements: ``q_mvar`` per step at 1 pu,
    consumption positive (a reactor +, a capacitor -), ``step`` = the steps in service,
    ``max_step`` = the bank's; ``windcli_switched`` says whether it is switched."""
    if not park.n_shunt:
        return
    assert park.shunt_names is not None and park.shunt_bus is not None
    assert park.shunt_step_mvar is not None and park.shunt_sign is not None
    assert park.shunt_steps is not None and park.shunt_steps_on is not None
    assert park.shunt_switched is not None
    for j, name in enumerate(park.shunt_names):
        b = int(park.shunt_bus[j])
        pp.create_shunt(
            net,
            buses[b],
            q_mvar=-float(park.shunt_sign[j] * park.shunt_step_mvar[j]),
            p_mw=0.0,
            vn_kv=float(park.bus_kv[b]),
            step=int(park.shunt_steps_on[j]),
            max_step=int(park.shunt_steps[j]),
            name=name,
            windcli_switched=bool(park.shunt_switched[j]),
        )


def pandapower_json(park: Park, p_mw: Any = None, q_mvar: Any = None) -> str:
    """pandapower's JSON text of :func:`park_to_pandapower`."""
    pp = _pandapower("park export")
    return str(pp.to_json(park_to_pandapower(park, p_mw, q_mvar)))


def _cell(table: Any, row: Any, column: str, default: Any = None) -> Any:
    if column not in table.columns:
        return default
    value = table.at[row, column]
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return default
    return value


def _num(source: str, where: str, value: Any, **kw: bool) -> float:
    from windcli.core.validate import checked_number

    if isinstance(value, np.generic):
        value = value.item()
    return checked_number(source, where, value, **kw)


def _unique_names(raw: list[Any], prefix: str, index: list[Any]) -> list[str]:
    """Names from a table column; missing ones become PREFIX<index>, repeats get #<index>."""
    names: list[str] = []
    seen: set[str] = set()
    for value, idx in zip(raw, index, strict=True):
        name = str(value) if isinstance(value, str) and value else f"{prefix}{idx}"
        if name in seen:
            name = f"{name}#{idx}"
        seen.add(name)
        names.append(name)
    return names


#: the tables the import reads
READ_TABLES = ("bus", "line", "trafo", "impedance", "sgen", "ext_grid", "switch", "shunt")


def _is_table(table: Any) -> bool:
    return hasattr(table, "columns") and hasattr(table, "index") and hasattr(table, "at")


def _in_service(net: Any, table_name: str) -> Any:
    """The in-service rows of ``net[table_name]``, or None when there are none."""
    table = net.get(table_name, None)
    if table is not None and not _is_table(table):
        raise InputError("pandapower network", table_name, type(table).__name__, "a table")
    if table is None or len(table) == 0:
        return None
    if "in_service" in table.columns:
        table = table[table["in_service"].astype(bool)]
    return table if len(table) else None


@dataclass
class _Import:
    """What the steps of :func:`pandapower_to_doc` share: the network, its base, its in-service
    buses (name and kV by pandapower index), the lines and transformers opened by a switch, and
    the notes gathered for the park."""

    net: Any
    source: str
    s_mva: float
    f_hz: float
    name_of: dict[Any, str]
    kv_of: dict[Any, float]
    open_elements: set[tuple[str, int]]
    notes: list[str]

    def num(self, where: str, value: Any, **kw: bool) -> float:
        return _num(self.source, where, value, **kw)

    def bus_ref(self, table: str, row: Any, column: str) -> str | None:
        """The park bus name of ``net[table].at[row, column]`` (None: an out-of-service bus)."""
        b = int(self.net[table].at[row, column])
        return self.name_of.get(b)

    def rows(
        self, table_name: str, table: Any, ends: tuple[str, ...]
    ) -> Iterator[tuple[Any, str, str, tuple[str, ...]]]:
        """Each row of ``table`` (rows of ``net[table_name]``) with its unique name, its field
        prefix (``line[3]``) and the park bus names at the columns ``ends``; a row at an
        out-of-service bus is out of service, as pandapower treats it, and skipped."""
        names = _unique_names(list(table["name"]), table_name, list(table.index))
        for idx, name in zip(table.index, names, strict=True):
            at = tuple(self.bus_ref(table_name, idx, column) for column in ends)
            if all(b is not None for b in at):
                yield idx, name, f"{table_name}[{idx}]", cast(tuple[str, ...], at)

    def closed(self, table_name: str) -> Any:
        """In-service rows of a branch table that no open switch disconnects (or None)."""
        table = _in_service(self.net, table_name)
        if table is None:
            return None
        return table[[(table_name, int(i)) not in self.open_elements for i in table.index]]


def _refuse_unsupported(net: Any, source: str) -> None:
    """An in-service row of a table the park model cannot hold is an :class:`InputError`."""
    for name in UNSUPPORTED_TABLES:
        table = _in_service(net, name)
        if table is not None:
            raise InputError(
                source,
                f"{name}[{table.index[0]}]",
                str(_cell(table, table.index[0], "name", "")),
                f"no in-service '{name}' element (a windcli park holds an external grid, "
                "lines, two-winding transformers, impedances and static generators)",
            )


def _open_elements(net: Any, source: str) -> set[tuple[str, int]]:
    """Lines and transformers opened by an in-service switch; a closed bus-bus switch is
    refused."""
    open_elements: set[tuple[str, int]] = set()
    switch = _in_service(net, "switch")
    if switch is not None:
        for idx in switch.index:
            et, closed = str(switch.at[idx, "et"]), bool(switch.at[idx, "closed"])
            if et == "b" and closed:
                raise InputError(
                    source,
                    f"switch[{idx}]",
                    "closed bus-bus switch",
                    "no closed bus-bus switches (merge the two buses first)",
                )
            if et in ("l", "t") and not closed:
                open_elements.add(
                    ("line" if et == "l" else "trafo", int(switch.at[idx, "element"]))
                )
    return open_elements


def _voltage_limits(bus: Any, notes: list[str]) -> tuple[float, float]:
    """Eq. (8)'s band: the tightest min/max_vm_pu of the buses, or 0.9..1.1 pu (said in notes)."""
    v_lo = bus["min_vm_pu"].dropna() if "min_vm_pu" in bus.columns else []
    v_hi = bus["max_vm_pu"].dropna() if "max_vm_pu" in bus.columns else []
    if len(v_lo) and len(v_hi):
        return float(np.max(v_lo)), float(np.min(v_hi))
    notes.append("no bus voltage limits (min/max_vm_pu): 0.9..1.1 pu assumed")
    return 0.9, 1.1


def _line_branches(imp: _Import) -> list[dict[str, Any]]:
    """Branches of the in-service lines: ohm/km data per unit on the from bus, over length and
    parallel systems."""
    branches: list[dict[str, Any]] = []
    line = imp.closed("line")
    if line is None:
        return branches
    for idx, name, where, (fb, tb) in imp.rows("line", line, ("from_bus", "to_bus")):
        length = imp.num(f"{where}.length_km", line.at[idx, "length_km"], positive=True)
        parallel = imp.num(f"{where}.parallel", _cell(line, idx, "parallel", 1), positive=True)
        g = imp.num(f"{where}.g_us_per_km", _cell(line, idx, "g_us_per_km", 0.0))
        if g != 0.0:
            raise InputError(imp.source, f"{where}.g_us_per_km", g, "0 (no line conductance)")
        z_base = imp.kv_of[int(line.at[idx, "from_bus"])] ** 2 / imp.s_mva
        r_ohm = imp.num(f"{where}.r_ohm_per_km", line.at[idx, "r_ohm_per_km"])
        x_ohm = imp.num(f"{where}.x_ohm_per_km", line.at[idx, "x_ohm_per_km"])
        c_nf = imp.num(f"{where}.c_nf_per_km", line.at[idx, "c_nf_per_km"])
        branches.append(
            {
                "name": name,
                "from": fb,
                "to": tb,
                "r_pu": r_ohm * length / parallel / z_base,
                "x_pu": x_ohm * length / parallel / z_base,
                "b_pu": 2 * math.pi * imp.f_hz * c_nf * 1e-9 * length * parallel * z_base,
                "kind": "line",
                "length_km": length,
                "_order": _cell(line, idx, "windcli_index", math.inf),
            }
        )
    return branches


def _tap_rated_kv(imp: _Import, trafo: Any, idx: Any) -> tuple[float, float]:
    """The rated hv and lv voltages of a transformer with its tap changer's position applied
    (percent steps only: the rated voltage on the tap side moves)."""
    where = f"trafo[{idx}]"
    vn_hv = imp.num(f"{where}.vn_hv_kv", trafo.at[idx, "vn_hv_kv"], positive=True)
    vn_lv = imp.num(f"{where}.vn_lv_kv", trafo.at[idx, "vn_lv_kv"], positive=True)
    step = _cell(trafo, idx, "tap_step_percent", 0.0)
    pos, neutral = _cell(trafo, idx, "tap_pos", 0.0), _cell(trafo, idx, "tap_neutral", 0.0)
    side = _cell(trafo, idx, "tap_side", "hv")
    degree = _cell(trafo, idx, "tap_step_degree", 0.0)
    if degree and float(degree) != 0.0 and float(pos) != float(neutral):
        raise InputError(
            imp.source, f"{where}.tap_step_degree", degree, "0 (no phase-shifting taps)"
        )
    factor = 1.0 + (float(pos) - float(neutral)) * float(step) / 100.0
    if side == "hv":
        vn_hv *= factor
    elif side == "lv":
        vn_lv *= factor
    else:
        raise InputError(imp.source, f"{where}.tap_side", side, "'hv' or 'lv'")
    return vn_hv, vn_lv


def _trafo_branches(imp: _Import) -> list[dict[str, Any]]:
    """Branches of the in-service two-winding transformers (pandapower's model: ideal ratio at
    the hv end, impedance referred to the lv bus); dropped magnetising data said in the notes."""
    branches: list[dict[str, Any]] = []
    trafo = imp.closed("trafo")
    dropped_magnetising = []
    if trafo is not None:
        for idx, name, where, (hv, lv) in imp.rows("trafo", trafo, ("hv_bus", "lv_bus")):
            sn = imp.num(f"{where}.sn_mva", trafo.at[idx, "sn_mva"], positive=True)
            vk = imp.num(f"{where}.vk_percent", trafo.at[idx, "vk_percent"], positive=True)
            vkr = imp.num(f"{where}.vkr_percent", trafo.at[idx, "vkr_percent"], nonnegative=True)
            if vkr > vk:
                raise InputError(
                    imp.source, f"{where}.vkr_percent", vkr, f"at most vk_percent = {vk}"
                )
            parallel = imp.num(f"{where}.parallel", _cell(trafo, idx, "parallel", 1), positive=True)
            vn_hv, vn_lv = _tap_rated_kv(imp, trafo, idx)
            kv_hv = imp.kv_of[int(trafo.at[idx, "hv_bus"])]
            kv_lv = imp.kv_of[int(trafo.at[idx, "lv_bus"])]
            ratio = (vn_hv / kv_hv) / (vn_lv / kv_lv)
            z_ref = (vn_lv / kv_lv) ** 2 * imp.s_mva / sn / parallel
            z_pu, r_pu = vk / 100.0 * z_ref, vkr / 100.0 * z_ref
            no_load_kw, beyond = _no_load_of(imp, trafo, idx, where, sn, parallel, kv_lv)
            if beyond:
                dropped_magnetising.append(name)
            b: dict[str, Any] = {
                "name": name,
                "from": hv,
                "to": lv,
                "r_pu": r_pu,
                "x_pu": math.sqrt(max(z_pu**2 - r_pu**2, 0.0)),
                "kind": "transformer",
                "_order": _cell(trafo, idx, "windcli_index", math.inf),
            }
            if ratio != 1.0:
                b["tap"] = ratio
            if no_load_kw:
                b["no_load_kw"] = _tidy(no_load_kw)
            shift = imp.num(f"{where}.shift_degree", _cell(trafo, idx, "shift_degree", 0.0))
            if shift != 0.0:
                b["shift_deg"] = shift
            branches.append(b)
    if dropped_magnetising:
        imp.notes.append(
            "magnetising susceptance (i0_percent beyond the no-load loss current) not "
            "modelled: " + ", ".join(dropped_magnetising)
        )
    return branches


def _no_load_of(
    imp: _Import, trafo: Any, idx: Any, where: str, sn: float, parallel: float, kv_lv: float
) -> tuple[float, bool]:
    """A transformer's no-load losses as the park's ``no_load_kw`` (at its buses' nominal
    voltage: pandapower's g is pfe_kw at vn_lv_kv, referred to the lv bus's kV, times the
    parallel units), and whether its ``i0_percent`` asks a magnetising susceptance beyond the
    loss current (not modelled, said in the notes)."""
    pfe = imp.num(f"{where}.pfe_kw", _cell(trafo, idx, "pfe_kw", 0.0), nonnegative=True)
    i0 = imp.num(f"{where}.i0_percent", _cell(trafo, idx, "i0_percent", 0.0), nonnegative=True)
    vn_lv = imp.num(f"{where}.vn_lv_kv", trafo.at[idx, "vn_lv_kv"], positive=True)
    i0_loss = pfe / (10.0 * sn)  # the loss current in percent of rated: 100 pfe / (1e3 sn)
    return pfe * parallel * (kv_lv / vn_lv) ** 2, i0 > i0_loss * (1.0 + 1e-9) + 1e-15


#: the columns of a pandapower impedance read (symmetric, no shunt admittance accepted)
_IMPEDANCE_COLUMNS = ("rft_pu", "xft_pu", "rtf_pu", "xtf_pu", "gf_pu", "bf_pu", "gt_pu", "bt_pu")


def _impedance_branches(imp: _Import) -> list[dict[str, Any]]:
    """Branches of the in-service impedance elements (per unit on their own ``sn_mva``)."""
    branches: list[dict[str, Any]] = []
    table = _in_service(imp.net, "impedance")
    if table is None:
        return branches
    for idx, name, where, (fb, tb) in imp.rows("impedance", table, ("from_bus", "to_bus")):
        sn = imp.num(f"{where}.sn_mva", table.at[idx, "sn_mva"], positive=True)
        vals = {c: imp.num(f"{where}.{c}", _cell(table, idx, c, 0.0)) for c in _IMPEDANCE_COLUMNS}
        for a, bb in (("rft_pu", "rtf_pu"), ("xft_pu", "xtf_pu")):
            if vals[a] != vals[bb]:
                raise InputError(imp.source, f"{where}.{bb}", vals[bb], f"equal to {a} (symmetric)")
        for c in ("gf_pu", "bf_pu", "gt_pu", "bt_pu"):
            if vals[c] != 0.0:
                raise InputError(imp.source, f"{where}.{c}", vals[c], "0 (no shunt admittance)")
        branches.append(
            {
                "name": name,
                "from": fb,
                "to": tb,
                "r_pu": vals["rft_pu"] * imp.s_mva / sn,
                "x_pu": vals["xft_pu"] * imp.s_mva / sn,
                "kind": "line",
            }
        )
    return branches


def _turbine(
    imp: _Import, sgen: Any, idx: Any, where: str, name: str, at: str
) -> tuple[dict[str, Any], bool]:
    """The turbine of one static generator, and whether its Q range was defaulted (power factor
    :data:`DEFAULT_POWER_FACTOR` on ``sn_mva``, eq. (7))."""
    defaulted = False
    q_lo, q_hi = _cell(sgen, idx, "min_q_mvar"), _cell(sgen, idx, "max_q_mvar")
    if q_lo is None or q_hi is None:
        sn = _cell(sgen, idx, "sn_mva")
        if sn is None:
            raise InputError(
                imp.source,
                f"{where}.max_q_mvar",
                None,
                "min_q_mvar and max_q_mvar, or sn_mva (then Q at power factor 0.95)",
            )
        sn = imp.num(f"{where}.sn_mva", sn, positive=True)
        q_hi = sn * math.sin(math.acos(DEFAULT_POWER_FACTOR))
        q_lo = -q_hi
        defaulted = True
    t: dict[str, Any] = {
        "name": name,
        "bus": at,
        "q_min_mvar": imp.num(f"{where}.min_q_mvar", q_lo),
        "q_max_mvar": imp.num(f"{where}.max_q_mvar", q_hi),
    }
    deload = _cell(sgen, idx, "windcli_deload_pct")
    if deload is not None:
        t["deload_pct"] = imp.num(f"{where}.windcli_deload_pct", deload, nonnegative=True)
    model = _cell(sgen, idx, "windcli_model")
    if model is not None:
        t["model"] = str(model)
    steps = _cell(sgen, idx, "windcli_shunt_steps")
    if steps is not None and int(steps) > 0:
        t["shunt_steps"] = int(steps)
        t["shunt_step_mvar"] = imp.num(
            f"{where}.windcli_shunt_step_mvar", _cell(sgen, idx, "windcli_shunt_step_mvar")
        )
        sign = _cell(sgen, idx, "windcli_shunt_sign", 1.0)
        t["shunt_kind"] = "capacitive" if float(sign) > 0 else "inductive"
    x, y = _cell(sgen, idx, "windcli_x_m"), _cell(sgen, idx, "windcli_y_m")
    if x is not None and y is not None:
        t["x_m"] = imp.num(f"{where}.windcli_x_m", x)
        t["y_m"] = imp.num(f"{where}.windcli_y_m", y)
    return t, defaulted


#: the sgen types taken as wind turbines: pandapower's "WP" (wind power, what windcli exports),
#: its default "wye" and none; "PV", "CHP", "motor", ... are refused
WIND_SGEN_TYPES = ("WP", "WYE", "")


def _turbines(imp: _Import) -> list[dict[str, Any]]:
    """The turbines of the in-service static generators; positions only when all have one."""
    sgen = _in_service(imp.net, "sgen")
    if sgen is None:
        raise InputError(
            imp.source, "sgen", 0, "at least one in-service static generator (turbine)"
        )
    turbines: list[dict[str, Any]] = []
    defaulted_q: list[str] = []
    for idx in sgen.index:  # a PV plant or a CHP is not a wind turbine (eqs. (6)-(7), (10)-(25))
        kind = _cell(sgen, idx, "type", "")
        if isinstance(kind, str) and kind.strip().upper() not in WIND_SGEN_TYPES:
            raise InputError(
                imp.source,
                f"sgen[{idx}].type",
                kind,
                f"a wind turbine's type ({', '.join(repr(t) for t in WIND_SGEN_TYPES if t)}, or "
                "none): windcli models only wind turbines (take the element out of service)",
            )
    for idx, name, where, (at,) in imp.rows("sgen", sgen, ("bus",)):
        t, defaulted = _turbine(imp, sgen, idx, where, name, at)
        if defaulted:
            defaulted_q.append(name)
        turbines.append(t)
    if defaulted_q:
        imp.notes.append(
            f"Q limits at power factor {DEFAULT_POWER_FACTOR} of sn_mva (no min/max_q_mvar): "
            + ", ".join(defaulted_q)
        )
    if any("x_m" in t for t in turbines) and not all("x_m" in t for t in turbines):
        for t in turbines:
            t.pop("x_m", None)
            t.pop("y_m", None)
    return turbines


def pandapower_to_doc(net: Any, source: str) -> dict[str, Any]:
    """A park document from a pandapower network (see the module docstring for the mapping)."""
    notes: list[str] = [f"imported from pandapower network {source}"]
    for name in (*READ_TABLES, *UNSUPPORTED_TABLES):  # a table that is a string, a number...
        if name in net and not _is_table(net[name]):
            raise InputError(source, name, type(net[name]).__name__, "a table (a DataFrame)")
    s_mva = _num(source, "sn_mva", net.sn_mva, positive=True)
    if not S_MVA_RANGE[0] <= s_mva <= S_MVA_RANGE[1]:  # the park files' base range
        raise InputError(
            source, "sn_mva", s_mva, f"a base in [{S_MVA_RANGE[0]:g}, {S_MVA_RANGE[1]:g}] MVA"
        )
    f_hz = _num(source, "f_hz", net.f_hz, positive=True)
    _refuse_unsupported(net, source)
    bus = _in_service(net, "bus")
    if bus is None:
        raise InputError(source, "bus", 0, "at least two in-service buses")
    open_elements = _open_elements(net, source)
    bus_idx = list(bus.index)
    bus_names = _unique_names(list(bus["name"]), "bus", bus_idx)
    name_of = dict(zip(bus_idx, bus_names, strict=True))
    kv_of = {i: _num(source, f"bus[{i}].vn_kv", bus.at[i, "vn_kv"], positive=True) for i in bus_idx}

    ext = _in_service(net, "ext_grid")
    if ext is None or len(ext) != 1:
        raise InputError(
            source, "ext_grid", 0 if ext is None else len(ext), "exactly one in-service ext_grid"
        )
    e = ext.index[0]
    grid_bus = int(ext.at[e, "bus"])
    if grid_bus not in name_of:
        raise InputError(source, f"ext_grid[{e}].bus", grid_bus, "an in-service bus")
    v_min, v_max = _voltage_limits(bus, notes)

    imp = _Import(net, source, s_mva, f_hz, name_of, kv_of, open_elements, notes)
    branches = _line_branches(imp) + _trafo_branches(imp) + _impedance_branches(imp)
    if not branches:
        raise InputError(source, "line/trafo/impedance", 0, "at least one in-service branch")
    # the branch order of an exported park (windcli_index), then pandapower's table order
    branches.sort(key=lambda br: float(br.pop("_order", math.inf)))
    for br in branches:
        for key in ("r_pu", "x_pu", "b_pu", "tap"):
            if key in br:
                br[key] = _tidy(br[key])
    turbines = _turbines(imp)
    shunts = _shunts(imp)
    doc: dict[str, Any] = {
        "park": {"name": str(net.name or Path(source).stem), "notes": "; ".join(notes)},
        "base": {"s_mva": s_mva},
        "grid": {
            "bus": name_of[grid_bus],
            "v_pu": _num(source, f"ext_grid[{e}].vm_pu", ext.at[e, "vm_pu"], positive=True),
            "theta_rad": math.radians(
                _num(source, f"ext_grid[{e}].va_degree", _cell(ext, e, "va_degree", 0.0))
            ),
        },
        "limits": {"v_min_pu": v_min, "v_max_pu": v_max},
        "bus": [{"name": name_of[i], "kv": kv_of[i]} for i in bus_idx],
        "branch": branches,
        "turbine": turbines,
    }
    if shunts:
        doc["shunt"] = shunts
    return doc


def _shunts(imp: _Import) -> list[dict[str, Any]]:
    """The in-service pandapower ``shunt`` elements as ``[[shunt]]`` banks: Q per step at the
    bus's nominal voltage (pandapower's ``q_mvar`` at ``vn_kv``, consumption positive), the
    steps; ``windcli_switched`` (an exported park's) makes a switched bank of ``max_step``
    steps, otherwise a fixed bank of the ``step`` in service. A shunt with active power (a
    conductance) is refused."""
    out: list[dict[str, Any]] = []
    table = _in_service(imp.net, "shunt")
    if table is None:
        return out
    for idx, name, where, (bus,) in imp.rows("shunt", table, ("bus",)):
        p = imp.num(f"{where}.p_mw", _cell(table, idx, "p_mw", 0.0))
        if p != 0.0:
            raise InputError(imp.source, f"{where}.p_mw", p, "0 (no shunt conductance)")
        q = imp.num(f"{where}.q_mvar", table.at[idx, "q_mvar"])
        kv = imp.kv_of[int(table.at[idx, "bus"])]
        vn = imp.num(f"{where}.vn_kv", _cell(table, idx, "vn_kv", kv), positive=True)
        step = imp.num(f"{where}.step", _cell(table, idx, "step", 1), nonnegative=True)
        max_step = imp.num(f"{where}.max_step", _cell(table, idx, "max_step", 1), positive=True)
        switched = bool(_cell(table, idx, "windcli_switched", False))
        steps = max_step if switched else step
        if q == 0.0 or steps == 0:
            continue  # no Q in service: nothing of the network
        out.append(
            {
                "name": name,
                "bus": bus,
                "kind": "inductive" if q > 0 else "capacitive",
                "step_mvar": _tidy(abs(q) * (kv / vn) ** 2),
                "steps": int(steps),
                "switched": switched,
            }
        )
    return out


def _tidy(value: float) -> float:
    """Drop the last digits' noise of a unit conversion (0.0603 rather than 0.06029999999999999);
    a relative change below 1e-13."""
    return float(f"{value:.14g}")


def read_pandapower_json(path: str | Path) -> dict[str, Any]:
    """A park document from a pandapower JSON file; bad files raise :class:`InputError`."""
    import warnings

    from windcli.core.io import read_input_text

    source = str(path)
    pp = _pandapower(source)
    text = read_input_text(path, "pandapower JSON file")  # the one reader: size, FIFO, UTF-8
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            net = pp.from_json_string(text)
    except Exception as exc:  # pandapower raises many kinds for a bad file
        raise InputError(
            source, "JSON", f"{type(exc).__name__}: {exc}", "a pandapower network"
        ) from None
    if not hasattr(net, "bus"):
        raise InputError(source, "JSON", type(net).__name__, "a pandapower network")
    return pandapower_to_doc(net, source)


# ---- MATPOWER ------------------------------------------------------------------------------------


def matpower_case(park: Park, p_mw: Any = None, q_mvar: Any = None) -> str:
    """A MATPOWER case file (version 2) of ``park``: turbines as generators at PQ buses (their
    fixed injection, MATPOWER's makeSbus), the external grid as the generator at the ref bus."""
    p, q = _injections(park, p_mw, q_mvar)
    name = re.sub(r"\W", "_", park.name) or "park"
    lines = [
        f"function mpc = {name}",
        f"%{name.upper()} windcli park '{park.name}' exported by windcli (pu on baseMVA).",
        "%   Turbines are generators at PQ buses (type 1); the first generator is the external",
        "%   grid at the ref bus. Branches with ratio 0 are lines, ratio != 0 transformers.",
        "mpc.version = '2';",
        f"mpc.baseMVA = {park.s_mva!r};",
        "",
        "%% bus data",
        "%\tbus_i\ttype\tPd\tQd\tGs\tBs\tarea\tVm\tVa\tbaseKV\tzone\tVmax\tVmin",
        "mpc.bus = [",
    ]
    gs_mw, bs_mvar = _matpower_bus_shunts(park)
    for b in range(park.n_bus):
        grid = b == park.grid_bus
        vm = park.grid_v_pu if grid else 1.0
        va = math.degrees(park.grid_theta_rad) if grid else 0.0
        lines.append(
            f"\t{b + 1}\t{3 if grid else 1}\t0\t0\t{_g(gs_mw[b])}\t{_g(bs_mvar[b])}\t1"
            f"\t{vm!r}\t{va!r}"
            f"\t{float(park.bus_kv[b])!r}\t1\t{park.v_max_pu!r}\t{park.v_min_pu!r};"
        )
    lines += [
        "];",
        "",
        "%% generator data",
        "%\tbus\tPg\tQg\tQmax\tQmin\tVg\tmBase\tstatus\tPmax\tPmin",
        "mpc.gen = [",
        f"\t{park.grid_bus + 1}\t0\t0\t9999\t-9999\t{park.grid_v_pu!r}\t{park.s_mva!r}"
        "\t1\t9999\t-9999;",
    ]
    for i in range(park.n_turbine):
        q_lo = float(park.turbine_q_min_pu[i] * park.s_mva)
        q_hi = float(park.turbine_q_max_pu[i] * park.s_mva)
        lines.append(
            f"\t{int(park.turbine_bus[i]) + 1}\t{float(p[i])!r}\t{float(q[i])!r}"
            f"\t{q_hi!r}\t{q_lo!r}\t1\t{park.s_mva!r}\t1\t{max(float(p[i]), 0.0)!r}\t0;"
        )
    lines += [
        "];",
        "",
        "%% branch data",
        "%\tfbus\ttbus\tr\tx\tb\trateA\trateB\trateC\tratio\tangle\tstatus\tangmin\tangmax",
        "mpc.branch = [",
    ]
    for k in range(park.n_branch):
        ratio = 0.0 if park.branch_is_line[k] and park.branch_tap[k] == 1.0 else park.branch_tap[k]
        lines.append(
            f"\t{int(park.branch_from[k]) + 1}\t{int(park.branch_to[k]) + 1}"
            f"\t{float(park.branch_r_pu[k])!r}\t{float(park.branch_x_pu[k])!r}"
            f"\t{float(park.branch_b_pu[k])!r}\t0\t0\t0\t{float(ratio)!r}"
            f"\t{math.degrees(float(park.branch_shift_rad[k]))!r}\t1\t-360\t360;"
        )
    lines += ["];", ""]

    def cell(field: str, names: tuple[str, ...]) -> list[str]:
        quoted = ";\n".join("\t'" + n.replace("'", "''") + "'" for n in names)
        return [f"mpc.{field} = {{", quoted, "};", ""]

    lines += cell("bus_name", park.bus_names)
    lines += cell("gen_name", ("grid", *park.turbine_names))
    lines += cell("branch_name", park.branch_names)
    return "\n".join(lines)


def _matpower_bus_shunts(park: Park) -> tuple[FloatArray, FloatArray]:
    """MATPOWER's bus Gs [MW] and Bs [MVAr] at 1 pu: the ``[[shunt]]`` steps in service (Bs,
    capacitive +) and the transformers' no-load conductance, g/2 at each end (g/2 / tap^2 at the
    from end: windcli/network/ybus.py), which MATPOWER's branch model has no place for."""
    y = park.bus_shunt_pu() * park.s_mva
    gs, bs = y.real.copy(), y.imag.copy()
    if park.branch_no_load_kw is not None:
        half_mw = 0.5 * park.branch_no_load_kw / 1e3
        np.add.at(gs, park.branch_from, half_mw / park.branch_tap**2)
        np.add.at(gs, park.branch_to, half_mw)
    return gs, bs


def _g(value: float) -> str:
    """A bus shunt figure of a MATPOWER row: 0 as 0 (the rows of a park without shunts as
    before), else its repr."""
    return "0" if value == 0.0 else repr(float(value))


_MATRIX = re.compile(r"mpc\.(\w+)\s*=\s*\[(.*?)\]\s*;", re.S)
_CELL = re.compile(r"mpc\.(\w+)\s*=\s*\{(.*?)\}\s*;", re.S)
_SCALAR = re.compile(r"mpc\.(\w+)\s*=\s*([-+0-9.eE]+)\s*;")


def _strip_comments(text: str) -> str:
    return "\n".join(re.sub(r"%.*", "", line) for line in text.splitlines())


def parse_matpower(text: str, source: str) -> dict[str, Any]:
    """The numeric matrices, cell arrays of strings and scalars of a MATPOWER case file."""
    body = _strip_comments(text)
    out: dict[str, Any] = {}
    for m in _SCALAR.finditer(body):
        out[m.group(1)] = float(m.group(2))
    for m in _MATRIX.finditer(body):
        rows = [r.split() for r in re.split(r"[;\n]", m.group(2).replace(",", " ")) if r.strip()]
        try:
            data = [[float(v) for v in r] for r in rows]
        except ValueError as exc:
            raise InputError(source, f"mpc.{m.group(1)}", str(exc), "numbers") from None
        if len({len(r) for r in data}) > 1:
            raise InputError(source, f"mpc.{m.group(1)}", "ragged rows", "rows of equal length")
        out[m.group(1)] = np.array(data, dtype=float)
    for m in _CELL.finditer(text):  # strings may hold '%': match on the raw text
        out[m.group(1)] = [
            s.replace("''", "'") for s in re.findall(r"'((?:[^']|'')*)'", m.group(2))
        ]
    return out


def matpower_to_doc(text: str, source: str) -> dict[str, Any]:
    """A park document from a MATPOWER case: the ref bus is the grid; generators elsewhere are
    turbines (Q limits from Qmin/Qmax); loads, shunts and PV buses are refused."""
    mpc = parse_matpower(text, source)
    for key, cols in (("bus", 13), ("gen", 10), ("branch", 11)):
        if key not in mpc:
            raise InputError(source, f"mpc.{key}", None, "a matrix (missing)")
        if mpc[key].ndim != 2 or mpc[key].shape[1] < cols:
            raise InputError(source, f"mpc.{key}", mpc[key].shape, f"at least {cols} columns")
    if "baseMVA" not in mpc:
        raise InputError(source, "mpc.baseMVA", None, "a number (missing)")
    s_mva = _num(source, "mpc.baseMVA", mpc["baseMVA"], positive=True)
    bus, gen, branch = mpc["bus"], mpc["gen"], mpc["branch"]
    ids = [int(v) for v in bus[:, 0]]
    names = mpc.get("bus_name") or [str(i) for i in ids]
    if len(names) != len(ids):
        raise InputError(source, "mpc.bus_name", len(names), f"{len(ids)} names (one per bus)")
    name_of = dict(zip(ids, names, strict=True))
    ref = np.flatnonzero(bus[:, 1] == 3)
    if ref.size != 1:
        raise InputError(source, "mpc.bus(:, BUS_TYPE)", ref.size, "exactly one ref bus (type 3)")
    for k in range(bus.shape[0]):
        for col, label in ((2, "PD"), (3, "QD"), (4, "GS"), (5, "BS")):
            if bus[k, col] != 0.0:
                raise InputError(
                    source, f"mpc.bus({k + 1}, {label})", bus[k, col], "0 (no loads or shunts)"
                )
        if bus[k, 1] == 2:
            raise InputError(source, f"mpc.bus({k + 1}, BUS_TYPE)", 2, "1 or 3 (no PV buses)")
    ref_id = ids[int(ref[0])]
    gen_names = mpc.get("gen_name") or [f"G{k + 1}" for k in range(gen.shape[0])]
    turbines = []
    grid_v = None
    for k in range(gen.shape[0]):
        if gen[k, 7] <= 0:
            continue
        gb = int(gen[k, 0])
        if gb not in name_of:
            raise InputError(source, f"mpc.gen({k + 1}, GEN_BUS)", gb, "a bus number of mpc.bus")
        if gb == ref_id:
            grid_v = float(gen[k, 5])
            continue
        turbines.append(
            {
                "name": gen_names[k],
                "bus": name_of[gb],
                "q_min_mvar": float(gen[k, 4]),
                "q_max_mvar": float(gen[k, 3]),
            }
        )
    branch_names = mpc.get("branch_name")
    branches = []
    for k in range(branch.shape[0]):
        if branch[k, 10] <= 0:
            continue
        f, t = int(branch[k, 0]), int(branch[k, 1])
        for col, v in ((0, f), (1, t)):
            if v not in name_of:
                raise InputError(source, f"mpc.branch({k + 1}, {col + 1})", v, "a bus number")
        ratio = float(branch[k, 8])
        b: dict[str, Any] = {
            "from": name_of[f],
            "to": name_of[t],
            "r_pu": float(branch[k, 2]),
            "x_pu": float(branch[k, 3]),
            "b_pu": float(branch[k, 4]),
            "kind": "line" if ratio == 0.0 else "transformer",
        }
        if branch_names and len(branch_names) == branch.shape[0]:
            b["name"] = branch_names[k]
        if ratio not in (0.0, 1.0):
            b["tap"] = ratio
        if branch[k, 9] != 0.0:
            b["shift_deg"] = float(branch[k, 9])
        branches.append(b)
    r = int(ref[0])
    return {
        "park": {"name": Path(source).stem, "notes": f"imported from MATPOWER case {source}"},
        "base": {"s_mva": s_mva},
        "grid": {
            "bus": name_of[ref_id],
            "v_pu": float(bus[r, 7]) if grid_v is None else grid_v,
            "theta_rad": math.radians(float(bus[r, 8])),
        },
        "limits": {
            "v_min_pu": float(np.max(bus[:, 12])),
            "v_max_pu": float(np.min(bus[:, 11])),
        },
        "bus": [{"name": name_of[i], "kv": float(bus[k, 9])} for k, i in enumerate(ids)],
        "branch": branches,
        "turbine": turbines,
    }


def read_matpower(path: str | Path) -> dict[str, Any]:
    from windcli.core.io import read_input_text

    source = str(path)
    text = read_input_text(path, "MATPOWER case file (.m)")  # the one reader: size, FIFO, UTF-8
    return matpower_to_doc(text, source)


def read_foreign(path: str | Path, fmt: str | None = None) -> dict[str, Any]:
    """A park document from a pandapower JSON (``.json``) or MATPOWER case (``.m``) file."""
    fmt = fmt or ("matpower" if str(path).endswith(".m") else "pandapower")
    return read_matpower(path) if fmt == "matpower" else read_pandapower_json(path)

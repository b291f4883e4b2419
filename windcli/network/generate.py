"""Generated parks for tests, benchmarks and studies: radial feeders of paper-like turbines.

Each feeder leaves the MV substation bus with a first section of ``first_km`` and then
``spacing_km`` between turbines, with the paper's per-km impedance (Table I: Z1 and Z2 give
0.641 + j0.0503 pu/km on 100 MVA) and the paper's stator transformers (Xt = 6.667 pu). The farm
transformer is sized at 0.75 MVA per turbine with 5 % reactance, like the paper's 3.75 MVA for
five turbines.

With ``array_kv`` or ``cable`` (:func:`generate_park`), the feeders are three-core XLPE cables of
the cable library (windcli/network/cables.py, docs/cables.md) at the array voltage instead: R, X
and the charging B of each section per unit on the park's base, each section sized by the
current it carries at rated power (``cable="auto"``, the default then) or one named cable
throughout; the transformers scale with ``turbine_mw`` (docs/cables.md "Generated parks") and
are rated at their sizes (``rating_mva``: 0.75 MVA per 0.66 MW turbine, the farm transformer
0.75 MVA per turbine).
Without those arguments the document is the paper-cable park, byte for byte as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

R_PU_PER_KM = 0.7690 / 1.2  # Table I, Z1
X_PU_PER_KM = 0.0603 / 1.2
XT_PU = 6.667  # Table I, stator transformer
#: the most turbines a generated park may have: 20x the largest benchmark park (5000), and a
#: file of ~40 MB; more would take minutes to write and hours to dispatch
MAX_GENERATED_TURBINES = 100_000


#: the paper's turbine (660 kW) for which XT_PU and the farm transformer's 0.75 MVA per turbine
#: are sized; library parks scale both with turbine_mw / PAPER_TURBINE_MW
PAPER_TURBINE_MW = 0.66
#: the nominal voltage given to the GRID bus of a library park (informative: bus kv values are
#: not used in per unit, docs/park-format.md); the paper park's 63 kV is kept otherwise
LIBRARY_GRID_KV = 132.0


@dataclass(frozen=True)
class GeneratedPark:
    """A generated park document and what the park format cannot hold yet: the thermal rating
    [MVA] and the library cable of every line of a library park (empty for the paper cable)."""

    doc: dict[str, Any]
    branch_rating_mva: dict[str, float] = field(default_factory=dict)
    branch_cable: dict[str, str] = field(default_factory=dict)


def _transformer_rating(sec: _Sections, s_mva: float) -> dict[str, float]:
    """A library park's transformer rated at its size [MVA] (the park format's rating_mva:
    the current at each end within s_mva / (sqrt(3) V_n)); the paper-cable park rates none."""
    return {"rating_mva": round(s_mva, 6)} if sec.library else {}


@dataclass(frozen=True)
class _Sections:
    """How the feeder sections are made: the paper's per-km impedance, or library cables."""

    kv: float
    turbine_mw: float
    material: str
    cable: Any  # a CableType, or None: sized per section ("auto"), or the paper's cable
    library: bool

    def impedance(self, n_down: int, km: float) -> tuple[dict[str, float], Any]:
        """r_pu, x_pu (and b_pu) of a section of ``km`` carrying ``n_down`` turbines."""
        if not self.library:
            return {"r_pu": R_PU_PER_KM * km, "x_pu": X_PU_PER_KM * km}, None
        from windcli.network import cables

        c = self.cable
        if c is None:  # sized: the current at rated power, unity power factor, nominal voltage
            i_a = n_down * self.turbine_mw * 1e3 / (math.sqrt(3.0) * self.kv)
            c = cables.smallest_cable_for(i_a, self.kv, self.material)
        r_pu, x_pu, b_pu = cables.per_unit(c, km, self.kv, 100.0)
        return {"r_pu": r_pu, "x_pu": x_pu, "b_pu": b_pu}, c


def _sections(
    array_kv: float | None, cable: str | None, turbine_mw: float | None, material: str
) -> _Sections:
    from windcli.core.errors import InputError, ParameterError
    from windcli.core.validate import checked_number

    if array_kv is None and cable is None:
        if turbine_mw is not None:
            raise ParameterError("{turbine_mw} sizes library cables: give {array_kv} or {cable}")
        return _Sections(15.0, PAPER_TURBINE_MW, material, None, False)
    from windcli.network import cables

    if material not in cables.MATERIALS:
        raise InputError("material", "value", material, f"one of {list(cables.MATERIALS)}")
    if array_kv is None and cable == "auto":
        raise ParameterError("{cable} = 'auto' sizes the cables at {array_kv}: give it")
    mw = PAPER_TURBINE_MW
    if turbine_mw is not None:
        mw = checked_number("turbine_mw", "value", turbine_mw, positive=True)
        if mw > 1e3:
            raise InputError("turbine_mw", "value", mw, "at most 1000 MW")
    chosen = None if cable in (None, "auto") else cables.cable(str(cable))
    if chosen is not None:
        material = chosen.material
        if array_kv is not None and not math.isclose(array_kv, chosen.voltage_kv):
            raise InputError(
                "array_kv",
                "value",
                array_kv,
                f"{chosen.voltage_kv:g} kV, the voltage of cable {chosen.name}",
            )
    kv = chosen.voltage_kv if chosen is not None else float(array_kv)  # type: ignore[arg-type]
    if not cables.cables(kv, material):
        volts = sorted({c.voltage_kv for c in cables.library()})
        raise InputError("array_kv", "value", kv, f"one of {volts} kV (docs/cables.md)")
    return _Sections(kv, mw, material, chosen, True)


def generate_park_doc(
    n_feeders: int,
    turbines_per_feeder: int,
    *,
    first_km: float = 1.2,
    spacing_km: float = 0.31,
    q_limit_mvar: float = 0.28,
    deload_pct: float = 20.0,
    meshed: bool = False,
    name: str | None = None,
    array_kv: float | None = None,
    cable: str | None = None,
    turbine_mw: float | None = None,
    material: str = "copper",
) -> dict[str, Any]:
    """A park document (the TOML schema as a dict) with ``n_feeders`` radial feeders.

    ``meshed=True`` ties the ends of neighbouring feeders with a cable (a meshed network, for
    power-flow tests). ``array_kv``, ``cable`` (a library name or ``"auto"``), ``turbine_mw``
    and ``material``: library cables (:func:`generate_park`, which also returns the ratings).
    """
    return generate_park(
        n_feeders,
        turbines_per_feeder,
        first_km=first_km,
        spacing_km=spacing_km,
        q_limit_mvar=q_limit_mvar,
        deload_pct=deload_pct,
        meshed=meshed,
        name=name,
        array_kv=array_kv,
        cable=cable,
        turbine_mw=turbine_mw,
        material=material,
    ).doc


def generate_park(
    n_feeders: int,
    turbines_per_feeder: int,
    *,
    first_km: float = 1.2,
    spacing_km: float = 0.31,
    q_limit_mvar: float = 0.28,
    deload_pct: float = 20.0,
    meshed: bool = False,
    name: str | None = None,
    array_kv: float | None = None,
    cable: str | None = None,
    turbine_mw: float | None = None,
    material: str = "copper",
) -> GeneratedPark:
    """:func:`generate_park_doc`'s park with the rating [MVA] and library cable of each line.

    Library parks: section k of a feeder (k = 1 at the substation) carries the
    ``turbines_per_feeder - k + 1`` turbines beyond it; with ``cable="auto"`` (or ``None``) it
    is the smallest ``material`` cable at ``array_kv`` whose ampacity holds their current at
    rated power (``turbine_mw`` each, unity power factor, nominal voltage). The stator and farm
    transformers are the paper's scaled by ``turbine_mw / 0.66`` (5 % on 0.75 MVA per 0.66 MW).
    """
    from windcli.core.errors import InputError

    if n_feeders < 1 or turbines_per_feeder < 1:
        raise InputError(
            "n_feeders, turbines_per_feeder",
            "value",
            (n_feeders, turbines_per_feeder),
            "at least one feeder and one turbine per feeder",
        )
    n = n_feeders * turbines_per_feeder
    if n > MAX_GENERATED_TURBINES:
        raise InputError(
            "n_feeders x turbines_per_feeder",
            "turbines",
            n,
            f"at most {MAX_GENERATED_TURBINES} turbines in all",
        )
    sec = _sections(array_kv, cable, turbine_mw, material)
    scale = sec.turbine_mw / PAPER_TURBINE_MW if sec.library else 1.0
    mv_kv = sec.kv
    grid_kv = LIBRARY_GRID_KV if sec.library else 63.0
    buses: list[dict[str, Any]] = [{"name": "GRID", "kv": grid_kv}, {"name": "MV", "kv": mv_kv}]
    branches: list[dict[str, Any]] = [
        {
            "name": "farm-transformer",
            "from": "GRID",
            "to": "MV",
            "x_pu": 0.05 * 100.0 / (0.75 * n * scale),  # scale 1.0: exactly the paper's
            "kind": "transformer",
            **_transformer_rating(sec, 0.75 * n * scale),
        }
    ]
    ratings: dict[str, float] = {}
    used: dict[str, str] = {}

    def line(bname: str, frm: str, to: str, n_down: int, km: float) -> dict[str, Any]:
        z, c = sec.impedance(n_down, km)
        rated: dict[str, float] = {}
        if c is not None:
            from windcli.network.cables import rating_mva

            ratings[bname], used[bname] = rating_mva(c, sec.kv), c.name
            rated = {"rating_mva": round(ratings[bname], 6)}  # the park format's rating field
        return {
            "name": bname,
            "from": frm,
            "to": to,
            **z,
            "kind": "line",
            "length_km": km,
            **rated,
        }

    turbines: list[dict[str, Any]] = []
    for f in range(1, n_feeders + 1):
        prev = "MV"
        for k in range(1, turbines_per_feeder + 1):
            node, tb = f"F{f}C{k}", f"F{f}T{k}"
            buses += [{"name": node, "kv": mv_kv}, {"name": tb, "kv": 0.69}]
            km = first_km if k == 1 else spacing_km
            branches.append(line(f"F{f}Z{k}", prev, node, turbines_per_feeder - k + 1, km))
            branches.append(
                {
                    "name": f"F{f}Xt{k}",
                    "from": node,
                    "to": tb,
                    "x_pu": XT_PU / scale,
                    "kind": "transformer",
                    # Xt = 6.667 pu is 5 % on 0.75 MVA (the paper's, scaled like the turbine)
                    **_transformer_rating(sec, 0.75 * scale),
                }
            )
            turbines.append(
                {
                    "name": f"WT-F{f}-{k}",
                    "bus": tb,
                    "q_min_mvar": -q_limit_mvar,
                    "q_max_mvar": q_limit_mvar,
                    "deload_pct": deload_pct,
                }
            )
            prev = node
    if meshed and n_feeders > 1:
        for f in range(1, n_feeders):
            a, b = f"F{f}C{turbines_per_feeder}", f"F{f + 1}C{turbines_per_feeder}"
            branches.append(line(f"tie-{f}-{f + 1}", a, b, 1, 2 * spacing_km))
    notes = "generated by windcli.network.generate"
    if sec.library:
        notes += (
            f"; {sec.kv:g} kV three-core XLPE cables of the cable library (docs/cables.md), "
            f"sections sized for {sec.turbine_mw:g} MW turbines"
        )
    doc = {
        "park": {"name": name or f"generated-{n_feeders}x{turbines_per_feeder}", "notes": notes},
        "base": {"s_mva": 100.0},
        "grid": {"bus": "GRID", "v_pu": 1.0, "theta_rad": 0.0},
        "limits": {"v_min_pu": 0.9, "v_max_pu": 1.1},
        "bus": buses,
        "branch": branches,
        "turbine": turbines,
    }
    return GeneratedPark(doc, ratings, used)


def dumps_park(doc: dict[str, Any]) -> str:
    """TOML text of a park document."""
    import tomli_w

    return tomli_w.dumps(doc)

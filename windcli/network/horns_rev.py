"""Horns Rev 1 as a park file (data/horns_rev1.toml): 80 Vestas V80 turbines with a collection grid
of our design (the as-built grid is not public in the detail a power flow needs).

The turbine coordinates are PyWake's (``py_wake.examples.data.hornsrev1.wt_x``, ``wt_y``, UTM
zone 32 [m]), shifted so that the south-west corner of the array is the origin. The array is 10
columns of 8 turbines; PyWake numbers them column by column from the west, north to south, and so
do we (WT01..WT80).

Collection grid (documented in docs/wake.md; every figure is an input of ours, not the maker's or
the operator's):

- one 36 kV radial feeder per column (10 feeders of 8 x 2 MW = 16 MW), from the offshore
  platform's 36 kV busbar to the northernmost turbine of the column, then turbine to turbine
  southward; cable lengths are the straight distances between the positions;
- cables: 3-core XLPE, copper; 240 mm^2 where a section carries 5 or more turbines, 95 mm^2
  elsewhere (R at 20 C per IEC 60228; L and C typical of 30 kV submarine cables);
- turbine transformers 0.69/36 kV, 2.2 MVA, 6 % (x), 1 % (r);
- the platform 150/36 kV transformer, 150 MVA, 10 % (x), 0.5 % (r); the platform 560 m north of
  the middle of the array's north edge; its 150 kV busbar is the grid bus (the export cable to
  shore is not modelled);
- turbine Q limits at power factor 0.95 of 2 MW (+-0.657 MVAr), 20 % deload, model vestas-v80.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

S_BASE_MVA = 100.0
KV_COLLECTION = 36.0
KV_GRID = 150.0
F_HZ = 50.0
#: (R [ohm/km], L [mH/km], C [uF/km]) of the two cable sizes
CABLES = {
    "240mm2": (0.0754, 0.38, 0.26),
    "95mm2": (0.193, 0.44, 0.18),
}
#: sections carrying at least this many turbines use the larger cable
LARGE_CABLE_FROM = 5
TURBINE_TRAFO = {"s_mva": 2.2, "x_pct": 6.0, "r_pct": 1.0}
PLATFORM_TRAFO = {"s_mva": 150.0, "x_pct": 10.0, "r_pct": 0.5}
PLATFORM_OFFSET_M = 560.0  # north of the middle of the array's north edge
Q_LIMIT_MVAR = 2.0 * math.tan(math.acos(0.95))  # pf 0.95 at 2 MW
COLUMNS, PER_COLUMN = 10, 8


def _z_base(kv: float) -> float:
    return kv**2 / S_BASE_MVA


def _cable_pu(kind: str, km: float) -> dict[str, float]:
    r, l_mh, c_uf = CABLES[kind]
    zb = _z_base(KV_COLLECTION)
    x = 2 * math.pi * F_HZ * l_mh * 1e-3
    b = 2 * math.pi * F_HZ * c_uf * 1e-6
    return {"r_pu": r * km / zb, "x_pu": x * km / zb, "b_pu": b * km * zb}


def horns_rev1_doc(x_m: Any, y_m: Any) -> dict[str, Any]:
    """The park document of Horns Rev 1 from PyWake's 80 turbine coordinates [m]."""
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    if x.shape != (COLUMNS * PER_COLUMN,) or y.shape != x.shape:
        raise ValueError("Horns Rev 1 has 80 turbines")
    x0, y0 = float(x.min()), float(y.min())
    x, y = x - x0, y - y0
    px = float((x.min() + x.max()) / 2)
    py = float(y.max() + PLATFORM_OFFSET_M)
    buses: list[dict[str, Any]] = [{"name": "PCC", "kv": KV_GRID}, {"name": "MV", "kv": 36.0}]
    tp = PLATFORM_TRAFO
    branches: list[dict[str, Any]] = [
        {
            "name": "platform-transformer",
            "from": "PCC",
            "to": "MV",
            "r_pu": tp["r_pct"] / 100 * S_BASE_MVA / tp["s_mva"],
            "x_pu": tp["x_pct"] / 100 * S_BASE_MVA / tp["s_mva"],
            "kind": "transformer",
        }
    ]
    turbines: list[dict[str, Any]] = []
    tt = TURBINE_TRAFO
    for col in range(COLUMNS):
        prev, prev_xy = "MV", (px, py)
        for k in range(PER_COLUMN):
            i = col * PER_COLUMN + k  # PyWake's order: column by column, north to south
            node, tb, wt = f"F{col + 1:02d}C{k + 1}", f"F{col + 1:02d}T{k + 1}", f"WT{i + 1:02d}"
            buses += [{"name": node, "kv": KV_COLLECTION}, {"name": tb, "kv": 0.69}]
            km = math.hypot(x[i] - prev_xy[0], y[i] - prev_xy[1]) / 1e3
            downstream = PER_COLUMN - k
            cable = "240mm2" if downstream >= LARGE_CABLE_FROM else "95mm2"
            branches.append(
                {
                    "name": f"F{col + 1:02d}Z{k + 1}",
                    "from": prev,
                    "to": node,
                    **{key: round(v, 12) for key, v in _cable_pu(cable, km).items()},
                    "kind": "line",
                    "length_km": round(km, 6),
                }
            )
            branches.append(
                {
                    "name": f"F{col + 1:02d}Xt{k + 1}",
                    "from": node,
                    "to": tb,
                    "r_pu": round(tt["r_pct"] / 100 * S_BASE_MVA / tt["s_mva"], 12),
                    "x_pu": round(tt["x_pct"] / 100 * S_BASE_MVA / tt["s_mva"], 12),
                    "kind": "transformer",
                }
            )
            turbines.append(
                {
                    "name": wt,
                    "bus": tb,
                    "x_m": round(float(x[i]), 3),
                    "y_m": round(float(y[i]), 3),
                    "q_min_mvar": -round(Q_LIMIT_MVAR, 6),
                    "q_max_mvar": round(Q_LIMIT_MVAR, 6),
                    "deload_pct": 20.0,
                    "model": "vestas-v80",
                }
            )
            prev, prev_xy = node, (x[i], y[i])
    return {
        "park": {
            "name": "horns-rev-1",
            "notes": (
                "Horns Rev 1: 80 Vestas V80 (PyWake's coordinates, origin at "
                f"E {x0:.0f} m, N {y0:.0f} m UTM 32); collection grid of windcli's design "
                "(docs/wake.md)"
            ),
        },
        "base": {"s_mva": S_BASE_MVA},
        "grid": {"bus": "PCC", "v_pu": 1.0, "theta_rad": 0.0},
        "limits": {"v_min_pu": 0.9, "v_max_pu": 1.1},
        "bus": buses,
        "branch": branches,
        "turbine": turbines,
    }


HEADER = """\
# Horns Rev 1 (Danish North Sea, 2002): 80 Vestas V80-2.0 MW turbines, 160 MW.
# GENERATED by windcli.network.horns_rev.horns_rev1_doc from PyWake's turbine coordinates
# (py_wake.examples.data.hornsrev1); tests/resource/test_wake.py checks that this file is what the
# generator writes. Do not edit by hand.
#
# Positions x_m (east), y_m (north) [m] from the south-west corner of the array. The collection
# grid is OUR DESIGN, documented in docs/wake.md and windcli/network/horns_rev.py: 10 radial 36 kV
# feeders (one per column of 8 turbines, from the platform north of the array southward), XLPE
# cables 240 mm^2 (sections carrying >= 5 turbines) and 95 mm^2, 0.69/36 kV 2.2 MVA 6 % turbine
# transformers, a 150/36 kV 150 MVA 10 % platform transformer whose 150 kV side is the grid bus.
# Impedances in pu on 100 MVA; Q limits at power factor 0.95 of 2 MW.

"""


def horns_rev1_toml() -> str:
    """The text of data/horns_rev1.toml (needs PyWake for the coordinates)."""
    from py_wake.examples.data import hornsrev1

    from windcli.network.generate import dumps_park

    return HEADER + dumps_park(horns_rev1_doc(hornsrev1.wt_x, hornsrev1.wt_y))


if __name__ == "__main__":  # python -m windcli.network.horns_rev > data/horns_rev1.toml
    print(horns_rev1_toml(), end="")

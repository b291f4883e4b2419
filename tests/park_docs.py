"""A loaded park back to its park document (docs/park-format.md): the inverse of
``windcli.network.park.park_from_dict``, with which the tests check that a park survives a round
trip (an exported and re-imported park, a Thevenin grid). Only the tests use it, so it lives here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from windcli.network.park import Park


def park_to_doc(park: Park) -> dict[str, Any]:
    """The park document (docs/park-format.md) of a loaded park: MW, MVAr, pu on s_mva."""
    buses = [
        {"name": n, "kv": float(kv)} for n, kv in zip(park.bus_names, park.bus_kv, strict=True)
    ]
    branches: list[dict[str, Any]] = []
    for k, name in enumerate(park.branch_names):
        b: dict[str, Any] = {
            "name": name,
            "from": park.bus_names[park.branch_from[k]],
            "to": park.bus_names[park.branch_to[k]],
            "r_pu": float(park.branch_r_pu[k]),
            "x_pu": float(park.branch_x_pu[k]),
            "kind": "line" if park.branch_is_line[k] else "transformer",
        }
        if park.branch_b_pu[k] != 0.0:
            b["b_pu"] = float(park.branch_b_pu[k])
        if park.branch_tap[k] != 1.0:
            b["tap"] = float(park.branch_tap[k])
        if park.branch_shift_rad[k] != 0.0:
            b["shift_deg"] = math.degrees(float(park.branch_shift_rad[k]))
        if not np.isnan(park.branch_length_km[k]):
            b["length_km"] = float(park.branch_length_km[k])
        branches.append(b)
    turbines: list[dict[str, Any]] = []
    for i, name in enumerate(park.turbine_names):
        t: dict[str, Any] = {
            "name": name,
            "bus": park.bus_names[park.turbine_bus[i]],
            "q_min_mvar": float(park.turbine_q_min_pu[i] * park.s_mva),
            "q_max_mvar": float(park.turbine_q_max_pu[i] * park.s_mva),
            "deload_pct": float(park.turbine_deload_pct[i]),
            "model": park.turbine_model[i],
        }
        if park.turbine_shunt_steps is not None and park.turbine_shunt_steps[i] > 0:
            assert park.turbine_shunt_step_mvar is not None
            assert park.turbine_shunt_sign is not None
            t["shunt_step_mvar"] = float(park.turbine_shunt_step_mvar[i])
            t["shunt_steps"] = int(park.turbine_shunt_steps[i])
            t["shunt_kind"] = "capacitive" if park.turbine_shunt_sign[i] > 0 else "inductive"
        if park.turbine_x_m is not None and park.turbine_y_m is not None:
            t["x_m"] = float(park.turbine_x_m[i])
            t["y_m"] = float(park.turbine_y_m[i])
        turbines.append(t)
    park_table = {"name": park.name}
    if park.notes:
        park_table["notes"] = park.notes
    grid_table: dict[str, Any] = {
        "bus": park.bus_names[park.grid_bus],
        "v_pu": park.grid_v_pu,
        "theta_rad": park.grid_theta_rad,
    }
    if park.has_thevenin:  # docs/control-modes.md
        grid_table.update(s_sc_mva=park.grid_s_sc_mva, x_over_r=park.grid_x_over_r)
    return {
        "park": park_table,
        "base": {"s_mva": park.s_mva},
        "grid": grid_table,
        "limits": {
            "v_min_pu": park.v_min_pu,
            "v_max_pu": park.v_max_pu,
            "theta_min_rad": park.theta_min_rad,
            "theta_max_rad": park.theta_max_rad,
        },
        "bus": buses,
        "branch": branches,
        "turbine": turbines,
    }

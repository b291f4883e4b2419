"""Terminal output of ``windcli park show``: the park's buses, branches and turbines as tables and
the radial tree as a text drawing. Output goes through :data:`windcli.cli.render.out`.

Units: MW, MVAr, kV; impedances in pu on the park's base ``s_mva`` and in ohm at the from bus's
nominal voltage (Z_base = kV^2 / s_mva). The consoles print strings without markup
(render.py); the tree's labels are markup with every name escaped, made into Text.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from rich.markup import escape
from rich.table import Table
from rich.text import Text
from rich.tree import Tree as RichTree

from windcli.cli.render import titled_table
from windcli.network.park import Park
from windcli.network.topology import Tree, spanning_tree

if TYPE_CHECKING:
    from windcli.resource.wake import WakeAvailability
    from windcli.studies.wake_direction import DirectionSweep


def _z(r: float, x: float, digits: int = 4) -> str:
    sign = "+" if x >= 0 else "-"
    return f"{r:.{digits}f}{sign}j{abs(x):.{digits}f}"


def park_header(park: Park) -> str:
    n_lines = int(park.branch_is_line.sum())
    tree = spanning_tree(park)
    shape = "radial" if tree.is_radial else f"meshed ({len(tree.ties)} loop(s))"
    return (
        f"Park '{park.name}' ({park.source}): {park.n_bus} buses, "
        f"{park.n_branch} branches ({n_lines} lines), {park.n_turbine} turbines, {shape}; "
        f"base {park.s_mva:g} MVA; grid bus {park.bus_names[park.grid_bus]} at "
        f"{park.grid_v_pu:.4f} pu, {math.degrees(park.grid_theta_rad):.3f} deg; "
        f"limits V {park.v_min_pu:g}..{park.v_max_pu:g} pu (eq. (8))"
        + (f"\n{park.notes}" if park.notes else "")
    )


def _turbines_at_bus(park: Park) -> dict[int, list[str]]:
    """The names of the turbines at each bus that has one."""
    at_bus: dict[int, list[str]] = {}
    for name, b in zip(park.turbine_names, park.turbine_bus, strict=True):
        at_bus.setdefault(int(b), []).append(name)
    return at_bus


def bus_table(park: Park) -> Table:
    t = titled_table(
        "Buses", ("Bus", "kV", "Z base (ohm)", "Role", "Turbines"), left=("Bus", "Role", "Turbines")
    )
    at_bus = _turbines_at_bus(park)
    for b, name in enumerate(park.bus_names):
        kv = float(park.bus_kv[b])
        role = "grid (slack, PCC)" if b == park.grid_bus else ("turbine" if b in at_bus else "")
        t.add_row(
            name,
            f"{kv:g}",
            f"{kv**2 / park.s_mva:.4g}",
            role,
            ", ".join(at_bus.get(b, [])),
        )
    return t


def branch_table(park: Park) -> Table:
    t = titled_table(
        f"Branches (impedances in pu on {park.s_mva:g} MVA; ohm at the from bus's kV)",
        (
            "Branch",
            "From",
            "To",
            "Kind",
            "R+jX (pu)",
            "B (pu)",
            "Tap",
            "Shift (deg)",
            "Length (km)",
            "R+jX (ohm)",
        ),
        left=("Branch", "From", "To", "Kind"),
    )
    for k, name in enumerate(park.branch_names):
        f, to = int(park.branch_from[k]), int(park.branch_to[k])
        r, x = float(park.branch_r_pu[k]), float(park.branch_x_pu[k])
        zb = float(park.bus_kv[f]) ** 2 / park.s_mva
        length = float(park.branch_length_km[k])
        t.add_row(
            name,
            park.bus_names[f],
            park.bus_names[to],
            "line" if park.branch_is_line[k] else "transformer",
            _z(r, x),
            f"{park.branch_b_pu[k]:.4g}",
            f"{park.branch_tap[k]:g}",
            f"{math.degrees(park.branch_shift_rad[k]):g}",
            "" if np.isnan(length) else f"{length:.3f}",
            _z(r * zb, x * zb, 3),
        )
    return t


def line_parameter_table(park: Park) -> Table:
    """The lines as the paper's Table I prints them: impedance [pu], distance [km] and the
    reactance Xt of the turbine (stator) transformer that leaves the line's far end."""
    t = titled_table(
        f"Line parameters (as the paper's Table I; pu on {park.s_mva:g} MVA)",
        ("Line", "Line impedance (pu)", "Dist. (km)", "Xt (pu)", "Turbine transformer"),
        left=("Line", "Turbine transformer"),
    )
    turbine_buses = set(int(b) for b in park.turbine_bus)
    for k in np.flatnonzero(park.branch_is_line):
        to = int(park.branch_to[k])
        xt = [
            j
            for j in range(park.n_branch)
            if not park.branch_is_line[j]
            and int(park.branch_from[j]) == to
            and int(park.branch_to[j]) in turbine_buses
        ]
        length = float(park.branch_length_km[k])
        t.add_row(
            park.branch_names[k],
            _z(float(park.branch_r_pu[k]), float(park.branch_x_pu[k])),
            "" if np.isnan(length) else f"{length:.3f}",
            ", ".join(f"{park.branch_x_pu[j]:.3f}" for j in xt),
            ", ".join(park.branch_names[j] for j in xt),
        )
    return t


def turbine_table(park: Park) -> Table:
    cols = ["Turbine", "Bus", "kV", "Qmin..Qmax (MVAr)", "Deload (%)", "Model"]
    positions = park.turbine_x_m is not None and park.turbine_y_m is not None
    if positions:
        cols.append("x, y (m)")
    if park.has_shunts:
        cols.append("Shunt bank")
    t = titled_table("Turbines", cols, left=("Turbine", "Bus", "Model", "Shunt bank"))
    for i, name in enumerate(park.turbine_names):
        b = int(park.turbine_bus[i])
        row = [
            name,
            park.bus_names[b],
            f"{park.bus_kv[b]:g}",
            f"{park.turbine_q_min_pu[i] * park.s_mva:.3f}.."
            f"{park.turbine_q_max_pu[i] * park.s_mva:.3f}",
            f"{park.turbine_deload_pct[i]:g}",
            park.turbine_model[i],
        ]
        if positions:
            assert park.turbine_x_m is not None and park.turbine_y_m is not None
            row.append(f"{park.turbine_x_m[i]:.1f}, {park.turbine_y_m[i]:.1f}")
        if park.has_shunts:
            assert park.turbine_shunt_steps is not None
            assert park.turbine_shunt_step_mvar is not None
            assert park.turbine_shunt_sign is not None
            steps = int(park.turbine_shunt_steps[i])
            kind = "capacitive" if park.turbine_shunt_sign[i] > 0 else "inductive"
            row.append(
                f"{steps} x {park.turbine_shunt_step_mvar[i]:g} MVAr {kind}" if steps else ""
            )
        t.add_row(*row)
    return t


def _bus_label(park: Park, b: int, at_bus: dict[int, list[str]]) -> str:
    """Rich markup (names escaped); tree_drawing turns it into Text (the consoles print strings
    without markup, render.py)."""
    label = f"[bold]{escape(park.bus_names[b])}[/bold] ({park.bus_kv[b]:g} kV)"
    if b == park.grid_bus:
        label += f" grid / PCC, V = {park.grid_v_pu:.4f} pu"
    if b in at_bus:
        label += " <- " + escape(", ".join(at_bus[b]))
    return label


def _branch_label(park: Park, k: int) -> str:
    length = float(park.branch_length_km[k])
    kind = "line" if park.branch_is_line[k] else "transformer"
    extra = "" if np.isnan(length) else f", {length:g} km"
    z = _z(float(park.branch_r_pu[k]), float(park.branch_x_pu[k]))
    return f"[dim]{escape(park.branch_names[k])} ({kind}, {z} pu{extra})[/dim]"


def tree_drawing(park: Park, tree: Tree | None = None) -> RichTree:
    """The network as a text tree from the grid bus: each child is 'branch -> bus <- turbine'."""
    tree = spanning_tree(park) if tree is None else tree
    at_bus = _turbines_at_bus(park)
    size = tree.subtree_sizes()  # the smaller subtrees drawn first
    root = RichTree(Text.from_markup(_bus_label(park, tree.root, at_bus)), guide_style="dim")
    stack: list[tuple[int, RichTree]] = [(tree.root, root)]
    while stack:
        b, node = stack.pop()
        for k, child in sorted(tree.children[b], key=lambda kc: int(size[kc[1]])):
            sub = node.add(
                Text.from_markup(f"{_branch_label(park, k)} {_bus_label(park, child, at_bus)}")
            )
            stack.append((child, sub))
    for k in tree.ties:
        root.add(
            Text.from_markup(
                f"[italic]tie (closes a loop):[/italic] {_branch_label(park, k)} "
                f"{escape(park.bus_names[park.branch_from[k]])} - "
                f"{escape(park.bus_names[park.branch_to[k]])}"
            )
        )
    return root


def wake_table(w: WakeAvailability) -> Table:
    """Each turbine's wind and available power with and without the wakes of the others."""
    t = titled_table(
        f"Wake-aware availability: free stream {w.wind_speed_ms:g} m/s from "
        f"{w.wind_direction_deg:g} deg; {w.settings.describe()} (PyWake)",
        ("Turbine", "U eff (m/s)", "Ct", "Po (MW)", "Po free (MW)", "Loss (%)"),
        left=("Turbine",),
    )
    for i, name in enumerate(w.turbine_names):
        free = float(w.p_free_mw[i])
        loss = 0.0 if free == 0 else 100.0 * (1 - float(w.p_available_mw[i]) / free)
        t.add_row(
            name,
            f"{w.effective_wind_ms[i]:.3f}",
            f"{w.ct[i]:.3f}",
            f"{w.p_available_mw[i]:.4f}",
            f"{free:.4f}",
            f"{loss:.1f}",
        )
    t.add_section()
    t.add_row(
        "Park",
        "",
        "",
        f"{w.p_available_mw.sum():.4f}",
        f"{w.p_free_mw.sum():.4f}",
        f"{w.wake_loss_pct:.1f}",
    )
    return t


def sweep_table(s: DirectionSweep) -> Table:
    """One row per wind direction: available and delivered power, losses, who carries most."""
    t = titled_table(
        f"Optimal split against wind direction: park '{s.park_name}', "
        f"{s.wind_speed_ms:g} m/s, {s.wake_model} wakes, request {s.request.p_mw:g} MW / "
        f"{s.request.q_mvar:g} MVAr, weights {s.weights.as_tuple()}",
        (
            "Direction (deg)",
            "Sum Po (MW)",
            "Wake loss (%)",
            "PCC P (MW)",
            "PCC Q (MVAr)",
            "Losses (kW)",
            "Largest P",
            "Smallest P",
            "Status",
        ),
        left=("Largest P", "Smallest P", "Status"),
    )
    free = float(s.p_free_mw.sum())
    for j, d in enumerate(s.directions_deg):
        avail = float(s.p_available_mw[j].sum())
        row_p = s.p_mw[j]
        ok = bool(np.all(np.isfinite(row_p)))
        hi = int(np.argmax(row_p)) if ok else -1
        lo = int(np.argmin(row_p)) if ok else -1
        t.add_row(
            f"{d:g}",
            f"{avail:.4f}",
            f"{0.0 if free == 0 else 100 * (1 - avail / free):.1f}",
            f"{s.pcc_p_mw[j]:.4f}",
            f"{s.pcc_q_mvar[j]:.4f}",
            f"{s.losses_kw[j]:.2f}",
            "" if hi < 0 else f"{s.turbine_names[hi]} {row_p[hi]:.4f}",
            "" if lo < 0 else f"{s.turbine_names[lo]} {row_p[lo]:.4f}",
            s.status[j],
        )
    return t

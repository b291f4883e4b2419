"""How the optimal split changes with wind direction: wake-aware Po (windcli.resource.wake) for each
direction of a sweep, then the paper's dispatch (1)-(9) of one request with that availability.

Used by ``windcli park wake-sweep``; docs/wake.md shows the results for the paper's park and for
Horns Rev 1.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from windcli.core.types import FloatArray
from windcli.dispatch.problem import Request, Weights
from windcli.network.park import Park
from windcli.resource.availability import Availability
from windcli.resource.wake import WakeSettings, wake_availability_sweep


@dataclass(frozen=True)
class DirectionSweep:
    """Per direction (rows) and turbine (columns): available power and the optimal dispatch."""

    park_name: str
    wind_speed_ms: float
    wake_model: str
    request: Request
    weights: Weights
    directions_deg: FloatArray
    turbine_names: tuple[str, ...]
    p_available_mw: FloatArray  # (n_dir, n_turbine)
    p_free_mw: FloatArray  # (n_turbine,), without wakes
    p_mw: FloatArray  # (n_dir, n_turbine), the optimal dispatch
    q_mvar: FloatArray
    pcc_p_mw: FloatArray  # (n_dir,)
    pcc_q_mvar: FloatArray
    losses_kw: FloatArray
    status: tuple[str, ...]

    @property
    def all_converged(self) -> bool:
        return all(s == "optimal" for s in self.status)


def direction_sweep(
    park: Park,
    wind_speed_ms: float,
    directions_deg: Sequence[float],
    request: Request,
    weights: Weights,
    *,
    wake: WakeSettings | None = None,
    wake_model: str | None = None,
    solver: str = "ipm",
) -> DirectionSweep:
    """Wake-aware Po and the optimal dispatch of ``request`` for each wind direction (``wake``,
    ``wake_model``: as :func:`windcli.resource.wake.wake_availability_sweep`)."""
    from windcli.dispatch.solve import solve_dispatch

    cases = wake_availability_sweep(
        park, wind_speed_ms, directions_deg, wake=wake, wake_model=wake_model
    )
    wake_model = cases[0].wake_model
    n_d, n_t = len(cases), park.n_turbine
    p_av = np.array([c.p_available_mw for c in cases])
    p, q = np.zeros((n_d, n_t)), np.zeros((n_d, n_t))
    pcc_p, pcc_q, losses = np.zeros(n_d), np.zeros(n_d), np.zeros(n_d)
    status: list[str] = []
    for j, case in enumerate(cases):  # one optimisation per direction (not a hot loop)
        avail = Availability.for_park(  # Pmin = k_del Po, eqs. (18)-(19); the park's Q limits
            park,
            case.p_available_mw,
            f"wake ({wake_model}, {case.wind_direction_deg:g} deg)",
        )
        r = solve_dispatch(park, request, weights, avail, solver=solver)
        status.append(r.status.value)
        if r.success:
            p[j], q[j] = r.p_mw, r.q_mvar
            pcc_p[j], pcc_q[j], losses[j] = r.pcc_p_mw, r.pcc_q_mvar, r.losses_kw
        else:  # shown as a gap, never as an optimum
            p[j] = q[j] = np.nan
            pcc_p[j] = pcc_q[j] = losses[j] = np.nan
    return DirectionSweep(
        park_name=park.name,
        wind_speed_ms=float(wind_speed_ms),
        wake_model=wake_model,
        request=request,
        weights=weights,
        directions_deg=np.asarray(directions_deg, dtype=float),  # as asked (360 stays 360)
        turbine_names=park.turbine_names,
        p_available_mw=p_av,
        p_free_mw=cases[0].p_free_mw,
        p_mw=p,
        q_mvar=q,
        pcc_p_mw=pcc_p,
        pcc_q_mvar=pcc_q,
        losses_kw=losses,
        status=tuple(status),
    )


def sweep_csv(s: DirectionSweep) -> str:
    """One row per direction and turbine."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "wind_direction_deg",
            "turbine",
            "p_available_mw",
            "p_mw",
            "q_mvar",
            "pcc_p_mw",
            "pcc_q_mvar",
            "losses_kw",
            "status",
        ]
    )
    for j, d in enumerate(s.directions_deg):
        for i, name in enumerate(s.turbine_names):
            w.writerow(
                [
                    f"{d:g}",
                    name,
                    f"{s.p_available_mw[j, i]:.6f}",
                    f"{s.p_mw[j, i]:.6f}",
                    f"{s.q_mvar[j, i]:.6f}",
                    f"{s.pcc_p_mw[j]:.6f}",
                    f"{s.pcc_q_mvar[j]:.6f}",
                    f"{s.losses_kw[j]:.4f}",
                    s.status[j],
                ]
            )
    return buf.getvalue()


def plot_sweep(s: DirectionSweep, path: Path, output: Any = None) -> None:
    """Available and dispatched P per turbine against wind direction, and the PCC and losses."""
    from windcli.core.plotting import pyplot

    plt = pyplot()

    from windcli.network.drawing import write_figure_png

    fig, (ax1, ax2, ax3) = plt.subplots(
        3, 1, figsize=(10, 10), sharex=True, constrained_layout=True
    )
    order = np.argsort(s.directions_deg, kind="stable")
    d = s.directions_deg[order]
    many = len(s.turbine_names) > 10
    cmap = plt.get_cmap("viridis")
    for i, name in enumerate(s.turbine_names):
        colour = cmap(i / max(len(s.turbine_names) - 1, 1))
        label = None if many else name
        ax1.plot(d, s.p_available_mw[order, i], color=colour, lw=1.0, label=label)
        ax2.plot(d, s.p_mw[order, i], color=colour, lw=1.0, label=label)
    if many:  # a park-wide view instead of 80 legends
        ax1.plot(d, s.p_available_mw[order].mean(axis=1), "k-", lw=2, label="mean over turbines")
        ax2.plot(d, s.p_mw[order].mean(axis=1), "k-", lw=2, label="mean over turbines")  # NaN: gap
    ax1.set_ylabel("available Po [MW]")
    ax2.set_ylabel("dispatched P [MW]")
    ax1.set_title(
        f"Park '{s.park_name}': {s.wind_speed_ms:g} m/s free stream, {s.wake_model} wakes; "
        f"request {s.request.p_mw:g} MW, {s.request.q_mvar:g} MVAr; weights "
        f"{s.weights.as_tuple()}",
        fontsize=9,
    )
    ax3.plot(d, s.p_available_mw[order].sum(axis=1), "g-", label="available (sum Po) [MW]")
    ax3.plot(d, s.pcc_p_mw[order], "b-", label="delivered P [MW]")
    ax3.axhline(s.request.p_mw, color="b", ls=":", lw=0.8, label="requested P [MW]")
    ax3b = ax3.twinx()
    ax3b.plot(d, s.losses_kw[order], "r--", label="losses [kW]")
    ax3b.set_ylabel("losses [kW]", color="r")
    ax3.set_ylabel("[MW]")
    ax3.set_xlabel("wind direction (from, clockwise from north) [deg]")
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right", ncol=2)
    try:
        write_figure_png(fig, path, output)
    finally:
        plt.close(fig)


def write_sweep(s: DirectionSweep, out_dir: Path, output: Any = None) -> list[Path]:
    """``wake_sweep.csv`` and ``wake_sweep.png`` (or ``output``'s format, a FigureOutput) in
    ``out_dir`` (each written whole)."""
    from windcli.core.io import write_text_atomic

    out_dir.mkdir(parents=True, exist_ok=True)
    fmt = "png" if output is None else output.fmt
    csv_path, png_path = out_dir / "wake_sweep.csv", out_dir / f"wake_sweep.{fmt}"
    write_text_atomic(csv_path, sweep_csv(s))
    plot_sweep(s, png_path, output)
    return [csv_path, png_path]

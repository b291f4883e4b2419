"""The figures of ``windcli simulate``: one per quantity (the paper's Figs. 7-14, the PCC) and an
overview sheet with all of them as panels.

This module needs numpy and matplotlib only (the result is read, never computed), so that a
figure worker process (:mod:`windcli.dynamics.figure_worker`) starts in a fraction of the time
the simulation's imports take.

Drawn cheaply (docs/dynamics.md, "Speed"): the single figures are one figure object whose lines
get each quantity's data in turn (axes, ticks and legend built once), laid out in fixed inches
instead of ``tight_layout`` (which draws every figure once more to measure its texts: it was half
of the figures' time), titles placed without the search above the tick labels.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from windcli.core.types import FloatArray

if TYPE_CHECKING:
    from windcli.dynamics.result import SimulationResult


#: figures: (file stem, result attribute, axis label with symbol and unit, title, the paper's
#: figure numbers for case a / case b)
FIGURES = (
    ("p", "p_mw", "P (MW)", "Active power injected by each turbine", "Figs. 7 / 11"),
    ("q", "q_mvar", "Q (MVAr)", "Reactive power injected by each turbine", "Figs. 8 / 12"),
    (
        "omega",
        "omega_pu",
        "ω_r (pu of synchronous speed)",
        "Rotor speed referred to the generator side",
        "Figs. 9 / 13",
    ),
    ("pitch", "pitch_deg", "β (deg)", "Pitch angle", "Figs. 10 / 14"),
    ("v", "v_pu", "V (pu)", "Turbine bus voltage", ""),
    ("i_dr", "i_dr_pu", "i_dr (pu of the machine base)", "Rotor current, d axis", ""),
    ("i_qr", "i_qr_pu", "i_qr (pu of the machine base)", "Rotor current, q axis", ""),
)

#: the figure formats of ``windcli simulate --format``
FIGURE_FORMATS = ("png", "svg", "pdf")

#: line styles and markers cycled over the turbines, so that turbines whose lines coincide
#: (case b: WT02/WT04 and WT08/WT10) stay distinguishable
LINE_STYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "v", "D", "x", "+", "*")


#: the stems of the figures, in the order they are drawn
STEMS = (*(f[0] for f in FIGURES), "pcc", "overview")


@dataclass(frozen=True)
class FigureStyle:
    """How the figures are written: format, resolution, and the context of the title (park,
    case, request) the caller knows and the result does not."""

    fmt: str = "png"
    dpi: int = 100
    context: str = ""


def _atomic_binary(path: Path, write: Any) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


@dataclass(frozen=True)
class EventMark:
    """An event the figures mark and name (a request or a re-dispatch). [s, MW, MVAr]"""

    t_s: float
    reason: str
    p_request_mw: float
    q_request_mvar: float


@dataclass(frozen=True)
class FigureData:
    """What the figures read of a :class:`~windcli.dynamics.result.SimulationResult`: the
    sampled series they plot (by the result's attribute names of :data:`FIGURES`), the PCC's,
    the names and the events (a small object of this module's own, so that a figure worker
    unpickles it without importing the simulation). [s, MW, MVAr, pu, deg]"""

    park_name: str
    model: str
    turbine_names: tuple[str, ...]
    t_s: FloatArray
    pcc_p_mw: FloatArray
    pcc_q_mvar: FloatArray
    series: dict[str, FloatArray]  #: (samples, turbines) per attribute of FIGURES
    requests: tuple[EventMark, ...]

    @property
    def n_turbine(self) -> int:
        return len(self.turbine_names)

    @classmethod
    def of(cls, r: SimulationResult | FigureData) -> FigureData:
        if isinstance(r, FigureData):
            return r
        return cls(
            park_name=r.park_name,
            model=r.model,
            turbine_names=tuple(r.turbine_names),
            t_s=r.t_s,
            pcc_p_mw=r.pcc_p_mw,
            pcc_q_mvar=r.pcc_q_mvar,
            series={attr: getattr(r, attr)[:, :20] for _, attr, *_ in FIGURES},
            requests=tuple(
                EventMark(a.t_s, a.reason, a.p_request_mw, a.q_request_mvar) for a in r.requests
            ),
        )


def _context(r: FigureData, style: FigureStyle) -> str:
    """The figures' second title line: park, case/weights, requests."""
    reqs = [a for a in r.requests if a.reason == "request"] or list(r.requests)
    req = "; ".join(
        f"{a.p_request_mw:.4g} MW, {a.q_request_mvar:.4g} MVAr at {a.t_s:g} s" for a in reqs[:3]
    )
    if len(reqs) > 3:
        req += f"; ... ({len(reqs)} requests)"
    parts = [f"park {r.park_name}", style.context, f"request {req}" if req else "no request"]
    return ", ".join(p for p in parts if p) + f" ({r.model} DFIG)"


#: the figures' layout, fixed in inches (matplotlib's tight_layout measures every text on every
#: figure by drawing it once more: it was half the figures' time, docs/dynamics.md "Speed")
SINGLE_SIZE_IN = (9.0, 4.8)
SINGLE_MARGINS_IN = {"left": 0.95, "bottom": 0.55, "top": 0.62}  #: title two lines above
SHEET_SIZE_IN = (11.7, 14.0)


def _panel_lines(ax: Any, r: FigureData, pcc: bool, events: bool = True) -> list[Any]:
    """The lines of one panel, the data still unset: one per turbine (the first 20, each its
    own line style and marker, so that coinciding turbines stay distinguishable), or the PCC's
    P and Q; the event times (requests, re-dispatches) as dotted vertical lines."""
    t = r.t_s
    every = max(1, t.size // 12)
    if pcc:
        lines = [
            ax.plot(t, r.pcc_p_mw, label="P (MW)", lw=1.3, color="C0")[0],
            ax.plot(t, r.pcc_q_mvar, label="Q (MVAr)", lw=1.3, ls="--", color="C1")[0],
        ]
    else:
        lines = [
            ax.plot(
                t,
                np.zeros_like(t),
                label=name,
                lw=1.2,
                ls=LINE_STYLES[i % len(LINE_STYLES)],
                marker=MARKERS[i % len(MARKERS)],
                markevery=(i * every // max(r.n_turbine, 1), every),
                ms=4.0,
                color=f"C{i % 10}",
            )[0]
            for i, name in enumerate(r.turbine_names[:20])
        ]
    if not events:
        return lines
    for k, a in enumerate(r.requests):
        ax.axvline(a.t_s, color="0.4", ls=":", lw=0.8, label="event" if k == 0 else None)
    ax.set_xlabel("t (s)")
    ax.grid(True, alpha=0.3)
    ax.ticklabel_format(axis="y", useOffset=False)
    return lines


def _show(ax: Any, lines: list[Any], data: Any, label: str) -> None:
    """Put ``data`` (samples x turbines; None: the PCC lines keep theirs) on ``lines``."""
    if data is not None:
        for i, line in enumerate(lines):
            line.set_ydata(data[:, i])
    ax.relim()
    ax.autoscale_view()
    ax.set_ylabel(label)


def write_figures(
    result: SimulationResult | FigureData,
    out_dir: Path,
    prefix: str = "simulate",
    style: FigureStyle | None = None,
    stems: Sequence[str] | None = None,
) -> list[Path]:
    """One figure per quantity (the paper's Figs. 7-14 and the PCC), one line per turbine with
    its own line style and marker, the event times (requests, re-dispatches) marked, each
    titled with the park, the case and the request; and one overview sheet with all of them as
    panels (``{prefix}-overview``). Format and resolution from ``style``; ``stems`` (of
    :data:`STEMS`; None: all) draws some of them (the figure workers share the set out)."""
    from windcli.core.plotting import pyplot

    plt = pyplot()
    r = FigureData.of(result)

    style = style or FigureStyle()
    if style.fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format {style.fmt!r}: one of {FIGURE_FORMATS}")
    context = _context(r, style)
    more = " (first 20 turbines)" if r.n_turbine > 20 else ""
    items: list[tuple[str, str, Any, str, str]] = [
        (stem, label, r.series[attr], title + more, fig)
        for stem, attr, label, title, fig in FIGURES
    ]
    items.append(
        ("pcc", "P (MW), Q (MVAr)", None, "Power delivered at the grid connection (PCC)", "")
    )
    paths = []

    def save(fig: Any, stem: str) -> None:
        path = out_dir / f"{prefix}-{stem}.{style.fmt}"
        _atomic_binary(path, lambda tmp: fig.savefig(tmp, format=style.fmt))
        paths.append(path)

    want = set(STEMS if stems is None else stems)
    if want - set(STEMS):
        raise ValueError(f"figures {sorted(want - set(STEMS))}: of {STEMS}")
    singles = [it for it in items[:-1] if it[0] in want]
    if singles or "pcc" in want:
        # the single figures: one figure, its turbine lines refilled per quantity, then the PCC's
        width_in, height_in = SINGLE_SIZE_IN
        names = [*r.turbine_names[:20], "event"]
        legend_in = 0.55 + 0.065 * max(len(n) for n in names)  # handle, gap, the longest name
        fig = plt.figure(figsize=SINGLE_SIZE_IN, dpi=style.dpi)
        m = SINGLE_MARGINS_IN
        fig.subplots_adjust(
            left=m["left"] / width_in,
            right=max(0.5, 1.0 - (legend_in + 0.2) / width_in),
            bottom=m["bottom"] / height_in,
            top=1.0 - m["top"] / height_in,
        )
        ax = fig.add_subplot()
        lines = _panel_lines(ax, r, pcc=False)
        legend_kw = {"fontsize": 7, "loc": "upper left", "bbox_to_anchor": (1.01, 1.0)}
        ax.legend(borderaxespad=0.0, **legend_kw)  # outside the axes: it hides no line
        title = ax.set_title("", fontsize=9, y=1.0, pad=6.0)  # y given: no search above ticks
        for stem, label, data, head, paper in singles:
            _show(ax, lines, data, label)
            title.set_text(head + (f" (the paper's {paper})" if paper else "") + f"\n{context}")
            save(fig, stem)
        if "pcc" in want:
            for line in lines:  # the same axes, the PCC's lines in place of the turbines'
                line.remove()
            stem, label, _, head, _ = items[-1]
            _show(ax, _panel_lines(ax, r, pcc=True, events=False), None, label)
            handles, labels = ax.get_legend_handles_labels()
            order = sorted(range(len(labels)), key=lambda k: labels[k] == "event")  # event last
            ax.legend(
                [handles[k] for k in order],
                [labels[k] for k in order],
                borderaxespad=0.0,
                **legend_kw,
            )
            title.set_text(f"{head}\n{context}")
            save(fig, stem)
        plt.close(fig)
    if "overview" not in want:
        return paths

    # the overview sheet: every quantity as a panel, the paper's figures first
    fig, axes = plt.subplots(4, 2, figsize=SHEET_SIZE_IN, dpi=style.dpi)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.035, top=0.925, hspace=0.32, wspace=0.22)
    for ax, (_, label, data, head, paper) in zip(axes.ravel(), items, strict=True):
        _show(ax, _panel_lines(ax, r, pcc=data is None), data, label)
        ax.set_title(head + (f" ({paper})" if paper else ""), fontsize=9, y=1.0, pad=6.0)
    # one legend for the turbine panels, one inside the PCC panel
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="upper center",
        ncol=min(len(labels), 11),
        fontsize=8,
        bbox_to_anchor=(0.5, 0.978),
    )
    axes.ravel()[-1].legend(fontsize=7, loc="center right")
    fig.suptitle(f"windcli simulate: {context}", fontsize=10, y=0.997)
    save(fig, "overview")
    plt.close(fig)
    return paths

"""``windcli capability``: the P-Q chart at the grid connection, and a grid code's verdict on it."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from windcli.cli.figure_options import figure_options, figure_output
from windcli.cli.options import (
    FINITE,
    FLOAT_LIST,
    MAX_CHART_POINTS,
    MAX_ITER,
    NAME_OR_FILE,
    Count,
    Finite,
    NeedsOption,
    availability_inputs,
    check_out_folder,
    json_option,
    out_option,
    park_option,
    ratings_option,
)
from windcli.cli.progress import wide_option


@click.command()
@park_option()
@availability_inputs
@click.option(
    "--v-grid",
    "v_grid_pu",
    type=FLOAT_LIST,
    default="0.95,1.0,1.05",
    show_default=True,
    help="Grid (PCC) voltages [pu]: one curve each.",
)
@click.option("--p", "p_mw", type=FLOAT_LIST, default=None, help="PCC active powers [MW].")
@click.option(
    "--points",
    "n_points",
    type=Count(2, MAX_CHART_POINTS),
    default=21,
    show_default=True,
    help="Without --p: points across the deliverable PCC P range (its ends included).",
)
@click.option(
    "--q-capability",
    type=click.Choice(["box", "machine"]),
    default="box",
    show_default=True,
    help="Turbine Q limits: the park file's box (7), or the DFIG machine capability "
    "(stator/rotor current, rotor voltage, converter; docs/capability.md).",
)
@click.option(
    "--grid-code",
    type=NAME_OR_FILE,
    default=None,
    help="Check the chart against a grid code: a name under data/grid_codes/ "
    "(vde-4120-v1..3, vde-4110, entsoe-rfg-ppm[:q_min=..,q_max=..,v_min=..,v_max=..,p_min=..,"
    "area=..]) or a file.",
)
@out_option(
    "Folder for capability.csv and capability.png (created if missing).",
    default=Path("results/capability"),
)
@json_option("Write the chart (and the grid-code check) as JSON.")
@click.option(
    "--figure/--no-figure",
    "draw",
    default=True,
    show_default=True,
    help="Draw the chart as capability.png (or --format's) beside the CSV. --no-figure writes "
    "the CSV (and --json) alone, without importing matplotlib (docs/capability.md: the drawing "
    "costs about as much as the paper park's chart).",
)
@figure_options(dpi=120)
@click.option(
    "--pf",
    type=FINITE,
    default=None,
    help="Fixed PCC power factor in (0, 1]: say at each point whether Q = +-tan(acos pf) P "
    "lies in the chart (and draw the line).",
)
@click.option(
    "--pf-sense",
    cls=NeedsOption,
    needs=("pf",),
    type=click.Choice(["lagging", "leading"]),
    default="lagging",
    show_default=True,
    help="lagging: the park delivers Q (overexcited); leading: it absorbs.",
)
@click.option(
    "--reserve-mw",
    type=Finite(min=0.0, max=1e5),
    default=0.0,
    show_default=True,
    help="Headroom kept below the available power across the turbines [MW] (frequency "
    "response reserve): the chart's P range shrinks by it.",
)
@ratings_option("at every point, as windcli dispatch does")
@click.option(
    "--max-iter",
    type=Count(1, MAX_ITER),
    default=150,
    show_default=True,
    help="Iteration limit of each optimal power flow.",
)
@click.option(
    "--tol",
    type=Finite(min=1e-14, max=1e-2),
    default=1e-10,
    show_default=True,
    help="Relative stopping tolerance of the interior point method.",
)
@wide_option()
def capability(
    park_path: Path | None,
    out_dir: Path,
    json_path: Path | None,
    wide: bool,
    draw: bool,
    figure_format: str,
    dpi: int,
    **options: Any,
) -> None:
    """What the park can offer at the grid connection: the least and the largest PCC Q for each
    PCC P, within every turbine's P range and Q capability and the park's voltage limits.

    Two AC optimal power flows per point (minimise and maximise the PCC Q with the PCC P fixed),
    solved by our interior point method, each from three starts (warm along the curve, a
    heuristic fill, cold; the best is kept: the q_min end is nonconvex). A point that cannot be
    delivered is reported with its reason and no numbers. Exit status 0 when every point was
    solved (delivered or shown infeasible), 1 when a solver failed at some point, 2 bad input.
    """
    from windcli import api
    from windcli.cli import render
    from windcli.cli.params import flags_in_errors
    from windcli.cli.progress import working
    from windcli.core.io import check_output_path, write_json_atomic, write_text_atomic
    from windcli.studies.runner import to_csv

    check_output_path(json_path, "--json")
    check_out_folder(out_dir)
    n_v = len(options["v_grid_pu"])
    n_p = options["n_points"] if options["p_mw"] is None else len(options["p_mw"])
    with (
        working(f"capability: {n_v} x {n_p} points, two optimal power flows each"),
        flags_in_errors("capability"),
    ):
        cap = api.capability(park_path, **options)
    chart, check = cap.chart, cap.check
    render.show(_table(chart, check), wide)
    if chart.ratings != "none":
        render.out.print(_ratings_line(chart), soft_wrap=True)
    if check is not None:
        render.out.print(_verdict(check))
    for rg in chart.ranges:
        if not rg.ok:
            render.err.print(
                f"no P range at V grid = {rg.v_grid_pu:g} pu: {rg.reason or 'nothing deliverable'}",
                soft_wrap=True,
            )
    if cap.q_over_p is not None:
        n_ok = sum(r["ok"] for r in cap.pf_rows)
        render.out.print(
            f"power factor {cap.pf:g} {cap.pf_sense} (Q = {cap.q_over_p:+.4f} P): inside the "
            f"chart at {n_ok} of {len(cap.pf_rows)} points"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / "capability.csv"
    write_text_atomic(csv_path, to_csv(cap.csv_rows()))
    written = [str(csv_path)]
    if draw:
        from windcli.capability.chart import plot_chart

        output = figure_output(figure_format, dpi)
        png_path = out_dir / output.name("capability")
        plot_chart(chart, str(png_path), cap.code, pf_slope_q_over_p=cap.q_over_p, output=output)
        written.append(str(png_path))
    if json_path is not None:
        write_json_atomic(json_path, cap.to_dict())
        written.append(str(json_path))
    render.err.print("wrote " + ", ".join(written))
    failed = [
        p
        for p in chart.points
        if p.reason
        and ("numerical" in p.reason or "iteration" in p.reason or "stalled" in p.reason)
    ]
    failed_ranges = [r for r in chart.ranges if not r.ok and _solver_failed(r.reason)]
    if failed_ranges and not failed:  # no point to solve: the range itself was not found
        r = failed_ranges[0]
        render.err.print(
            f"error: the solver failed to find the P range at {len(failed_ranges)} grid "
            f"voltage(s); first: V = {r.v_grid_pu:g} pu: {r.reason}",
            soft_wrap=True,
        )
        sys.exit(1)
    if failed:
        render.err.print(
            f"error: the solver failed at {len(failed)} point(s); first: V = "
            f"{failed[0].v_grid_pu:g} pu, P = {failed[0].p_mw:.4f} MW: {failed[0].reason}"
        )
        sys.exit(1)


def _solver_failed(reason: str | None) -> bool:
    """A range's reason that says the solver failed (its status: the iteration or time limit, a
    numerical failure, a stall), not that no point exists (locally_infeasible)."""
    words = ("iteration_limit", "time_limit", "numerical", "stalled")
    return bool(reason) and any(f": {w}" in str(reason) for w in words)


def _fmt(v: float | None, digits: int = 4) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _lim(lim: Any) -> str:
    if lim is None:
        return ""
    detail = f" {lim.detail}" if lim.detail and lim.detail not in ("box",) else ""
    return f"{lim.kind}@{lim.where}{detail}"


def _table(chart: Any, check: Any) -> Any:
    """The chart as a :class:`~windcli.cli.render.Grid`: a row per point, named by its V and P
    (repeated in each part when the table is split to fit)."""
    from windcli.cli.render import Grid

    cols = [
        "V grid (pu)",
        "P (MW)",
        "Q min (MVAr)",
        "Q max (MVAr)",
        "limit at Q min",
        "limit at Q max",
    ]
    if check is not None:
        cols += ["required Q (MVAr)", "margin (MVAr)", "grid code"]
    rated = chart.ratings != "none"
    if rated:
        cols.append("most loaded (%)")
    rows = []
    for i, p in enumerate(chart.points):
        row = [
            f"{p.v_grid_pu:g}",
            f"{p.p_mw:.4f}",
            _fmt(p.q_min_mvar),
            _fmt(p.q_max_mvar),
            _lim(p.limit_q_min) if p.delivered else (p.reason or ""),
            _lim(p.limit_q_max),
        ]
        if check is not None:
            pc = check.points[i]
            req = (
                "-"
                if pc.required_q_min_mvar is None
                else f"{pc.required_q_min_mvar:.4f}..{pc.required_q_max_mvar:.4f}"
            )
            row += [req, _fmt(pc.margin_mvar), "pass" if pc.passed else "FAIL"]
        if rated:
            row.append(_loading(p))
        rows.append(row)
    return Grid(
        f"P-Q chart at the grid connection of park '{chart.park_name}' (Q capability: "
        f"{chart.q_capability}; {chart.availability_source}; installed "
        f"{chart.installed_mw:.4g} MW)",
        cols,
        rows,
        key=2,
        left=("limit at Q min", "limit at Q max", "grid code", "most loaded (%)"),
    )


def _loading(p: Any) -> str:
    """The point's most loaded rated branch (the more loaded of its two ends): '% at name'."""
    ends = [
        (p.max_loading_pct_q_min, p.max_loading_branch_q_min),
        (p.max_loading_pct_q_max, p.max_loading_branch_q_max),
    ]
    ends = [e for e in ends if e[1]]
    if not ends:
        return "-"
    pct, name = max(ends)
    return f"{pct:.1f} {name}"


def _ratings_line(chart: Any) -> str:
    """What the chart did with the park's branch ratings, in one line."""
    import math

    from windcli.dispatch.variants.ratings import RATING_TOL

    loads = [p.max_loading_pct for p in chart.points if math.isfinite(p.max_loading_pct)]
    top = f"{max(loads):.1f} %" if loads else "no point delivered"
    if chart.ratings == "ignore":
        over = sum(v > 100.0 * (1.0 + RATING_TOL) for v in loads)
        return (
            f"branch ratings ignored (--ratings ignore): {over} of {len(chart.points)} points "
            f"over a rating, the most loaded {top}"
        )
    names = list(chart.rows_for)
    held = ", ".join(names[:6]) + (f", ... ({len(names)} branches)" if len(names) > 6 else "")
    return f"branch ratings held at every point (most loaded {top}; rows for: {held or 'none'})"


def _verdict(check: Any) -> str:
    code = check.code
    if check.passed:
        return (
            f"{code.name}: pass at every point (least margin {_fmt(check.worst_margin_mvar)} MVAr;"
            f" {code.source}, {code.edition})"
        )
    f = check.first_failure
    return (
        f"{code.name}: FAIL; first failing point V = {f.v_grid_pu:g} pu, "
        f"P = {f.p_mw:.4f} MW: {f.reason} (margin {_fmt(f.margin_mvar)} MVAr); least margin "
        f"{_fmt(check.worst_margin_mvar)} MVAr"
    )

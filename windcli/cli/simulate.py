"""``windcli simulate``: the park's time response to system operator requests (Figs. 7-14)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TypeVar

import click

from windcli.cli.options import FLOAT_LIST, finite_float, request_inputs

_T = TypeVar("_T")

#: what simulate writes in --out (an existing folder may hold only these: it is replaced whole)
OUT_FILES = (
    "simulate.csv",
    "simulate.parquet",
    "simulate-*.png",
    "simulate-*.svg",
    "simulate-*.pdf",
)


@click.command()
@request_inputs
@click.option(
    "--request-at",
    type=float,
    default=5.0,
    show_default=True,
    callback=finite_float,
    help="Time the request arrives [s] (the paper: 5 s).",
)
@click.option(
    "--requests-file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="CSV t_s,p_mw,q_mvar: several requests (replaces --p/q-request and --request-at).",
)
@click.option("--t-end", type=float, default=40.0, show_default=True, help="Run length [s].")
@click.option("--step", type=float, default=0.01, show_default=True, help="Integration step [s].")
@click.option(
    "--wind",
    type=FLOAT_LIST,
    default=None,
    help="Wind speed [m/s], one or one per turbine, constant. Default 12.",
)
@click.option(
    "--wind-file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="CSV t_s,<turbine names> (or t_s,wind_ms): piecewise-constant wind [m/s].",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results/simulate"),
    show_default=True,
    help="Folder for simulate.csv (and .parquet with pyarrow) and the PNG figures.",
)
@click.option("--no-figures", is_flag=True, help="Do not draw the figures.")
@click.option(
    "--figures",
    "figure_set",
    type=click.Choice(["all", "overview"]),
    default="all",
    show_default=True,
    help="Which figures: all (one per quantity and the overview sheet) or the overview sheet "
    "alone (half the drawing time).",
)
@click.option(
    "--format",
    "figure_format",
    type=click.Choice(["png", "svg", "pdf"]),
    default="png",
    show_default=True,
    help="Format of the figures (one per quantity and an overview sheet).",
)
@click.option(
    "--dpi",
    type=click.IntRange(20, 1200),
    default=100,
    show_default=True,
    help="Resolution of the figures [dots per inch] (png; svg and pdf are vector).",
)
@click.option(
    "--json",
    "json_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the summary as JSON.",
)
@click.option(
    "--dfig",
    "dfig_model",
    type=click.Choice(["reduced", "third-order", "fifth-order"]),
    default="third-order",
    show_default=True,
    help="Turbine model: third-order (rotor flux transients, cascaded PI rotor-side control "
    "with converter limits), reduced (current-controlled) or fifth-order (the third-order "
    "model with the stator flux transients, for comparison; docs/dynamics.md).",
)
@click.option(
    "--newton-max-iter",
    type=click.IntRange(min=1),
    default=20,
    show_default=True,
    help="Newton iterations per step at most (then the run stops, exit status 1).",
)
@click.option(
    "--redispatch/--no-redispatch",
    default=True,
    show_default=True,
    help="Re-run the dispatch of the request in force whenever the wind changes (--wind-file).",
)
@click.option(
    "--trip",
    "trips",
    multiple=True,
    metavar="NAME@SECONDS",
    help="Turbine NAME trips at that time (repeatable): its output stops and the request in "
    "force is dispatched again without it.",
)
@click.option(
    "--ramp-limit",
    "ramp_limit",
    type=float,
    default=None,
    callback=finite_float,
    metavar="PCT_PER_MIN",
    help="Ramp-rate limit of the PCC active power [% of the installed power per minute]: the "
    "set-points of every request, re-dispatch and trip move within it (docs/dynamics.md).",
)
@click.option(
    "--frequency-file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="CSV t_s,f_hz: the grid frequency over time; the park answers with its P(f) droop "
    "(LFSM-O/LFSM-U, ENTSO-E RfG Art. 13(2), 15(2)(c)).",
)
@click.option(
    "--lfsm-o-threshold",
    type=click.FloatRange(50.2, 50.5),
    default=50.2,
    show_default=True,
    help="LFSM-O threshold [Hz] (RfG Art. 13(2)(a): 50.2-50.5 Hz).",
)
@click.option(
    "--lfsm-o-droop",
    type=click.FloatRange(2.0, 12.0),
    default=5.0,
    show_default=True,
    help="LFSM-O droop [% of f_n per 100 % of Pmax] (RfG Art. 13(2)(a): 2-12 %).",
)
@click.option(
    "--lfsm-u-threshold",
    type=click.FloatRange(49.5, 49.8),
    default=49.8,
    show_default=True,
    help="LFSM-U threshold [Hz] (RfG Art. 15(2)(c): 49.8-49.5 Hz).",
)
@click.option(
    "--lfsm-u-droop",
    type=click.FloatRange(2.0, 12.0),
    default=5.0,
    show_default=True,
    help="LFSM-U droop [%] (RfG Art. 15(2)(c): 2-12 %); the increase comes from the reserve "
    "(the dispatch caps each turbine at its available power).",
)
def simulate(
    park_path: Path | None,
    case: str | None,
    weights: list[float] | None,
    p_request: float,
    q_request: float,
    request_at: float,
    requests_file: Path | None,
    t_end: float,
    step: float,
    wind: list[float] | None,
    wind_file: Path | None,
    out_dir: Path,
    no_figures: bool,
    figure_set: str,
    json_path: Path | None,
    dfig_model: str,
    newton_max_iter: int,
    redispatch: bool,
    trips: tuple[str, ...],
    ramp_limit: float | None,
    figure_format: str,
    dpi: int,
    frequency_file: Path | None,
    lfsm_o_threshold: float,
    lfsm_o_droop: float,
    lfsm_u_threshold: float,
    lfsm_u_droop: float,
) -> None:
    """Time-domain (RMS) simulation of the park carrying out a request (sec. III, Figs. 7-14).

    Starts flat from the pre-request point (every turbine at Po of its wind, 0.27 MVAr); at the
    request the dispatch (1)-(9) sends each turbine its P and Q set-points, the pitch loop holds
    the speed reference (24) on the deloaded line (17)/(23). Writes simulate.csv (time, per turbine
    P, Q, omega_r, beta, V, i_dr, i_qr, and the PCC P and Q) and one PNG per quantity. Exit status
    1 when Newton does not converge at some step (what was computed is kept and written).
    """
    from windcli.dynamics.figure_worker import FigureWorkers, default_workers

    # the figure workers start first: their imports run while this process imports, dispatches
    # and simulates (windcli/dynamics/figure_worker.py); they end with the command
    stems = ("overview",) if figure_set == "overview" else None  # None: all of them
    workers = FigureWorkers(0 if no_figures else min(default_workers(), 1 if stems else 2))
    click.get_current_context().call_on_close(workers.close)

    from windcli.cli import render
    from windcli.core.errors import InputError
    from windcli.core.io import OutputDir, check_outputs, write_json_atomic
    from windcli.dispatch.problem import Weights
    from windcli.dynamics.figures import STEMS
    from windcli.dynamics.inputs import (
        read_frequency_file,
        read_requests_file,
        read_wind_file,
    )
    from windcli.dynamics.simulate import RequestEvent, TripEvent, WindSchedule
    from windcli.dynamics.simulate import simulate as run
    from windcli.dynamics.summary import (
        FigureStyle,
        series_csv,
        summary_dict,
        write_figures,
        write_parquet,
    )
    from windcli.dynamics.supervisor import LfsmSettings
    from windcli.network.park import load_park
    from windcli.resource.availability import per_turbine

    if case is not None and weights is not None:
        raise click.UsageError("give --case or --weights, not both")
    if wind is not None and wind_file is not None:
        raise click.UsageError("give --wind or --wind-file, not both")
    for name, value in (("--step", step), ("--t-end", t_end)):
        if not (value == value and abs(value) != float("inf")) or value <= 0:
            raise InputError(name, "value", value, "a positive, finite number of seconds")
    check_outputs(
        files={"--json": json_path},
        folders={"--out": (out_dir, OUT_FILES)},
        inputs={
            "--park": park_path,
            "--wind-file": wind_file,
            "--requests-file": requests_file,
            "--frequency-file": frequency_file,
        },
    )
    out = OutputDir(out_dir, "--out", OUT_FILES)
    w = Weights(*weights) if weights is not None else Weights.case(case or "a")
    park = load_park(park_path)
    if park.has_thevenin:  # the simulation's network has an infinite bus (docs/control-modes.md)
        from windcli.core.errors import InputError

        raise InputError(
            str(park_path),
            "grid.s_sc_mva",
            park.grid_s_sc_mva,
            "no Thevenin grid: simulate "
            "models the infinite bus only (leave s_sc_mva and x_over_r out)",
        )
    if wind_file is not None:
        schedule = read_wind_file(wind_file, park)
    else:
        schedule = WindSchedule.constant(
            per_turbine([12.0] if wind is None else wind, park, "--wind", "m/s"), park.n_turbine
        )
    if requests_file is not None:
        requests = read_requests_file(requests_file)
    else:
        requests = [RequestEvent(request_at, p_request, q_request)]

    progress_cb = None
    n_steps = t_end / step
    if render.err.is_terminal and n_steps > 2000:
        from rich.progress import Progress

        bar = Progress(console=render.err, transient=True)
        task = bar.add_task("simulating", total=t_end)
        bar.start()

        def progress_cb(t_done: float, total: float) -> None:
            bar.update(task, completed=t_done)
    else:
        bar = None
    try:
        result = run(
            park,
            requests=requests,
            weights=w,
            wind=schedule,
            t_end_s=t_end,
            step_s=step,
            model=dfig_model,
            newton_max_iter=newton_max_iter,
            progress=progress_cb,
            redispatch_on_wind_change=redispatch,
            trips=[_parse_trip(text, TripEvent) for text in trips],
            ramp_limit_pct_per_min=ramp_limit,
            frequency=None if frequency_file is None else read_frequency_file(frequency_file),
            lfsm=LfsmSettings(
                o_threshold_hz=lfsm_o_threshold,
                o_droop_pct=lfsm_o_droop,
                u_threshold_hz=lfsm_u_threshold,
                u_droop_pct=lfsm_u_droop,
            ),
        )
    finally:
        if bar is not None:
            bar.stop()

    summary = summary_dict(result)
    figure_style = FigureStyle(
        fmt=figure_format,
        dpi=dpi,
        context=f"case {case or 'a'}"
        if weights is None
        else "weights p = (" + ", ".join(f"{v:g}" for v in weights) + ")",
    )
    written: list[Path] = []
    if result.t_s.size:  # the folder is one set: staged, then swapped in (windcli/core/io.py)
        with out.writing() as stage:
            draw = not no_figures and result.t_s.size > 1
            if draw and workers.procs:  # they draw while this process writes the series
                workers.draw(result, stage, "simulate", figure_style, stems or STEMS)
            (stage / "simulate.csv").write_text(series_csv(result), encoding="utf-8")
            write_parquet(result, stage / "simulate.parquet")
            drawn = False
            if draw and workers.procs:
                try:
                    workers.wait()
                    drawn = True
                except RuntimeError:  # a worker failed (could not start, died): draw here
                    pass  # (an error of the figures themselves then comes from here)
            if draw and not drawn:
                write_figures(result, stage, style=figure_style, stems=stems)
        written += out.files
    if json_path is not None:
        written.append(write_json_atomic(json_path, summary))
    if not result.success:
        render.err.print(f"error: {result.message}", soft_wrap=True, markup=False)
        if written:
            render.err.print(
                "wrote (up to the failure) " + ", ".join(map(str, written)), markup=False
            )
        sys.exit(1)
    render.out.print(render.simulation_table(summary))
    render.out.print(render.simulation_summary(summary), soft_wrap=True)
    render.err.print("wrote " + ", ".join(map(str, written)), soft_wrap=True, markup=False)


def _parse_trip(text: str, event: type[_T]) -> _T:
    """NAME@SECONDS -> TripEvent (a one-line error otherwise)."""
    name, sep, when = text.rpartition("@")
    try:
        t_s = float(when)
    except ValueError:
        t_s = float("nan")
    if not sep or not name or t_s != t_s:
        raise click.BadParameter(
            f"{text!r}: expected NAME@SECONDS, e.g. WT02@10", param_hint="--trip"
        )
    return event(t_s, name)  # type: ignore[call-arg]

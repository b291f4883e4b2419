"""``windcli simulate``: parse, call :func:`windcli.api.simulate`, render: the
park's time response to system operator requests (Figs. 7-14)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from windcli.cli.figure_options import figure_options
from windcli.cli.options import (
    FINITE,
    FLOAT_LIST,
    INPUT_FILE,
    MAX_ITER,
    OUTPUT_FILE,
    Count,
    Finite,
    NeedsOption,
    OutputFolder,
    finite_float,
    request_inputs,
    variant_options,
)
from windcli.dynamics.machines.registry import MODELS

if TYPE_CHECKING:
    from windcli.core.io import OutputDir
    from windcli.dynamics.events import TripEvent
    from windcli.dynamics.figure_worker import FigureWorkers
    from windcli.dynamics.result import SimulationResult
    from windcli.dynamics.summary import FigureStyle

#: what simulate writes in --out (an existing folder may hold only these: it is replaced whole)
OUT_FILES = (
    "simulate.csv",
    "simulate.parquet",
    "simulate-*.png",
    "simulate-*.svg",
    "simulate-*.pdf",
)


def _shown(*decls: str, **attrs: Any) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """An option whose default ``--help`` shows."""
    return click.option(*decls, show_default=True, **attrs)


def _csv_file(flag: str, help: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """An input CSV file (windcli/dynamics/inputs.py reads it)."""
    return click.option(flag, type=INPUT_FILE, help=help)


def _range(
    flag: str, bounds: tuple[float, float], default: float, help: str
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """A number within ``bounds`` (a grid code's range), its default shown; it needs a
    --frequency-file (the only input it acts on)."""
    return _shown(
        flag,
        cls=NeedsOption,
        needs=("frequency_file",),
        type=Finite(*bounds),
        default=default,
        help=help,
    )


#: the options of simulate after the park, the weights and the request (options.request_inputs)
_OPTIONS = [
    _shown(
        "--request-at",
        type=FINITE,
        default=5.0,
        callback=finite_float,
        help="Time the request arrives [s] (the paper: 5 s).",
    ),
    _csv_file(
        "--requests-file",
        "CSV t_s,p_mw,q_mvar: several requests (replaces --p/q-request and --request-at).",
    ),
    _shown("--t-end", type=FINITE, default=40.0, help="Run length [s]."),
    _shown("--step", type=FINITE, default=0.01, help="Integration step [s]."),
    click.option(
        "--output-step",
        type=Finite(0.0, min_open=True),
        default=None,
        help="Write the series (CSV, Parquet, figures) every this many seconds: the first "
        "sample at or after each multiple, and the last (default: every step). The JSON "
        "summary is the whole run's.",
    ),
    click.option(
        "--wind",
        type=FLOAT_LIST,
        default=None,
        help="Wind speed [m/s], one or one per turbine, constant. Default 12.",
    ),
    _csv_file(
        "--wind-file",
        "CSV t_s,<turbine names> (or t_s,wind_ms): piecewise-constant wind [m/s].",
    ),
    _shown(
        "--out",
        "out_dir",
        type=OutputFolder(OUT_FILES),
        default=Path("results/simulate"),
        help="Folder for simulate.csv (and .parquet with pyarrow) and the PNG figures.",
    ),
    click.option("--no-figures", is_flag=True, help="Do not draw the figures."),
    _shown(
        "--figures",
        "figure_set",
        type=click.Choice(["all", "overview"]),
        default="all",
        help="Which figures: all (one per quantity and the overview sheet) or the overview sheet "
        "alone (half the drawing time).",
    ),
    figure_options(dpi=100),  # --format, --dpi: the option group of every drawing command
    click.option(
        "--json",
        "json_path",
        type=OUTPUT_FILE,
        help="Write the summary as JSON.",
    ),
    _shown(
        "--dfig",
        "dfig_model",
        type=click.Choice(MODELS),  # the one table of machine models
        default="third-order",
        help="Turbine model: third-order (rotor flux transients, cascaded PI rotor-side control "
        "with converter limits), reduced (current-controlled) or fifth-order (the third-order "
        "model with the stator flux transients, for comparison; docs/dynamics.md).",
    ),
    _shown(
        "--newton-max-iter",
        type=Count(1, MAX_ITER),
        default=20,
        help="Newton iterations per step at most (then the run stops, exit status 1).",
    ),
    _shown(
        "--redispatch/--no-redispatch",
        default=True,
        help="Re-run the dispatch of the request in force whenever the wind changes (--wind-file).",
    ),
    click.option(
        "--trip",
        "trips",
        multiple=True,
        metavar="NAME@SECONDS",
        callback=lambda ctx, param, value: tuple(_parse_trip(text) for text in value),
        help="Turbine NAME trips at that time (repeatable): its output stops and the request in "
        "force is dispatched again without it.",
    ),
    click.option(
        "--ramp-limit",
        "ramp_limit",
        type=FINITE,
        default=None,
        callback=finite_float,
        metavar="PCT_PER_MIN",
        help="Ramp-rate limit of the PCC active power [% of the installed power per minute]: the "
        "set-points of every request, re-dispatch and trip move within it (docs/dynamics.md).",
    ),
    _csv_file(
        "--frequency-file",
        "CSV t_s,f_hz: the grid frequency over time; the park answers with its P(f) droop "
        "(LFSM-O/LFSM-U, ENTSO-E RfG Art. 13(2), 15(2)(c)).",
    ),
    _range(
        "--lfsm-o-threshold",
        (50.2, 50.5),
        50.2,
        "LFSM-O threshold [Hz] (RfG Art. 13(2)(a): 50.2-50.5 Hz).",
    ),
    _range(
        "--lfsm-o-droop",
        (2.0, 12.0),
        5.0,
        "LFSM-O droop [% of f_n per 100 % of Pmax] (RfG Art. 13(2)(a): 2-12 %).",
    ),
    _range(
        "--lfsm-u-threshold",
        (49.5, 49.8),
        49.8,
        "LFSM-U threshold [Hz] (RfG Art. 15(2)(c): 49.8-49.5 Hz).",
    ),
    _range(
        "--lfsm-u-droop",
        (2.0, 12.0),
        5.0,
        "LFSM-U droop [%] (RfG Art. 15(2)(c): 2-12 %); the increase comes from the reserve "
        "(the dispatch caps each turbine at its available power).",
    ),
]


def _simulate_options(f: Callable[..., Any]) -> Callable[..., Any]:
    for option in reversed(_OPTIONS):
        f = option(f)
    return f


@click.command()
@request_inputs
@_simulate_options
@variant_options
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
    output_step: float | None,
    wind: list[float] | None,
    wind_file: Path | None,
    out_dir: Path,
    no_figures: bool,
    figure_set: str,
    json_path: Path | None,
    dfig_model: str,
    newton_max_iter: int,
    redispatch: bool,
    trips: tuple[TripEvent, ...],
    ramp_limit: float | None,
    figure_format: str,
    dpi: int,
    frequency_file: Path | None,
    lfsm_o_threshold: float,
    lfsm_o_droop: float,
    lfsm_u_threshold: float,
    lfsm_u_droop: float,
    **variant: Any,
) -> None:
    """Time-domain (RMS) simulation of the park carrying out a request (sec. III, Figs. 7-14).

    Starts flat from the pre-request point (every turbine at Po of its wind, 0.27 MVAr); at the
    request the dispatch (1)-(9) sends each turbine its P and Q set-points, the pitch loop holds
    the speed reference (24) on the deloaded line (17)/(23). Writes simulate.csv (time, per turbine
    P, Q, omega_r, beta, V, i_dr, i_qr, and the PCC P and Q) and one PNG per quantity. Exit status
    1 when Newton does not converge at some step (what was computed is kept and written).

    The park controller's dispatches take the options of `windcli dispatch` (--deload-search,
    --allow-stop: a stopped turbine ramps down along the stop ramp and restarts at the first
    re-dispatch that runs it; --q-capability, --wind-direction, --pf, --droop, ...).
    """
    from windcli.dynamics.figure_worker import FigureWorkers, default_workers

    # the figure workers start first: their imports run while this process imports, dispatches
    # and simulates (windcli/dynamics/figure_worker.py); they end with the command
    stems = ("overview",) if figure_set == "overview" else None  # None: all of them
    workers = FigureWorkers(0 if no_figures else min(default_workers(), 1 if stems else 2))
    click.get_current_context().call_on_close(workers.close)

    from windcli.api import simulate
    from windcli.cli.params import flags_in_errors
    from windcli.cli.progress import time_bar
    from windcli.core.io import OutputDir, check_outputs, write_json_atomic
    from windcli.dynamics.summary import FigureStyle, summary_dict
    from windcli.dynamics.supervisor import LfsmSettings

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
    source = click.get_current_context().get_parameter_source("q_request")
    q_given = source is click.core.ParameterSource.COMMANDLINE  # else a control mode may hold Q
    long_run = step > 0 and t_end / step > 2000  # a bar for more than 2000 steps
    with time_bar("simulating", t_end, long_run) as progress, flags_in_errors("simulate"):
        result = simulate(
            park_path,
            case=case,
            weights=weights,
            p_request_mw=p_request,
            q_request_mvar=q_request if q_given else None,
            request_at_s=request_at,
            requests_file=requests_file,
            wind_ms=wind,
            wind_file=wind_file,
            t_end_s=t_end,
            step_s=step,
            model=dfig_model,
            newton_max_iter=newton_max_iter,
            redispatch_on_wind_change=redispatch,
            trips=trips,
            ramp_limit_pct_per_min=ramp_limit,
            frequency_file=frequency_file,
            lfsm=LfsmSettings(
                o_threshold_hz=lfsm_o_threshold,
                o_droop_pct=lfsm_o_droop,
                u_threshold_hz=lfsm_u_threshold,
                u_droop_pct=lfsm_u_droop,
            ),
            progress=progress,
            **variant,
        )

    summary = summary_dict(result)
    context = (
        f"case {case or 'a'}"
        if weights is None
        else "weights p = (" + ", ".join(f"{v:g}" for v in weights) + ")"
    )
    style = FigureStyle(fmt=figure_format, dpi=dpi, context=context)
    written = _write_outputs(
        result.every(output_step), out, workers, style, stems, draw=not no_figures
    )
    if json_path is not None:
        written.append(write_json_atomic(json_path, summary))
    _report(result, summary, written)


def _write_outputs(
    result: SimulationResult,
    out: OutputDir,
    workers: FigureWorkers,
    style: FigureStyle,
    stems: tuple[str, ...] | None,
    draw: bool,
) -> list[Path]:
    """The series (CSV, Parquet) and the figures in ``out`` (one set: staged, then swapped in,
    windcli/core/io.py); the figures drawn by the workers while the series are written."""
    from windcli.dynamics.figures import STEMS
    from windcli.dynamics.summary import series_csv, write_figures, write_parquet

    if not result.t_s.size:
        return []
    with out.writing() as stage:
        draw = draw and result.t_s.size > 1
        if draw and workers.procs:  # they draw while this process writes the series
            workers.draw(result, stage, "simulate", style, stems or STEMS)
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
            write_figures(result, stage, style=style, stems=stems)
    return list(out.files)


def _report(result: SimulationResult, summary: dict[str, Any], written: list[Path]) -> None:
    """The summary table on stdout and what was written on stderr; exit 1 when the run did not
    complete."""
    from windcli.cli import render

    if not result.success:
        render.err.print(f"error: {result.message}", soft_wrap=True, markup=False)
        if written:
            render.err.print(
                "wrote (up to the failure) " + ", ".join(map(str, written)), markup=False
            )
        sys.exit(1)
    render.show(render.simulation_table(summary))
    render.out.print(render.simulation_summary(summary), soft_wrap=True)
    render.err.print("wrote " + ", ".join(map(str, written)), soft_wrap=True, markup=False)


def _parse_trip(text: str) -> TripEvent:
    """NAME@SECONDS -> TripEvent (a one-line error otherwise)."""
    from windcli.dynamics.events import TripEvent

    name, sep, when = text.rpartition("@")
    try:
        t_s = float(when)
    except ValueError:
        t_s = float("nan")
    if not sep or not name or t_s != t_s:
        raise click.BadParameter(
            f"{text!r}: expected NAME@SECONDS, e.g. WT02@10", param_hint="--trip"
        )
    return TripEvent(t_s, name)

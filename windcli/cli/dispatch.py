"""``windcli dispatch``: parse, call the dispatch, render."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from windcli.cli.options import FLOAT_LIST, finite_float, request_inputs
from windcli.dispatch.solvers import solver_names


def _solver_help() -> str:
    from windcli.dispatch.solvers import REGISTRY

    return "; ".join(f"{s.name}: {s.description}" for s in REGISTRY.values()) + "."


#: the command-line flag of each solver option (the library names the Python parameter)
OPTION_FLAGS = {
    "tol": "--tol",
    "max_iter": "--max-iter",
    "time_limit_s": "--time-limit",
    "qp_solver": "--qp-solver",
    "solver": "--solver",
}


def solve_options(
    solver: str,
    tol: float,
    max_iter: int | None,
    time_limit: float | None,
    qp_solver: str | None = None,
    qp_flag: str = "--qp-solver",
) -> Any:
    """The checked SolveOptions for ``solver`` from the command-line options; an option the
    solver cannot honour is a usage error naming the flag (exit 2). This is the one place where
    the library's parameter names become flags."""
    from windcli.core.errors import InputError
    from windcli.dispatch.solve import prepare
    from windcli.dispatch.solvers import OptionRefused, SolveOptions, solvers_taking

    flags: dict[str, str] = {**OPTION_FLAGS, "qp_solver": qp_flag}
    try:
        opts = SolveOptions(tol=tol, max_iter=max_iter, time_limit_s=time_limit)
        return prepare(solver, opts, qp_solver)[1]
    except OptionRefused as exc:
        flag = flags.get(exc.option) or exc.option
        able = ", ".join(solvers_taking(exc.option)) or "none"
        raise click.UsageError(
            f"{flag}: --solver {exc.solver} cannot honour it (solvers that can: {able})"
        ) from None
    except InputError as exc:
        hint = flags.get(exc.field)
        if hint is None:
            raise
        raise click.BadParameter(
            f"{exc.value!s}: expected {exc.expected}", param_hint=hint
        ) from None


def dispatch_inputs(f: Callable[..., Any]) -> Callable[..., Any]:
    """The options that define one dispatch (shared by dispatch and compare)."""
    options = [
        click.option(
            "--available",
            type=FLOAT_LIST,
            default=None,
            help="Available power Po [MW]: one value for all turbines or one per turbine.",
        ),
        click.option(
            "--wind",
            type=FLOAT_LIST,
            default=None,
            help="Wind speed [m/s], one or per turbine, through the power curve. Default 12.",
        ),
        click.option(
            "--max-iter",
            type=click.IntRange(min=1),
            default=None,
            help="Iteration limit, the same for every solver. Default: each solver's own "
            "(docs/crosscheck.md).",
        ),
        click.option(
            "--tol",
            type=click.FloatRange(min=1e-14, max=1e-2),
            default=1e-10,
            show_default=True,
            help="Relative KKT tolerance (feasibility, stationarity, complementarity), the same "
            "for every solver.",
        ),
        click.option(
            "--time-limit",
            type=click.FloatRange(min=0.0, min_open=True, max=1e6),
            default=None,
            metavar="SECONDS",
            help="Wall-time limit of the solve [s] (scp, ipopt; a solver that cannot honour it "
            "refuses it).",
        ),
        click.option(
            "--met-tol-mw",
            type=click.FloatRange(min=0.0, max=1e3),
            default=1e-3,
            show_default=True,
            help="The request counts as met when the PCC P is within this of it [MW].",
        ),
        click.option(
            "--met-tol-mvar",
            type=click.FloatRange(min=0.0, max=1e3),
            default=1e-3,
            show_default=True,
            help="The request counts as met when the PCC Q is within this of it [MVAr].",
        ),
        click.option(
            "--json",
            "json_path",
            type=click.Path(dir_okay=False, path_type=Path),
            help="Write the result as JSON.",
        ),
    ]
    for option in reversed(options):
        f = option(f)
    return request_inputs(f)


def load_inputs(
    park_path: Path | None,
    case: str | None,
    weights: list[float] | None,
    p_request: float,
    q_request: float,
    available: list[float] | None,
    wind: list[float] | None,
) -> tuple[Any, Any, Any, Any]:
    """(park, weights, request, availability) from the shared options."""
    from windcli.dispatch import Request, Weights, resolve_availability
    from windcli.network.park import load_park

    if case is not None and weights is not None:
        raise click.UsageError("give --case or --weights, not both")
    w = Weights(*weights) if weights is not None else Weights.case(case or "a")
    park = load_park(park_path)
    avail = resolve_availability(park, available_mw=available, wind_ms=wind)
    return park, w, Request(p_request, q_request), avail


def wake_availability_inputs(park: Any, wind: list[float] | None, direction_deg: float) -> Any:
    """The availability behind the wakes: each turbine's effective wind from the wake model
    (windcli/resource/wake.py), through the turbine's power curve as --wind would."""
    from windcli.dispatch import resolve_availability
    from windcli.resource.wake import wake_availability

    if wind is None or len(wind) != 1:
        raise click.UsageError("--wind-direction needs one --wind value (the free-stream speed)")
    w = wake_availability(park, float(wind[0]), direction_deg)
    return resolve_availability(park, wind_ms=list(w.effective_wind_ms))


@click.command()
@dispatch_inputs
@click.option(
    "--solver",
    type=click.Choice(solver_names()),
    default="ipm",
    show_default=True,
    help=_solver_help(),
)
@click.option(
    "--qp-solver",
    default=None,
    metavar="NAME",
    help="An installed qpsolvers backend for the SCP subproblems (osqp, piqp, clarabel, highs, "
    "...; --solver scp). Default: cvxpy + Clarabel.",
)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the per-turbine set-points as CSV.",
)
@click.option(
    "--setpoints",
    is_flag=True,
    help="Add each turbine's speed reference and pitch (eqs. (17)-(24)) for its set-point "
    "(needs --wind).",
)
@click.option(
    "--shunts",
    is_flag=True,
    help="Post-process the reactive set-points on the park's shunt banks (sec. II-A).",
)
@click.option(
    "--deload-search",
    is_flag=True,
    help="When the request is below the deloaded range, widen it (search for deeper deloaded "
    "curves, sec. II-C) and dispatch again; report the turbines moved to a new curve.",
)
@click.option(
    "--wind-direction",
    type=click.FloatRange(min=0.0, max=360.0),
    default=None,
    metavar="DEG",
    help="With one --wind value (the free stream): each turbine's wind behind the others' wakes "
    "from a PyWake model at this direction (deg from north; needs x_m, y_m in the park file and "
    "pip install 'windcli[wake]'; docs/wake.md).",
)
@click.option(
    "--q-capability",
    type=click.Choice(["box", "machine"]),
    default="box",
    show_default=True,
    help="Turbine Q limits: the park file's box (eq. (7), the paper's), or the DFIG machine "
    "capability (stator and rotor current, rotor voltage, converter share; docs/capability.md). "
    "--solver ipm.",
)
@click.option(
    "--reserve-mw",
    type=click.FloatRange(min=0.0, max=1e5),
    default=0.0,
    show_default=True,
    help="Keep at least this headroom below the available power across the turbines, for "
    "frequency response (the deloaded curves make it possible; docs/capability.md). --solver ipm.",
)
@click.option(
    "--allow-stop",
    is_flag=True,
    help="When the request is not met with every turbine running, choose which turbines to stop "
    "(or start) so that eq. (1) is least: exact enumeration up to --exact-up-to turbines, a "
    "relaxation-guided search beyond (docs/startstop.md).",
)
@click.option(
    "--min-running",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="With --allow-stop: keep at least this many turbines running.",
)
@click.option(
    "--exact-up-to",
    type=click.IntRange(min=1, max=16),
    default=10,
    show_default=True,
    help="With --allow-stop: enumerate every running set up to this many turbines (2^n - 1 "
    "dispatches).",
)
@click.option(
    "--pf",
    type=float,
    default=None,
    callback=finite_float,
    help="Control mode: hold this power factor at the PCC (in (0, 1]) instead of --q-request "
    "(docs/control-modes.md).",
)
@click.option(
    "--pf-sense",
    type=click.Choice(["lagging", "leading"]),
    default=None,
    help="With --pf: lagging (the park delivers Q, overexcited) or leading (it absorbs). "
    "Default lagging.",
)
@click.option(
    "--v-set",
    type=float,
    default=None,
    callback=finite_float,
    metavar="PU",
    help="Control mode: hold the PCC voltage at this set-point [pu] (needs a Thevenin grid, "
    "[grid] s_sc_mva in the park file).",
)
@click.option(
    "--droop",
    type=FLOAT_LIST,
    default=None,
    metavar="V_SET,SLOPE_PCT[,DEADBAND_PU]",
    help="Control mode: Q(V) droop at the PCC: the set-point [pu], the slope [%: the voltage "
    "change that moves Q through --droop-q-ref] and the deadband [pu, default 0].",
)
@click.option(
    "--droop-q-ref",
    type=click.FloatRange(min=0.0, min_open=True, max=1e5),
    default=None,
    metavar="MVAR",
    help="With --droop: the Q of the full droop line [MVAr]. Default: the sum of the turbines' "
    "q_max_mvar.",
)
@click.option(
    "--mode-hold",
    type=click.Choice(["hard", "soft"]),
    default="hard",
    show_default=True,
    help="With a control mode: hard holds the target as an equality (the penalty of eq. (1) "
    "when the limits do not allow it); soft makes it the penalty only.",
)
@click.option(
    "--met-tol-v",
    type=click.FloatRange(min=0.0, max=1.0),
    default=1e-4,
    show_default=True,
    metavar="PU",
    help="With --v-set: the set-point counts as met when V at the PCC is within this [pu].",
)
@click.option(
    "--require-met",
    is_flag=True,
    help="Exit with status 3 when the request is not met (the result is still shown).",
)
@click.option("-v", "--verbose", is_flag=True, help="Print the iteration table.")
def dispatch(
    park_path: Path | None,
    case: str | None,
    weights: list[float] | None,
    p_request: float,
    q_request: float,
    available: list[float] | None,
    wind: list[float] | None,
    max_iter: int | None,
    tol: float,
    time_limit: float | None,
    met_tol_mw: float,
    met_tol_mvar: float,
    json_path: Path | None,
    solver: str,
    qp_solver: str | None,
    csv_path: Path | None,
    setpoints: bool,
    shunts: bool,
    deload_search: bool,
    wind_direction: float | None,
    q_capability: str,
    reserve_mw: float,
    allow_stop: bool,
    min_running: int,
    exact_up_to: int,
    pf: float | None,
    pf_sense: str | None,
    v_set: float | None,
    droop: list[float] | None,
    droop_q_ref: float | None,
    mode_hold: str,
    met_tol_v: float,
    require_met: bool,
    verbose: bool,
) -> None:
    """Optimal active and reactive set-points for every turbine, eqs. (1)-(9) of the paper.

    The result is verified by an AC power flow with the dispatched injections and by a KKT
    checker shared by all solvers. Every answer carries a verdict: whether the request is met
    (within --met-tol-mw / --met-tol-mvar), by how much it is missed, and which limits are
    responsible.

    A control mode (--pf, --v-set or --droop) replaces the Q of the request by the operator's
    target at the PCC (docs/control-modes.md); the verdict then judges P and that target.

    Exit status: 0 success; 1 the solver did not converge, found no feasible point, or an
    independent check contradicts it (no table is shown); 2 bad input; 3 with --require-met, the
    request is not met.
    """
    from windcli.cli import render
    from windcli.core.io import check_outputs
    from windcli.dispatch import solve_dispatch

    options = solve_options(solver, tol, max_iter, time_limit, qp_solver)
    check_outputs(files={"--json": json_path, "--csv": csv_path}, inputs={"--park": park_path})
    park, w, request, avail = load_inputs(
        park_path, case, weights, p_request, q_request, available, wind
    )
    if setpoints and available is not None:
        raise click.UsageError("--setpoints needs the wind speed: give --wind, not --available")
    if wind_direction is not None:
        avail = wake_availability_inputs(park, wind, wind_direction)
    if shunts and not park.has_shunts:
        raise click.UsageError(
            f"--shunts: {park.source} has no shunt bank ([[turbine]] shunt_step_mvar, "
            "shunt_steps, shunt_kind; docs/park-format.md)"
        )
    kwargs: dict[str, Any] = {
        "solver": solver,
        "options": options,
        "met_tol_mw": met_tol_mw,
        "met_tol_mvar": met_tol_mvar,
    }
    mode = control_mode(park, pf, pf_sense, v_set, droop, droop_q_ref)
    if mode is not None:
        if click.get_current_context().get_parameter_source("q_request") is (
            click.core.ParameterSource.COMMANDLINE
        ):
            raise click.UsageError(f"--q-request: not with a control mode ({mode.describe()})")
        if deload_search or allow_stop:
            flag = "--deload-search" if deload_search else "--allow-stop"
            raise click.UsageError(f"{flag}: not with a control mode (--pf, --v-set, --droop)")
        kwargs.update(mode=mode, mode_hold=mode_hold, met_tol_v_pu=met_tol_v)
    search = None
    start_stop = None
    if q_capability == "machine" and (
        deload_search or allow_stop or reserve_mw > 0 or solver != "ipm"
    ):
        raise click.UsageError(
            "--q-capability machine goes with --solver ipm alone (no --deload-search, "
            "--allow-stop, --reserve-mw)"
        )
    if reserve_mw > 0 and (deload_search or allow_stop or solver != "ipm"):
        raise click.UsageError(
            "--reserve-mw goes with --solver ipm alone (no --deload-search, --allow-stop)"
        )
    if deload_search and allow_stop:
        raise click.UsageError("give --deload-search or --allow-stop, not both")
    if deload_search:
        from windcli.dispatch.variants.deload import dispatch_with_deload_search

        result, search = dispatch_with_deload_search(park, request, w, avail, **kwargs)
    elif allow_stop:
        from windcli.dispatch.variants.startstop import dispatch_with_start_stop

        start_stop = dispatch_with_start_stop(
            park,
            request,
            w,
            avail,
            min_running=min_running,
            exact_limit=exact_up_to,
            **kwargs,
        )
        result = start_stop.result
    elif q_capability == "machine":
        from windcli.capability.chart import solve_dispatch_machine

        result = solve_dispatch_machine(
            park, request, w, avail, met_tol_mw=met_tol_mw, met_tol_mvar=met_tol_mvar
        )
    elif reserve_mw > 0:
        from windcli.dispatch.variants.reserve import solve_dispatch_with_reserve

        result = solve_dispatch_with_reserve(park, request, w, avail, reserve_mw)
    else:
        result = solve_dispatch(park, request, w, avail, **kwargs)
    if verbose and result.history:
        render.out.print(render.iteration_table(result.history))
    if not result.success:
        render.err.print(render.failure_report(result), soft_wrap=True)
        if json_path is not None:
            from windcli.core.io import write_json_atomic

            write_json_atomic(json_path, result.to_dict())
        sys.exit(1)
    render.out.print(render.dispatch_table(result))
    buses = render.bus_limits_table(result)
    if buses is not None:
        render.out.print(buses)
    render.out.print(render.dispatch_summary(result))
    render.out.print(render.verdict_line(result))
    data = result.to_dict()
    if search is not None:
        render.out.print(render.deload_search_note(search), soft_wrap=True)
    if start_stop is not None:
        render.out.print(render.start_stop_note(start_stop), soft_wrap=True)
        data["start_stop"] = start_stop.to_dict()
    if setpoints:
        from windcli.dispatch.variants.deload import turbine_setpoints

        op = turbine_setpoints(park, avail, result)
        render.out.print(render.setpoints_table(park.turbine_names, op))
        for row, turbine in zip(
            (op.row(i) for i in range(park.n_turbine)), data["turbines"], strict=True
        ):
            turbine.update({k: v for k, v in row.items() if k != "name"})
    if shunts:
        from windcli.dispatch.shunts import plan_shunts

        plan = plan_shunts(park, result)
        render.out.print(render.shunt_table(plan))
        data["shunts"] = plan.rows()
    if json_path is not None:
        from windcli.core.io import write_json_atomic

        write_json_atomic(json_path, data)
    if csv_path is not None:
        from windcli.core.io import write_text_atomic

        write_text_atomic(csv_path, setpoints_csv(result))
    if require_met and not result.request_met:
        sys.exit(3)


def control_mode(
    park: Any,
    pf: float | None,
    pf_sense: str | None,
    v_set: float | None,
    droop: list[float] | None,
    droop_q_ref: float | None,
) -> Any:
    """The control mode of the options (None: the (P, Q) request); bad values are InputErrors
    naming the option (exit 2)."""
    from windcli.dispatch.variants.modes import (
        Droop,
        PowerFactor,
        VoltageSetpoint,
        check_mode_applies,
        installed_q_ref_mvar,
    )

    modes = (("--pf", pf), ("--v-set", v_set), ("--droop", droop))
    given = [flag for flag, v in modes if v is not None]
    if len(given) > 1:
        raise click.UsageError(f"give one control mode, not {' and '.join(given)}")
    if pf_sense is not None and pf is None:
        raise click.UsageError("--pf-sense: only with --pf")
    if droop_q_ref is not None and droop is None:
        raise click.UsageError("--droop-q-ref: only with --droop")
    mode: Any = None
    if pf is not None:
        mode = PowerFactor(pf, pf_sense or "lagging")
    elif v_set is not None:
        mode = VoltageSetpoint(v_set)
    elif droop is not None:
        if len(droop) not in (2, 3):
            raise click.BadParameter(
                f"expected V_SET,SLOPE_PCT[,DEADBAND_PU], got {len(droop)} values",
                param_hint="--droop",
            )
        q_ref = installed_q_ref_mvar(park) if droop_q_ref is None else droop_q_ref
        mode = Droop(droop[0], droop[1], droop[2] if len(droop) == 3 else 0.0, q_ref)
    check_mode_applies(park, mode)
    return mode


def setpoints_csv(result: object) -> str:
    """Per-turbine set-points as CSV text (RFC 4180 quoting: names may hold commas or quotes).

    The park's verdict (request_met, shortfalls) is repeated on every row, so that the file stays
    one rectangular table."""
    import csv
    import io
    import math

    from windcli.dispatch.result import DispatchResult

    assert isinstance(result, DispatchResult)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(
        [
            "name",
            "bus",
            "running",
            "p_mw",
            "q_mvar",
            "v_pu",
            "p_min_mw",
            "p_max_mw",
            "q_min_mvar",
            "q_max_mvar",
            "binding",
            "request_met",
            "shortfall_p_mw",
            "shortfall_q_mvar",
        ]
    )
    marks = result.binding()
    running = result.is_running
    for i, n in enumerate(result.turbine_names):
        writer.writerow(
            [
                n,
                result.turbine_buses[i],
                str(bool(running[i])).lower(),
                *(
                    f"{v:.10g}"
                    for v in (
                        result.p_mw[i],
                        result.q_mvar[i],
                        result.v_pu[i],
                        result.p_min_mw[i],
                        result.p_max_mw[i],
                        result.q_min_mvar[i],
                        result.q_max_mvar[i],
                    )
                ),
                marks[i],
                str(result.request_met).lower(),
                f"{result.shortfall_p_mw:.10g}",
                # empty where no Q is asked (a voltage set-point)
                f"{result.shortfall_q_mvar:.10g}"
                if math.isfinite(result.shortfall_q_mvar) or not result.success
                else "",
            ]
        )
    return buf.getvalue()

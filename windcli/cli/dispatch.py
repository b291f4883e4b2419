"""``windcli dispatch``: parse, call the dispatch, render."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from windcli.cli.options import (
    FINITE,
    OUTPUT_FILE,
    availability_options,
    finite_float,
    json_option,
    met_tol_options,
    objective_option,
    request_inputs,
    solver_choice_option,
    solver_options,
    variant_options,
    with_options,
)
from windcli.cli.progress import wide_option


def dispatch_inputs(f: Callable[..., Any]) -> Callable[..., Any]:
    """The options that define one dispatch (shared by dispatch and compare)."""
    options = [
        *availability_options(),
        *solver_options(
            max_iter="Iteration limit, the same for every solver. Default: each solver's own "
            "(docs/crosscheck.md).",
            tol="Relative KKT tolerance (feasibility, stationarity, complementarity), the same "
            "for every solver.",
            time_limit="Wall-time limit of the solve [s] (scp, ipopt; a solver that cannot "
            "honour it refuses it).",
        ),
        *met_tol_options("The request"),
        json_option("Write the result as JSON."),
        click.option(
            "--p-limit",
            "p_limit_mw",
            type=FINITE,
            callback=finite_float,
            default=None,
            metavar="MW",
            help="A curtailment cap at the grid connection: deliver what the wind allows up to "
            "it; above it is a violation. With --p-request too, the limit wins and the "
            "set-point is tracked below it [MW].",
        ),
    ]
    return request_inputs(with_options(f, options))


@click.command()
@dispatch_inputs
@solver_choice_option()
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
    type=OUTPUT_FILE,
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
@variant_options
@click.option(
    "--require-met",
    is_flag=True,
    help="Exit with status 3 when the request is not met (the result is still shown).",
)
@objective_option()
@click.option(
    "--losses",
    type=click.Choice(["lines", "all"]),
    default="lines",
    show_default=True,
    help="The loss term of eq. (1): over the lines, as in the paper, or over every branch "
    "(transformers' series and no-load losses too; docs/dispatch-problem.md).",
)
@click.option(
    "--certify",
    is_flag=True,
    help="Also solve the branch-flow relaxation (radial parks) and report the answer's gap to "
    "its lower bound on eq. (1): 'certified (gap x)' below 1e-6 relative, else 'not certified "
    "(gap x)' (docs/crosscheck.md).",
)
@click.option(
    "--starts",
    default=None,
    callback=lambda _ctx, _p, v: _starts(v),
    metavar="N|auto|thorough",
    help="Starts of the ipm solver, the best optimum kept (cold, the request's share, the "
    "relaxation's point, random Q; docs/ipm.md). Below the turbines' summed Pmin the "
    "relaxation's start is two runs: its point and its strings rounded to one Q sign each. "
    "Default auto: 3 on parks of 20+ turbines "
    "when P lies below what the turbines can come down to or the first start fails, else 1; "
    "there, with any N, the swap search of the Q signs from each optimum. 1 is the fast "
    "choice (on the ROWP a third to a half of auto's median time, docs/ipm.md). thorough: "
    "auto's, and below summed Pmin one more run from the best exchange of two whole strings' "
    "Q signs (on the ROWP a lower optimum on 84 of 116 requests there, about a third more "
    "time).",
)
@click.option("-v", "--verbose", is_flag=True, help="Print the iteration table.")
@wide_option()
def dispatch(
    park_path: Path | None,
    p_request: float,
    q_request: float,
    json_path: Path | None,
    csv_path: Path | None,
    require_met: bool,
    verbose: bool,
    wide: bool,
    **options: Any,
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
    from windcli import api
    from windcli.cli.params import flags_in_errors
    from windcli.core.io import check_outputs

    check_outputs(files={"--json": json_path, "--csv": csv_path}, inputs={"--park": park_path})
    ctx = click.get_current_context()
    given = {
        name: ctx.get_parameter_source(name) is click.core.ParameterSource.COMMANDLINE
        for name in ("p_request", "q_request")
    }  # a control mode may hold Q; a --p-limit alone asks no set-point
    p_set = p_request if given["p_request"] or options.get("p_limit_mw") is None else None
    with flags_in_errors("dispatch"):
        d = api.dispatch(park_path, p_set, q_request if given["q_request"] else None, **options)
    show_dispatch(d, json_path, csv_path, verbose, wide)
    if require_met and not d.request_met:
        sys.exit(3)


def _starts(value: str | None) -> int | str | None:
    """--starts: a whole number >= 1, "auto" or "thorough" (one clear line otherwise)."""
    if value is None or value in ("auto", "thorough"):
        return value
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1 or str(n) != value.strip():
        raise click.BadParameter(f"{value!r}: expected a whole number >= 1, 'auto' or 'thorough'")
    return n


def starts_note(result: Any) -> str:
    """'  starts: 3 (cold, share, random-q-1), best share; optima 1.4e-03 apart (relative)' or
    '' (one start)."""
    rep = result.extra.get("starts") if isinstance(result.extra, dict) else None
    if not rep:
        return ""
    return (
        f"  starts: {rep['n']} ({', '.join(rep['names'])}), best {rep['best']}; optima "
        f"{rep['spread_rel']:.1e} apart (relative); {rep['iterations_total']} iterations in all"
    )


def show_dispatch(
    d: Any, json_path: Path | None, csv_path: Path | None, verbose: bool, wide: bool = False
) -> None:
    """The tables and notes of a dispatch on stdout, its files; a failure on stderr, exit 1
    (``wide``: each table whole, however wide)."""
    from windcli.cli import render
    from windcli.core.io import write_json_atomic, write_text_atomic

    result = d.result
    if verbose and result.history:
        render.show(render.iteration_table(result.history), wide)
    if not result.success:
        render.err.print(render.failure_report(result), soft_wrap=True)
        if json_path is not None:
            write_json_atomic(json_path, d.to_dict())
        sys.exit(1)
    render.out.print(render.dispatch_table(result, d.deload_search))
    buses = render.bus_limits_table(result)
    if buses is not None:
        render.out.print(buses)
    render.out.print(render.dispatch_summary(result))
    if starts_note(result):
        render.out.print(starts_note(result), highlight=False)
    render.out.print(render.verdict_line(result))
    if d.deload_search is not None:
        render.out.print(render.deload_search_note(d.deload_search), soft_wrap=True)
    if d.start_stop is not None:
        render.out.print(render.start_stop_note(d.start_stop), soft_wrap=True)
    if d.setpoints is not None:
        render.show(render.setpoints_table(result.turbine_names, d.setpoints), wide)
    if d.shunt_plan is not None:
        render.show(render.shunt_table(d.shunt_plan), wide)
    if json_path is not None:
        write_json_atomic(json_path, d.to_dict())
    if csv_path is not None:
        write_text_atomic(csv_path, setpoints_csv(result))


def setpoints_csv(r: object) -> str:
    """Per-turbine set-points as CSV text (RFC 4180 quoting: names may hold commas or quotes).

    The park's verdict (request_met, shortfalls) is repeated on every row, so that the file stays
    one rectangular table."""
    import math

    from windcli.dispatch.result import DispatchResult
    from windcli.studies.runner import to_csv

    assert isinstance(r, DispatchResult)
    marks, running = r.binding(), r.is_running
    quantities = {  # per turbine, in column order
        "p_mw": r.p_mw,
        "q_mvar": r.q_mvar,
        "v_pu": r.v_pu,
        "p_min_mw": r.p_min_mw,
        "p_max_mw": r.p_max_mw,
        "q_min_mvar": r.q_min_mvar,
        "q_max_mvar": r.q_max_mvar,
    }
    # the shortfall in Q is empty where no Q is asked (a voltage set-point)
    q_shortfall = r.shortfall_q_mvar if math.isfinite(r.shortfall_q_mvar) or not r.success else ""
    verdict = {
        "request_met": str(r.request_met).lower(),
        "shortfall_p_mw": float(r.shortfall_p_mw),
        "shortfall_q_mvar": q_shortfall,
    }
    rows = [
        {
            "name": name,
            "bus": r.turbine_buses[i],
            "running": str(bool(running[i])).lower(),
            **{column: float(values[i]) for column, values in quantities.items()},
            "binding": marks[i],
            **verdict,
        }
        for i, name in enumerate(r.turbine_names)
    ]
    return to_csv(rows)

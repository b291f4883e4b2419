"""``windcli series``: parse, call :func:`windcli.sweep.synthetic.generate_series`, write."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from windcli.cli.options import (
    FINITE,
    MAX_ROWS,
    OUTPUT_FILE,
    Count,
    Finite,
    finite_float,
    park_option,
    request_float,
)
from windcli.sweep.synthetic import (
    AR1_10MIN,
    MEAN_WIND_MS,
    START,
    STEP_S,
    TURBINE_CORRELATION,
    WEIBULL_K,
    YEAR_STEPS,
)


@click.command()
@click.option(
    "-o",
    "--output",
    type=OUTPUT_FILE,
    required=True,
    help="The series CSV to write (whole or not at all), for windcli sweep --series.",
)
@park_option()
@click.option(
    "--steps",
    type=Count(1, MAX_ROWS),
    default=None,
    help=f"Number of steps. Default: a year of 10-minute steps ({YEAR_STEPS}).",
)
@click.option(
    "--days",
    type=Finite(min=0, min_open=True, max=MAX_ROWS / 144),
    default=None,
    help="Length in days instead of --steps (a whole number of steps of --step-s).",
)
@click.option(
    "--step-s",
    type=Count(min=1, max=7 * 86_400),
    default=STEP_S,
    show_default=True,
    help="Step length [s]; the winds are the same process sampled every step.",
)
@click.option(
    "--start",
    default=START,
    show_default=True,
    metavar="ISO",
    help="Time of the first step, an ISO 8601 date-time (the time column; daily windows "
    "follow its clock).",
)
@click.option("--seed", type=Count(0, 2**32 - 1), default=1, show_default=True, help="Random seed.")
@click.option(
    "--measured",
    type=click.Choice(["pywake"]),
    default=None,
    help="Measured winds instead of the synthetic ones: pywake = the year of 10-minute mean "
    "wind speeds PyWake ships (52,559 steps, py_wake/examples/data/time_series.npz; the "
    "default --steps is the whole record). The curtailment, set-point and Q options apply.",
)
@click.option(
    "--weibull-k",
    type=FINITE,
    default=WEIBULL_K,
    show_default=True,
    callback=finite_float,
    help="Weibull shape k of the winds [-] (2: Rayleigh, IEC 61400-1).",
)
@click.option(
    "--mean-wind",
    "mean_wind_ms",
    type=FINITE,
    default=MEAN_WIND_MS,
    show_default=True,
    callback=finite_float,
    help="Mean wind at hub height [m/s] (8.5: IEC 61400-1 class II); the Weibull scale is "
    "mean / Gamma(1 + 1/k).",
)
@click.option(
    "--ar1",
    type=FINITE,
    default=AR1_10MIN,
    show_default=True,
    callback=finite_float,
    help="Lag-one autocorrelation of 10-minute mean winds [-] (0.973 = 0.85 per hour, HOMER's "
    "default); another --step-s gets ar1^(step_s/600).",
)
@click.option(
    "--per-turbine",
    is_flag=True,
    help="One wind_ms:NAME column per turbine of the park (default: one wind_ms column).",
)
@click.option(
    "--turbine-correlation",
    type=FINITE,
    default=TURBINE_CORRELATION,
    show_default=True,
    callback=finite_float,
    help="With --per-turbine: the correlation of two turbines' winds [-].",
)
@click.option(
    "--curtail",
    multiple=True,
    metavar="HH-HH:LEVEL",
    help="A daily curtailment window as a P limit: 10-16:2.0 (2.0 MW from 10:00 to 16:00), "
    "22-6:50% (50 % of the installed power over midnight). Repeatable.",
)
@click.option(
    "--curtail-rate",
    "curtail_rate_per_day",
    type=FINITE,
    default=0.0,
    show_default=True,
    callback=finite_float,
    help="Random curtailment windows per day [1/day] (Poisson starts, seeded).",
)
@click.option(
    "--curtail-hours",
    type=FINITE,
    default=2.0,
    show_default=True,
    callback=finite_float,
    help="Length of each random window [h].",
)
@click.option(
    "--curtail-level",
    default="50%",
    show_default=True,
    metavar="LEVEL",
    help="P limit of the random windows: MW (1.5) or % of the installed power (50%).",
)
@click.option(
    "--p-request",
    "p_request_mw",
    type=FINITE,
    default=None,
    callback=request_float,
    help="A fixed P set-point column p_request_mw [MW]. Without a set-point the file has only "
    "the limit p_limit_mw (the installed power outside the windows).",
)
@click.option(
    "--p-request-share",
    type=FINITE,
    default=None,
    callback=finite_float,
    help="A P set-point of this share of the park's available power Po at the winds [-].",
)
@click.option(
    "--q-request",
    "q_request_mvar",
    type=FINITE,
    default=None,
    callback=request_float,
    help="A fixed Q requirement [MVAr]. Default 0.",
)
@click.option(
    "--q-fraction",
    type=FINITE,
    default=None,
    callback=finite_float,
    help="A Q requirement of this fraction of the expected P, min(Po, limit, set-point) [-] "
    "(0.329: power factor 0.95).",
)
def series(
    output: Path,
    park_path: Path | None,
    steps: int | None,
    days: float | None,
    **options: Any,
) -> None:
    """Write a synthetic, seeded series of winds and requests for windcli sweep --series.

    Winds at hub height: Weibull(k, c) marginal with an AR(1) lag-one autocorrelation, per park
    or per turbine; curtailment windows as a P limit (p_limit_mw); a P set-point when asked; a
    Q requirement. The same options and seed give the same file (docs/scale.md, "A synthetic
    series").
    """
    from windcli.cli import render
    from windcli.cli.params import flags_in_errors
    from windcli.core.io import check_outputs
    from windcli.network.park import load_park, paper_park_path
    from windcli.sweep.synthetic import generate_series, spec_from_options, write_series_csv

    if steps is not None and days is not None:
        raise click.UsageError("give --steps or --days, not both")
    if days is not None:
        n = days * 86_400.0 / options["step_s"]
        if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
            raise click.BadParameter(
                f"{days:g} days is not a whole number of {options['step_s']} s steps",
                param_hint="--days",
            )
        steps = round(n)
    check_outputs(
        files={"-o/--output": output},
        inputs={"--park": park_path if park_path is not None else paper_park_path()},
    )
    with flags_in_errors("series"):
        park = load_park(park_path)
        result = generate_series(park, spec_from_options(steps=steps, **options))
        write_series_csv(result, output)
    render.out.print(_summary(output, result), soft_wrap=True)


def _summary(output: Path, s: Any) -> str:
    spec = s.spec
    wind = s.wind_ms
    parts = [
        f"{output}: {s.n_step} steps of {spec.step_s} s from {spec.start} (seed {spec.seed}), "
        f"{len(s.wind_columns)} wind column(s), mean {wind.mean():.2f} m/s"
    ]
    if s.p_limit_mw is not None:
        parts.append(
            f"p_limit_mw below the installed {s.installed_mw:g} MW at {int(s.curtailed.sum())} "
            f"steps ({100.0 * s.curtailed.mean():.1f} %)"
        )
    if s.p_request_mw is not None:
        parts.append(f"p_request_mw mean {s.p_request_mw.mean():.4f} MW")
    parts.append(f"q_request_mvar mean {s.q_request_mvar.mean():.4f} MVAr")
    return "; ".join(parts)

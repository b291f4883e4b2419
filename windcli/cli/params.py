"""The one place where command-line flags meet the library's Python parameters.

The library (windcli.api, windcli.sweep, windcli.dispatch.options, windcli.resource, ...) names
its Python parameters in its errors (``workers = 0: expected ...``, ``give case or weights, not
both``); the commands say the flag the user typed (``--workers``, ``give --case or --weights,
not both``). :func:`flags_in_errors` (around a command's call into the library) and the entry
point's error handler (windcli/cli/__init__.py) word every library error with these flags.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager

import click

from windcli.core.errors import InputError, ParameterError

#: windcli.api's parameters (dispatch, sweep) -> command-line flag, the same in every command
PARAMETER_FLAGS = {
    "park": "--park",
    "ratings": "--ratings",
    "certify": "--certify",
    "starts": "--starts",
    "losses": "--losses",
    "series": "--series",
    "case": "--case",
    "weights": "--weights",
    "solver": "--solver",
    "qp_solver": "--qp-solver",
    "tol": "--tol",
    "max_iter": "--max-iter",
    "time_limit_s": "--time-limit",
    "met_tol_mw": "--met-tol-mw",
    "met_tol_mvar": "--met-tol-mvar",
    "out_dir": "--out",
    "workers": "--workers",
    "scheduler": "--scheduler",
    "resume": "--resume",
    "chunk_steps": "--chunk-steps",
    "warm_start": "--warm-start",
    "batch": "--batch/--no-batch",
    "p_request_mw": "--p-request",
    "q_request_mvar": "--q-request",
    "p_limit_mw": "--p-limit",
    "objective": "--objective",
    "available_mw": "--available",
    "wind_ms": "--wind",
    "wind_direction_deg": "--wind-direction",
    "wake_model": "--wake-model",
    "wake_superposition": "--wake-superposition",
    "wake_expansion": "--wake-expansion",
    "direction_sigma_deg": "--direction-sigma",
    "turbulence_intensity": "--turbulence-intensity",
    "setpoints": "--setpoints",
    "shunts": "--shunts",
    "deload_search": "--deload-search",
    "allow_stop": "--allow-stop",
    "min_running": "--min-running",
    "exact_up_to": "--exact-up-to",
    "q_capability": "--q-capability",
    "reserve_mw": "--reserve-mw",
    "pf": "--pf",
    "pf_sense": "--pf-sense",
    "v_set_pu": "--v-set",
    "droop": "--droop",
    "droop_q_ref_mvar": "--droop-q-ref",
    "mode_hold": "--mode-hold",
    "met_tol_v_pu": "--met-tol-v",
}

#: the parameters of the library functions behind the other commands (turbine, park wake,
#: park wake-sweep) -> flag; with PARAMETER_FLAGS, the whole map (:data:`FLAGS`)
LIBRARY_FLAGS = {
    "router": "--router",  # park import / generate --layout (windcli/network/routing.py)
    "meshed": "--meshed",
    "turbine_model": "--turbine-model",
    "wind_speed_ms": "--wind",
    "v_pu": "--v",
    "p_set_mw": "--p-set",
}

#: every library parameter -> its flag
FLAGS = {**PARAMETER_FLAGS, **LIBRARY_FLAGS}

#: a command's own parameters (those of the library function behind it), and where a command
#: spells a parameter otherwise (compare takes a list of QP solvers)
COMMAND_FLAGS: dict[str, dict[str, str]] = {
    "compare": {"qp_solver": "--qp-solvers"},
    "capability": {
        "v_grid_pu": "--v-grid",
        "p_mw": "--p",
        "n_points": "--points",
        "grid_code": "--grid-code",
    },
    "series": {  # windcli.sweep.synthetic.SeriesSpec
        "steps": "--steps",
        "step_s": "--step-s",
        "start": "--start",
        "seed": "--seed",
        "weibull_k": "--weibull-k",
        "mean_wind_ms": "--mean-wind",
        "ar1": "--ar1",
        "per_turbine": "--per-turbine",
        "turbine_correlation": "--turbine-correlation",
        "curtail": "--curtail",
        "curtail_rate_per_day": "--curtail-rate",
        "curtail_hours": "--curtail-hours",
        "curtail_level": "--curtail-level",
        "p_request_share": "--p-request-share",
        "q_fraction": "--q-fraction",
        "measured": "--measured",
    },
    "simulate": {  # windcli.dynamics.simulate.simulate
        "t_end_s": "--t-end",
        "step_s": "--step",
        "model": "--dfig",
        "requests": "--request-at",
        "trips": "--trip",
        "ramp_limit_pct_per_min": "--ramp-limit",
        "wind_file": "--wind-file",
    },
}

#: a verdict's suggestion (windcli.dispatch.verdict.SUGGESTIONS) -> the flag that runs it
SUGGESTION_FLAGS = {"deload_search": "--deload-search", "allow_stop": "--allow-stop"}

#: how an error's source joins several parameters ("available_mw/wind_ms", "feeders x per_feeder")
_JOINS = re.compile(r"(/|, | x )")


def flags_of(command: str | None = None) -> dict[str, str]:
    """Parameter -> flag for ``command`` (a command name such as ``"compare"``, or a command
    path such as ``"turbine capability"``: its group's entries, then its own)."""
    words = (command or "").split()
    if words[:1] == ["study"]:  # a study file's keys are what its user typed, not our flags
        return {}
    flags = dict(FLAGS)
    for k in range(1, len(words) + 1):
        flags.update(COMMAND_FLAGS.get(" ".join(words[:k]), {}))
    return flags


def command_of(args: Sequence[str]) -> str:
    """The command path of a command line's arguments (``["turbine", "capability", "--v",
    "1"]``: ``"turbine capability"``): its words before the first option."""
    words = []
    for a in args:
        if a.startswith("-"):
            break
        words.append(a)
    return " ".join(words[:2])


def flagged_source(source: str, flags: Mapping[str, str]) -> str | None:
    """``source`` with its parameters as flags, when it names only parameters (one, or several
    joined by ``/``, ``, `` or `` x ``); None otherwise (a file, a row, a solver)."""
    parts = _JOINS.split(source)
    names = parts[::2]
    if not all(p in flags for p in names):
        return None
    return "".join(flags[p] if i % 2 == 0 else p for i, p in enumerate(parts))


def with_flags(exc: InputError, flags: Mapping[str, str] = FLAGS) -> InputError | None:
    """The library error ``exc`` worded with flags (None: it names no parameter)."""
    source = flagged_source(exc.source, flags)
    if source is None:
        return None
    return InputError(source, exc.field, exc.value, exc.expected)


@contextmanager
def flags_in_errors(command: str | None = None) -> Iterator[None]:
    """Re-raise a library error that names Python parameters with the flags of ``command``:

    - :class:`~windcli.core.errors.ParameterError` (parameters that do not go together): a click
      usage error, worded with the flags;
    - an option the chosen solver cannot honour: a usage error naming the flag and the solvers
      that can; a solver option's bad value: a bad parameter naming the flag;
    - any other :class:`~windcli.core.errors.InputError` naming a parameter: the same error
      naming the flag.
    """
    from windcli.dispatch.solvers import OptionRefused, solvers_taking

    flags = flags_of(command)
    try:
        yield
    except ParameterError as exc:
        raise click.UsageError(exc.worded(flags)) from None
    except OptionRefused as exc:
        able = ", ".join(solvers_taking(exc.option)) or "none"
        raise click.UsageError(
            f"{flags.get(exc.option) or exc.option}: {flags['solver']} {exc.solver} cannot "
            f"honour it (solvers that can: {able})"
        ) from None
    except InputError as exc:
        if exc.source.startswith("solver ") and exc.field in flags:
            raise click.BadParameter(
                f"{exc.value!s}: expected {exc.expected}", param_hint=flags[exc.field]
            ) from None
        flagged = with_flags(exc, flags)
        if flagged is None:
            raise
        raise flagged from None

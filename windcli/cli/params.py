"""The one place where command-line flags meet the library's Python parameters.

The library (windcli.api, windcli.sweep) names its Python parameters in its errors
(``workers = 0: expected ...``); the commands say the flag the user typed (``--workers``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from windcli.core.errors import InputError

#: Python parameter -> command-line flag
PARAMETER_FLAGS = {
    "park": "--park",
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
    "available_mw": "--available",
    "wind_ms": "--wind",
}

#: a verdict's suggestion (windcli.dispatch.verdict.SUGGESTIONS) -> the flag that runs it
SUGGESTION_FLAGS = {"deload_search": "--deload-search"}


@contextmanager
def flags_in_errors() -> Iterator[None]:
    """Re-raise a library InputError that names a Python parameter with the flag instead."""
    try:
        yield
    except InputError as exc:
        flag = PARAMETER_FLAGS.get(exc.source)
        if flag is None:
            raise
        raise InputError(flag, exc.field, exc.value, exc.expected) from None

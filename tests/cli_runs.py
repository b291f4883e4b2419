"""Running ``windcli`` as a user does, for the tests of several folders: through the entry
point (main, which words library errors with the flags), failing the test on a traceback."""

from __future__ import annotations

from collections.abc import Sequence

import click
import pytest
from click.testing import CliRunner, Result

from windcli.cli import main


@click.command(
    context_settings={"ignore_unknown_options": True, "help_option_names": []},
    add_help_option=False,
)
@click.argument("args", nargs=-1, type=click.UNPROCESSED)
def entry(args: tuple[str, ...]) -> None:
    """``windcli ARGS`` through the entry point, for CliRunner."""
    main(list(args))


def run(args: Sequence[str]) -> Result:
    """``windcli ARGS``; fails the test on a traceback (any exception but SystemExit)."""
    result = CliRunner().invoke(entry, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        import traceback

        trace = "".join(traceback.format_exception(*result.exc_info))  # type: ignore[misc]
        pytest.fail(f"windcli {' '.join(args)}: traceback\n{trace}")
    return result


def assert_bad_input(result: Result, *needles: str) -> None:
    """Exit status 2, one line on stderr starting 'error:', naming each needle."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error:"), result.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])

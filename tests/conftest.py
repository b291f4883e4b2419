"""Test-wide settings.

Hypothesis runs derandomized by default (the same examples on every run and machine), so that CI
is reproducible and a red run can be replayed; set ``WINDCLI_HYPOTHESIS=explore`` to draw new
examples (what found the cases now pinned as regressions in the tests and tests/data/fuzz).

Tests marked ``slow`` (the longest runs) are deselected locally and run in CI: they run when the
environment sets ``CI`` (as CI runners do), with ``--runslow``, or when ``-m`` names the marker
(``-m slow`` runs only them), or when a test is named by its node id
(``tests/sweep/test_sweep.py::test_killed_sweep_resumes``).
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("default", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("WINDCLI_HYPOTHESIS", "default"))


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--runslow",
        action="store_true",
        default=False,
        help="also run the tests marked slow (CI, with CI set, runs them always)",
    )


def _run_slow(config: pytest.Config) -> bool:
    return (
        os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")
        or bool(config.getoption("--runslow"))
        or "slow" in (config.getoption("markexpr") or "")
    )


def _named(item: pytest.Item, config: pytest.Config) -> bool:
    """The test was asked for by its node id (``tests/test_x.py::test_y``): it runs."""
    for arg in config.args:
        path, sep, rest = arg.partition("::")
        if not sep or "::" not in item.nodeid:
            continue
        same_file = (config.invocation_params.dir / path).resolve() == item.path.resolve()
        if same_file and item.nodeid.split("::", 1)[1].startswith(rest):
            return True
    return False


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if _run_slow(config):
        return
    slow = [i for i in items if i.get_closest_marker("slow") is not None and not _named(i, config)]
    if slow:
        config.hook.pytest_deselected(items=slow)
        keep = {id(i) for i in slow}
        items[:] = [i for i in items if id(i) not in keep]

"""Start-up of ``windcli dispatch`` (issue 9, item 7; issue 18): the lazy click group and the
lazy solver back-ends, and the turbine constants computed once.

The whole-process time is a figure, not a test (benchmarks/bench_startup.py; under 1 s for
``windcli dispatch`` with ordinary imports is enough, issue 18); what is tested is what keeps it
there: the commands and the solver back-ends are imported when used, so no cvxpy, pandas or
matplotlib on the IPM path (each costs 0.2-1 s to import), no scipy.optimize (it was imported only
to find the Cp maximum), and Cp max / lambda_opt as constants of the closed form rather than a
search on each new process.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from windcli.turbine import aero

#: modules that the IPM dispatch must not import: the other solvers' back-ends (lazy), the
#: plotting and table libraries of the other commands, and scipy.optimize
HEAVY = (
    "cvxpy",
    "pandas",
    "matplotlib",
    "scipy.optimize",
    "casadi",
    "qpsolvers",
    "clarabel",
)

PROBE = """
import json, sys
from windcli.cli import main
try:
    main({argv!r})
except SystemExit as exc:
    code = exc.code
else:
    code = 0
print(json.dumps({{"code": code, "loaded": [m for m in {heavy!r} if m in sys.modules]}}),
      file=sys.stderr)
"""


def _loaded(argv: list[str]) -> dict[str, object]:
    done = subprocess.run(
        [sys.executable, "-c", PROBE.format(argv=argv, heavy=HEAVY)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    last = done.stderr.strip().splitlines()[-1]
    out: dict[str, object] = json.loads(last)
    return out


@pytest.mark.parametrize(
    "argv",
    [
        ["dispatch"],
        ["dispatch", "--case", "b", "--json", "{tmp}/r.json", "--csv", "{tmp}/r.csv"],
        ["dispatch", "--help"],
        ["--help"],
    ],
)
def test_the_ipm_dispatch_imports_nothing_heavy(argv: list[str], tmp_path: object) -> None:
    argv = [a.format(tmp=tmp_path) for a in argv]
    probe = _loaded(argv)
    assert probe["code"] == 0
    assert probe["loaded"] == [], f"windcli {' '.join(argv)} imported {probe['loaded']}"


def test_the_probe_sees_an_import() -> None:
    """The probe can fail: the relaxation imports Clarabel, and the probe reports it."""
    probe = _loaded(["dispatch", "--solver", "socp", "--case", "b"])
    assert probe["code"] == 0
    assert "clarabel" in probe["loaded"]


def test_cp_max_closed_form_is_the_maximum() -> None:
    """lambda_opt and Cp max are module constants of the closed form (aero.py): the derivative
    of Cp(lambda, 0) vanishes there and no point of a fine grid is above it."""
    lam = aero.lambda_opt()
    assert lam == aero._LAMBDA_OPT and aero.cp_max() == aero._CP_MAX  # constants, not a search
    h = 1e-5
    slope = (aero.power_coefficient(lam + h, 0.0) - aero.power_coefficient(lam - h, 0.0)) / (2 * h)
    # central difference of a smooth function of size 0.4: round-off ~1e-16/1e-5 = 1e-11, the
    # truncation error h^2 Cp''' / 6 ~ 1e-11; a lambda off by 1e-6 would give a slope of ~1e-8
    assert abs(float(slope)) < 1e-9
    grid = np.linspace(2.0, 15.0, 200_001)
    assert float(np.max(aero.power_coefficient(grid, 0.0))) <= aero.cp_max()
    # the printed values (sec. II-C and docs/turbine.md)
    assert aero.cp_max() == pytest.approx(0.43821, abs=5e-6)
    assert lam == pytest.approx(6.3250, abs=5e-5)


def test_the_consoles_print_names_as_they_are() -> None:
    """render's consoles neither read markup nor replace emoji codes (so rich's emoji table is
    never loaded): a name such as "T:x: [/bold]" is printed as it is."""
    from windcli.cli import render

    console = render._console()
    with console.capture() as captured:
        console.print("T:x: :smile: [/bold]")
    assert captured.get().strip() == "T:x: :smile: [/bold]"


def test_python_dash_m_windcli_is_the_command() -> None:
    """``python -m windcli`` (windcli/__main__.py) runs the same command line as the installed
    script: its version line and a bad option's exit status 2."""
    ok = subprocess.run(
        [sys.executable, "-m", "windcli", "--version"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert ok.returncode == 0 and ok.stdout.startswith("windcli, version"), ok
    bad = subprocess.run(
        [sys.executable, "-m", "windcli", "dispatch", "--p-request", "x"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr, bad

"""Start-up cost and shipped resources."""

from __future__ import annotations

import subprocess
import sys

from windcli.network.park import paper_park_path
from windcli.studies.runner import study_names


def test_help_imports_no_heavy_library() -> None:
    """`windcli --help` must stay fast: the CLI group imports only click (no numpy, scipy,
    cvxpy, pandas, matplotlib, rich)."""
    code = (
        "import sys\n"
        "from windcli.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('numpy', 'scipy', 'cvxpy', 'pandas', 'matplotlib', 'rich')"
        " if m in sys.modules]\n"
        "print('HEAVY=' + ','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "HEAVY="


def test_resources_are_shipped() -> None:
    """The paper park and the study files are package resources (found however installed)."""
    assert paper_park_path().is_file()
    assert "table2" in study_names()

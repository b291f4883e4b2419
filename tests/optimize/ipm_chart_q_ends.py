"""The chart's Q ends with the machine capability and branch ratings, solved cold (docs/ipm.md,
"Rating rows with the machine capability", the variable scaling's measurements): a
reproduction, not a test.

The derated 2 x 4 park of tests/dispatch/test_ratings_bind.py, the rows of the 9 branches the
chart holds (F1Z1 and the eight turbine transformers), P_d 4.3, 4.5 and 4.7 MW, the largest
and the least Q_d, at 0.95, 1.0 and 1.05 pu: 18 solves from the problem's own initial point.

    python tests/optimize/ipm_chart_q_ends.py [--scaled]

(from the repository root, PYTHONPATH=. OPENBLAS_NUM_THREADS=1; ``--scaled`` as in
tests/optimize/ipm_machine_ratings.py).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.optimize.ipm_machine_ratings import rated_park_from_args
from windcli.capability.chart import build_chart_model
from windcli.capability.machine import machine_arrays
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.serial import solve_ipm

HELD = ["F1Z1"] + [f"F{f}Xt{i}" for f in (1, 2) for i in (1, 2, 3, 4)]


def main() -> None:
    park, avail = rated_park_from_args(__doc__ or "")
    held = [park.branch_names.index(name) for name in HELD]
    machine = machine_arrays(park, avail)
    ok = n = its = 0
    t = time.perf_counter()
    for v in (0.95, 1.0, 1.05):
        model = build_chart_model(park, avail, v, "machine", machine).holding(held)
        for p_mw in (4.3, 4.5, 4.7):
            for sense, end in ((-1.0, "largest Q"), (1.0, "least Q")):
                res = solve_ipm(model.problem("q", sense, p_mw / park.s_mva), IPMOptions())
                n += 1
                ok += res.status.success
                its += res.iterations
                print(
                    f"{v:4.2f} pu {p_mw:4.2f} MW {end:9s} {res.status!s:18s} {res.iterations:4d} it"
                )
    print(f"optimal {ok} of {n}; {its} iterations; {time.perf_counter() - t:.0f} s")


if __name__ == "__main__":
    main()

"""The single machine dispatch with branch ratings (docs/ipm.md, "Rating rows with the machine
capability", the variable scaling's measurements): a reproduction, not a test.

The derated 2 x 4 park of tests/dispatch/test_ratings_bind.py (F1Z1 rated 2.3 MVA, every
turbine 0.66 MW available), ``solve_dispatch_machine`` (the machine capability's six
inequalities per turbine, the rating rows held by constraint generation), case b, objective
"paper", 30 requests: P 3.0, 3.6, 4.0, 4.4, 4.8, 5.28 MW x Q -2, -1, 0, 1, 2 MVAr.

    python tests/optimize/ipm_machine_ratings.py            # the rows as the dispatch builds them
    python tests/optimize/ipm_machine_ratings.py --scaled   # with their loadings' scales declared

(from the repository root, PYTHONPATH=. OPENBLAS_NUM_THREADS=1). ``--scaled`` makes every
:class:`RatingConstraints` of the run declare its scales (``scaled=True``), which no builder
asks for (windcli/dispatch/variants/ratings.py, "Declared scales"). Prints each request's
status, the iterations of all its solves and whether it ended holding rows; then the counts.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.dispatch.test_ratings_bind import _avail, _park
from windcli.capability.machine import solve_dispatch_machine
from windcli.dispatch.problem import Request, Weights
from windcli.dispatch.variants.ratings import RatingConstraints

P_MW = (3.0, 3.6, 4.0, 4.4, 4.8, 5.28)
Q_MVAR = (-2.0, -1.0, 0.0, 1.0, 2.0)


def _declare_scales() -> None:
    """Every RatingConstraints built from here on declares its scales (this script only)."""
    init = RatingConstraints.__init__

    def scaled_init(
        self: RatingConstraints,
        base: Any,
        branches: Any = None,
        form: str | None = None,
        scaled: bool = False,
    ) -> None:
        init(self, base, branches, form, True)

    RatingConstraints.__init__ = scaled_init  # type: ignore[method-assign]


def rated_park_from_args(doc: str) -> tuple[Any, Any]:
    """The derated park and its availability, after ``--scaled`` (this script's and
    ipm_chart_q_ends.py's one option) made the rows declare their scales where given."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--scaled", action="store_true", help="the rows declare j's scales")
    if ap.parse_args().scaled:
        _declare_scales()
    park = _park()
    return park, _avail(park)


def main() -> None:
    park, avail = rated_park_from_args(__doc__ or "")
    ok = rated = rated_ok = its = 0
    t = time.perf_counter()
    for p, q in itertools.product(P_MW, Q_MVAR):
        r = solve_dispatch_machine(park, Request(p, q), Weights.case("b"), avail, objective="paper")
        info = r.extra.get("ratings", {})
        held = bool(info.get("rows_for"))
        ok += bool(r.success)
        its += r.iterations
        rated += held
        rated_ok += held and bool(r.success)
        print(f"{p:5.2f} {q:5.1f} {r.status!s:18s} {r.iterations:4d} it  rows held: {held}")
    n = len(P_MW) * len(Q_MVAR)
    print(
        f"optimal {ok} of {n}; holding rows {rated_ok} of {rated}; {its} iterations; "
        f"{time.perf_counter() - t:.0f} s"
    )


if __name__ == "__main__":
    main()

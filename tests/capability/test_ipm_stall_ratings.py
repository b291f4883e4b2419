"""The IPM on the machine capability with branch rating rows (docs/ipm.md, "Rating rows with
the machine capability"; docs/capability.md, "Not done"): the PCC chart's largest-P_d range
solve at 0.95 pu on the derated 2 x 4 park of tests/dispatch/test_ratings_bind.py, with the
machine capability's six inequalities per turbine and the rating rows of every rated branch.

IPOPT solves it in 13 iterations. With the rows in the form the chart gives them
(windcli/dispatch/variants/ratings.py, ``rating_form``: the variable j with its equality) our IPM
ended at the iteration limit (150 iterations at P_d 4.583 MW against IPOPT's 4.842 MW), a strict
expected failure until the method was mended: the dual regularisation delta_c = 1e-9 set its steps
(they missed their own linearisation by 9.5 % of c at the first iteration, by 35-87 % from the
sixth), and an inertia-corrected iteration whose step misses it is now redone with delta_c lowered
(windcli/optimize/ipm/rules.py, ``step_misses_linearisation``): 10 iterations, at IPOPT's P_d. With
the rows as inequalities it is solved (14 iterations, at IPOPT's P_d), but that form was measured
worse on the chart's Q ends and on the single machine dispatch, so it is not the chart's
(ratings.py, "Two forms"); it is held here as a plain test, and both forms are held to the same
answer and the same binding limits where both solve (1.0 pu). With the loadings' scales declared to
the IPM (``RatedDispatchProblem(..., scaled=True)``; docs/ipm.md, "Variable scaling") the chart's
form is solved too (10 iterations, at IPOPT's P_d): a plain test, though the chart does not declare
them (the single machine dispatch did worse with them). Last, the single machine dispatch on that
park at 4.4 MW / -2.0 MVAr, optimal since a transformer's two ends carry one row.
tests/optimize/ipm_stall_ratings.py reproduces all 12 range solves of the chart."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from tests.dispatch.test_ratings_bind import RATED, _avail, _park
from windcli.capability.chart import ChartModel, active_limits, build_chart_model
from windcli.capability.machine import machine_arrays
from windcli.core.status import SolverStatus
from windcli.dispatch.variants.ratings import RatedDispatchProblem, rated_branches
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.serial import solve_ipm
from windcli.optimize.scaling import declared_scale

V_GRID_PU = 0.95

#: relative agreement with IPOPT's objective asked of an optimal answer: both stop at 1e-10
#: (IPOPT's tol, our scaled measures); the chart's other ends agree to ~1e-9 relative
REL_TOL = 1e-6
#: the two forms' ends and marginals at 1.0 pu: both stop at 1e-10 (scaled) on one optimum
#: (measured 1e-10 relative on P_d, 4e-10 on the marginals)
FORMS_RTOL = 1e-6


def _model(v_grid_pu: float, form: str | None = None, scaled: bool = False) -> ChartModel:
    """The chart's model holding every rated branch, with the rows in ``form`` (None: the
    chart's own, ``ChartModel.holding``), their loadings' scales declared where ``scaled``."""
    park = _park()
    avail = _avail(park)
    rated = [int(k) for k in rated_branches(park)]
    free = build_chart_model(park, avail, v_grid_pu, "machine", machine_arrays(park, avail))
    model = free.holding(rated)
    if form is not None:
        base = RatedDispatchProblem(free.network, np.array(rated), form, scaled)
        model = dataclasses.replace(model, base=base)
    return model


def _against_ipopt(model: ChartModel) -> None:
    pytest.importorskip("casadi")
    from windcli.capability.chart_ipopt import ChartIpopt

    ref = ChartIpopt(model, target="p").solve(0.0, -1.0)
    assert ref.status.success, ref.return_status
    ref_pd = float(ref.x[model.base.layout.pd])
    res = solve_ipm(model.problem("p", -1.0), IPMOptions())
    assert res.status.success, res.message
    assert np.isclose(-res.objective, ref_pd, rtol=REL_TOL, atol=0.0)


def test_the_largest_pd_with_machine_and_ratings_matches_ipopt() -> None:
    _against_ipopt(_model(V_GRID_PU))


def test_without_the_lowered_delta_c_the_largest_pd_stalls() -> None:
    """The same solve with delta_c fixed at 1e-9 (``lower_delta_c=False``, the method before)
    still ends at the iteration limit: the mend above is the lowered delta_c, not another
    change of the method's path."""
    res = solve_ipm(_model(V_GRID_PU).problem("p", -1.0), IPMOptions(lower_delta_c=False))
    assert res.status is SolverStatus.ITERATION_LIMIT
    assert res.stats["delta_c"] == IPMOptions().delta_c


def test_the_largest_pd_with_the_loadings_scales_declared_matches_ipopt() -> None:
    """The chart's form of the rows with j's scales declared: the method runs in d j
    (docs/ipm.md, "Variable scaling"), its answer in j, at IPOPT's P_d."""
    model = _model(V_GRID_PU, "variable", scaled=True)
    assert declared_scale(model.problem("p", -1.0)) is not None
    _against_ipopt(model)


def test_the_largest_pd_with_the_rows_as_inequalities_matches_ipopt() -> None:
    model = _model(V_GRID_PU, "inequality")
    base = model.base
    assert isinstance(base, RatedDispatchProblem)
    assert (base.n, base.m_ineq) == (model.network.n, base.ratings.n_rows)  # no j, no equality
    _against_ipopt(model)


def _limits(model: ChartModel) -> tuple[float, dict[tuple[str, str], float]]:
    res = solve_ipm(model.problem("p", -1.0), IPMOptions())
    assert res.status.success, res.message
    limits = {(lim.kind, lim.where): lim.marginal for lim in active_limits(model, res)}
    return -res.objective, limits


def test_both_forms_give_the_chart_the_same_end_and_limits() -> None:
    """The largest P_d at 1.0 pu, which both forms solve: the same end, and the same limits
    read from j's bounds or from the inequalities (the rating at F1Z1 at their head, positive;
    the capability's rows after the ratings' in h, read there, in the inequality form)."""
    ends: dict[str, Any] = {form: _limits(_model(1.0, form)) for form in ("variable", "inequality")}
    (pa, la), (pb, lb) = ends["variable"], ends["inequality"]
    assert pa == pytest.approx(pb, rel=FORMS_RTOL)
    assert la.keys() == lb.keys()
    assert la[("rating", RATED)] > 0.0  # a larger rating: a larger P_d
    assert any(kind == "q_max" for kind, _ in la)  # the capability's rows bind too
    for key, marginal in la.items():
        assert lb[key] == pytest.approx(marginal, rel=FORMS_RTOL), key


def test_the_machine_dispatch_absorbing_2_mvar_at_4_4_mw_is_optimal(tmp_path: Any) -> None:
    """``windcli dispatch --q-capability machine`` at 4.4 MW / -2.0 MVAr on this park: the
    rows of F1Z1 and four turbine transformers held (constraint generation, two solves), and
    optimal (measured 221 iterations: 97 without rows, 124 with them; it ended at the iteration
    limit, 247, while a transformer's two ends were two rows). In a process of its own, as the
    command runs (that a solve no longer depends on the solves before it in one process is
    tests/optimize/test_serial_ldl_history.py's)."""
    import json
    import subprocess
    import sys

    from tests.dispatch.test_ratings_bind import rated_park_file

    park = rated_park_file(tmp_path)
    out = tmp_path / "d.json"
    args = ["dispatch", "--park", str(park), "--available", "0.66", "--case", "b"]
    args += ["--p-request", "4.4", "--q-request", "-2.0", "--q-capability", "machine"]
    code = "import sys\nfrom windcli.cli import main\nmain(sys.argv[1:])\n"
    done = subprocess.run(
        [sys.executable, "-c", code, *args, "--json", str(out)],
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    data = json.loads(out.read_text(encoding="utf-8"))
    assert data["status"] == "optimal", data["message"]
    assert data["ratings"]["rows_for"][0] == RATED
    binding = [(lim["where"], lim["marginal"]) for lim in data["ratings_binding"]]
    assert [where for where, _ in binding] == [RATED] and binding[0][1] > 0.0

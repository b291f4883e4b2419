"""The sweep's least-loss passes in batches (windcli/dispatch/batch_least_loss.py) against the
same steps solved alone (the single dispatch's code path, held to ``windcli dispatch --json``
by tests/sweep/test_sweep.py), on the 74-turbine ROWP where eq. (1)'s optimum burns losses at
most steps (case b's p3 weighs line losses squared, not the park's losses)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from windcli.dispatch.problem import Request, Weights
from windcli.network.park import load_park
from windcli.resource.availability import resolve_availability
from windcli.sweep.engine import StepSolver, SweepSettings

ROOT = Path(__file__).resolve().parents[2]
#: set-points of the batch against one by one: the promise's 1e-6 MW / MVAr (the batch rounds
#: differently from the serial IPM; measured 4.3e-10 MW on 60 ROWP steps of bench_sweep.py)
SET_TOL = 1e-6
#: losses and loss excesses [kW]: both least-loss solves stop at tol 1e-10 of their scaled KKT
#: measures (the least losses: measured 5.5e-8 kW apart on the same 60 steps); ``removed_kw``
#: also holds eq. (1)'s optimum's losses, batched against serial: measured 1.0e-5 kW apart
#: here (1e-9 of ~1e4 kW; eq. (1) does not pin the Q split much closer, docs/scale.md)
LOSS_TOL_KW = 1e-4


def _steps(park, n: int, seed: int) -> tuple[list[Request], list]:
    """Random steps: one wind per turbine around 9-11 m/s, P at 90 % of Po (every fourth at
    110 %: not met, short), Q at 0.2 P."""
    rng = np.random.default_rng(seed)
    requests, avails = [], []
    for k in range(n):
        wind = np.clip(rng.uniform(8.5, 11.5) + rng.normal(0.0, 0.5, park.n_turbine), 4.0, 20.0)
        avail = resolve_availability(park, wind_ms=list(wind))
        p = (1.1 if k % 4 == 3 else 0.9) * float(avail.p_max_mw.sum())
        requests.append(Request(round(p, 4), round(0.2 * p, 4)))
        avails.append(avail)
    return requests, avails


@pytest.fixture(scope="module")
def rowp():
    return load_park(ROOT / "data" / "rowp_regular.toml")


def _off_and_on(rowp, monkeypatch, flag: str) -> dict[bool, tuple[list, Any]]:
    """The batched rows and least-loss counts of the same 8 ROWP steps (``_steps(rowp, 8, 5)``)
    with ``batch_least_loss.<flag>`` False and True."""
    import windcli.dispatch.batch_least_loss as bll

    requests, avails = _steps(rowp, 8, 5)
    rows = {}
    for on in (False, True):
        monkeypatch.setattr(bll, flag, on)
        solver = StepSolver(rowp, Weights.case("b"), SweepSettings())
        rows[on] = (solver.solve_batch(requests, avails), solver.least_loss_counts)
    return rows


def test_burnt_steps_are_replaced_in_the_batch_as_alone(rowp) -> None:
    solver = StepSolver(rowp, Weights.case("b"), SweepSettings())
    assert solver.batches
    requests, avails = _steps(rowp, 6, 3)
    batched = solver.solve_batch(requests, avails)
    counts = solver.least_loss_counts
    # every excess was solved in the batch, and the burnt, met steps were replaced by the
    # batched passes (54 of 60 steps burn on the series of benchmarks/bench_sweep.py); here one
    # step's delivered point needs the restoration phase, which only the serial IPM has, when
    # pass 2 starts cold (measured: 4 replaced, 1 serial); warm from pass 1, 5 and 0
    assert counts.excess == 6, counts
    assert counts.replaced >= 3 and counts.serial <= 1, counts
    held = []
    for k, step in enumerate(batched):
        assert not isinstance(step, str), step
        r = step.result
        alone = solver.solve(requests[k], avails[k], None).result
        assert r.status is alone.status and r.success, (k, r.status, alone.status)
        assert r.request_met is alone.request_met, k
        ex, ex_alone = r.extra["loss_excess"], alone.extra["loss_excess"]
        assert ex.get("held") == ex_alone.get("held"), k  # the same answer kind
        held.append(ex.get("held"))
        np.testing.assert_allclose(r.p_mw, alone.p_mw, rtol=0, atol=SET_TOL)
        np.testing.assert_allclose(r.q_mvar, alone.q_mvar, rtol=0, atol=SET_TOL)
        assert r.losses_kw == pytest.approx(alone.losses_kw, abs=LOSS_TOL_KW)
        for key in ("loss_excess_kw", "least_losses_kw", "removed_kw"):
            if ex_alone.get(key) is not None:
                assert ex[key] == pytest.approx(ex_alone[key], abs=LOSS_TOL_KW), (k, key)
        assert r.verdict.p.outcome == alone.verdict.p.outcome, k
        assert r.verdict.q.outcome == alone.verdict.q.outcome, k
    assert "delivery" in held  # the met, burnt steps' answer: the delivered P and Q's least losses


def test_over_requests_take_the_injections_least_loss_point_in_the_batch() -> None:
    """Below sum Pmin (4.224 MW on a 2 x 4 park at 0.66 MW each) eq. (1) burns losses to come
    down, and the request is over: the answer is the pass-1 point (same injections, least
    losses), judged in the batch as the serial path judges it."""
    from windcli.network.generate import generate_park_doc
    from windcli.network.park import park_from_dict

    park = park_from_dict(generate_park_doc(2, 4, array_kv=66, preset="paper"))
    solver = StepSolver(park, Weights.case("b"), SweepSettings())
    avail = resolve_availability(park, available_mw=[0.66] * park.n_turbine)
    requests = [Request(2.0, 0.0), Request(3.5, 0.0), Request(4.6, 0.0)]
    batched = solver.solve_batch(requests, [avail] * len(requests))
    counts = solver.least_loss_counts
    assert counts.excess == 3 and counts.replaced == 2 and counts.serial == 0, counts
    for k, step in enumerate(batched):
        assert not isinstance(step, str), step
        r = step.result
        alone = solver.solve(requests[k], avail, None).result
        assert r.status is alone.status and r.success, k
        held = r.extra["loss_excess"].get("held")
        assert held == alone.extra["loss_excess"].get("held") == (None if k == 2 else "injections")
        np.testing.assert_allclose(r.p_mw, alone.p_mw, rtol=0, atol=SET_TOL)
        np.testing.assert_allclose(r.q_mvar, alone.q_mvar, rtol=0, atol=SET_TOL)
        assert r.losses_kw == pytest.approx(alone.losses_kw, abs=LOSS_TOL_KW)
        assert r.verdict.p.outcome == alone.verdict.p.outcome, k


def test_the_warm_passes_give_the_cold_passes_rows(rowp, monkeypatch) -> None:
    # passes 2 and 3 from the pass before (batch_least_loss.WARM_PASSES) against both cold
    rows = _off_and_on(rowp, monkeypatch, "WARM_PASSES")
    (cold, _), (warm_steps, warm_counts) = rows[False], rows[True]
    assert warm_counts.delivery >= 3, warm_counts  # the warm passes ran
    its_cold = its_warm = 0
    for k, (c, w) in enumerate(zip(cold, warm_steps, strict=True)):
        assert not isinstance(c, str) and not isinstance(w, str), (c, w)
        rc, rw = c.result, w.result
        assert rc.status is rw.status and rc.request_met is rw.request_met, k
        assert rc.extra["loss_excess"].get("held") == rw.extra["loss_excess"].get("held"), k
        # both passes stop at tol 1e-10 at the same least-loss point: the batch's tolerance
        # against one by one above (measured here: 1.1e-8 MW / MVAr on bench_sweep's 300 steps)
        np.testing.assert_allclose(rw.p_mw, rc.p_mw, rtol=0, atol=SET_TOL)
        np.testing.assert_allclose(rw.q_mvar, rc.q_mvar, rtol=0, atol=SET_TOL)
        assert rw.losses_kw == pytest.approx(rc.losses_kw, abs=LOSS_TOL_KW)
        its_cold += rc.iterations
        its_warm += rw.iterations
    # a row's iterations are the dispatch's and its least-loss point's (pass 2 for a delivered
    # point): fewer warm (measured on bench_sweep's 300 ROWP steps: 20.05 against 22.63 a row)
    assert its_warm < its_cold, (its_warm, its_cold)


def test_far_below_pmin_on_a_rated_park_every_row_has_its_excess() -> None:
    """The 2 x 4 park with F1Z1 rated 2.3 MVA (tests/dispatch/test_ratings_bind.py) at 0.66 MW a
    turbine (sum Pmin 4.224 MW), requests 2.0-3.5 MW: an earlier session saw the batched
    least-loss solve end at its iteration limit here and the row report its excess as nan
    (3.0 MW). Every row is optimal with a finite, non-negative excess (measured 0-0.087 kW)."""
    import pandas as pd

    from tests.dispatch.test_ratings_bind import _park
    from windcli import api

    n = 6
    frame = pd.DataFrame(
        {
            "time": pd.date_range("2025-01-01", periods=n, freq="10min").strftime("%Y-%m-%dT%H:%M"),
            "p_request_mw": [3.0, 2.5, 3.0, 3.5, 2.0, 3.0],
            "q_request_mvar": [0.0, 0.3, -0.3, 0.0, 0.5, -0.5],
            "available_mw": [0.66] * n,
        }
    )
    rows = api.sweep(frame, _park(), case="b").frame
    assert (rows["status"] == "optimal").all(), rows["status"].tolist()
    excess = rows["loss_excess_kw"].to_numpy(dtype=float)
    # the least-loss bound is max(0.1 kW, 1e-4 of the losses), 0.1 kW on this park (losses
    # under 1 kW): every row within it
    assert np.all(np.isfinite(excess)) and np.all(excess >= 0.0) and np.all(excess <= 0.1)


def test_a_delivered_point_with_free_turbines_skips_pass_three(rowp, monkeypatch) -> None:
    # batch_least_loss.settles: a delivered point with a turbine above Pmin and a free Q has
    # no excess of its own (pass 3 not solved) against the same steps with pass 3 solved
    rows = _off_and_on(rowp, monkeypatch, "SKIP_KNOWN")
    (solved, solved_counts), (skipped, skipped_counts) = rows[False], rows[True]
    assert solved_counts.known == 0 and skipped_counts.known >= 3, skipped_counts
    assert skipped_counts.replaced == solved_counts.replaced, (skipped_counts, solved_counts)
    for k, (a, b) in enumerate(zip(solved, skipped, strict=True)):
        assert not isinstance(a, str) and not isinstance(b, str), (a, b)
        ra, rb = a.result, b.result
        # the same point: pass 3 only measures its excess
        assert ra.status is rb.status and ra.objective == rb.objective, k
        np.testing.assert_array_equal(ra.p_mw, rb.p_mw)
        np.testing.assert_array_equal(ra.q_mvar, rb.q_mvar)
        assert ra.iterations == rb.iterations, k  # the dispatch's and pass 2's
        ea, eb = ra.extra["loss_excess"], rb.extra["loss_excess"]
        if eb.get("held") == "delivery":
            # pass 3 warm from pass 2 stays at its point: its excess is 0 to the least-loss
            # solves' tolerance (measured up to 3.9e-6 kW on bench_sweep's 300 ROWP steps)
            assert eb["loss_excess_kw"] == 0.0, k
            assert ea["loss_excess_kw"] == pytest.approx(0.0, abs=LOSS_TOL_KW), k


def test_a_delivered_point_at_every_pmin_is_not_settled(rowp) -> None:
    # below sum Pmin every turbine sits at Pmin: the delivered point can burn, pass 3 runs
    from types import SimpleNamespace

    from windcli.dispatch.batch_least_loss import INTERIOR_PU, settles
    from windcli.dispatch.problem import PreparedPark

    avail = resolve_availability(rowp, wind_ms=[10.0] * rowp.n_turbine)
    problem = PreparedPark(rowp).problem(
        Request(100.0, 0.0), Weights.case("b"), avail.p_max_mw, avail.p_min_mw
    )
    lay = problem.layout
    x = np.zeros(lay.n)
    x[lay.qg] = 0.5 * (problem.q_min_pu + problem.q_max_pu)  # every Q inside its box
    x[lay.pg] = problem.p_min_pu
    assert not settles(problem, SimpleNamespace(x=x))  # type: ignore[arg-type]
    x[lay.pg][3] += 10 * INTERIOR_PU  # one turbine above its Pmin
    assert settles(problem, SimpleNamespace(x=x))  # type: ignore[arg-type]
    x[lay.qg] = problem.q_max_pu  # but no Q free to hold the PCC's
    assert not settles(problem, SimpleNamespace(x=x))  # type: ignore[arg-type]


def test_short_steps_start_pass_one_warm(rowp, monkeypatch) -> None:
    # batch_least_loss.first_pass_warm: where the delivered P is short of the request, pass 1
    # starts from the dispatch's point and multipliers (divided by eq. (1)'s pull on P_d);
    # against the same steps with pass 1 cold
    rows = _off_and_on(rowp, monkeypatch, "WARM_FIRST")  # steps 3 and 7 at 110 % of Po: short
    (cold, cold_counts), (warm_steps, warm_counts) = rows[False], rows[True]
    assert cold_counts.first_warm == 0 and warm_counts.first_warm == 2, warm_counts
    assert warm_counts.excess == cold_counts.excess == 8
    for k, (c, w) in enumerate(zip(cold, warm_steps, strict=True)):
        assert not isinstance(c, str) and not isinstance(w, str), (c, w)
        rc, rw = c.result, w.result
        assert rc.status is rw.status and rc.request_met is rw.request_met, k
        ec, ew = rc.extra["loss_excess"], rw.extra["loss_excess"]
        assert ec.get("held") == ew.get("held"), k
        np.testing.assert_allclose(rw.p_mw, rc.p_mw, rtol=0, atol=SET_TOL)
        np.testing.assert_allclose(rw.q_mvar, rc.q_mvar, rtol=0, atol=SET_TOL)
        # both pass-1 solves stop at tol 1e-10 at the same least-loss point (measured within
        # 8.5e-8 kW on bench_sweep's 300 ROWP steps, 2.4e-6 kW on the measured 2000)
        assert ew["loss_excess_kw"] == pytest.approx(ec["loss_excess_kw"], abs=LOSS_TOL_KW), k


def test_met_steps_and_outcomes_without_multipliers_start_pass_one_cold(rowp) -> None:
    from types import SimpleNamespace

    from windcli.dispatch.batch_least_loss import first_pass_warm

    solver = StepSolver(rowp, Weights.case("b"), SweepSettings())
    requests, avails = _steps(rowp, 4, 5)
    outcome = SimpleNamespace(x=None, lam_eq=None, z_lower=None, z_upper=None)
    steps = solver.solve_batch(requests, avails)
    for k, step in enumerate(steps):
        assert not isinstance(step, str)
        problem = solver.prepared.problem(
            requests[k], solver.weights, avails[k].p_max_mw, avails[k].p_min_mw
        )
        assert first_pass_warm(problem, step.result, outcome, 1e-6) is None
        short = problem.request.p_mw - step.result.pcc_p_mw > 1e-6
        full = SimpleNamespace(
            x=step.result.x,
            lam_eq=np.zeros(problem.m_eq),
            z_lower=0 * step.result.x,
            z_upper=0 * step.result.x,
        )
        assert (first_pass_warm(problem, step.result, full, 1e-6) is not None) == short, k
    assert sum(r.result.request_met for r in steps if not isinstance(r, str)) == 3

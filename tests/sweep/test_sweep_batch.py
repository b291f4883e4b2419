"""The sweep's batched path (windcli.sweep.engine.StepSolver.solve_batch): when it is taken, that
its rows are the one-by-one rows, and that a step the batch does not verify - or a batch that
raises - is solved alone, so that the batch can save time but never change a row."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from windcli.core.status import SolverStatus
from windcli.dispatch.problem import Request, Weights
from windcli.network.park import load_park
from windcli.resource.availability import resolve_availability
from windcli.sweep.engine import StepSolver, SweepSettings


@pytest.fixture(scope="module")
def paper():
    return load_park(None)


def _inputs(park, n: int, seed: int = 5):
    rng = np.random.default_rng(seed)
    requests, avails = [], []
    for _ in range(n):
        po = rng.uniform(0.3, 0.66, park.n_turbine)
        if rng.random() < 0.3:
            po[rng.integers(park.n_turbine)] = 0.0  # a stopped turbine
        p = float(rng.uniform(0.3, 1.1) * po.sum())
        requests.append(Request(p, float(rng.uniform(-0.3, 0.3) * p)))
        avails.append(resolve_availability(park, available_mw=list(po)))
    return requests, avails


@pytest.mark.parametrize(
    ("weights", "settings", "expected"),
    [
        (Weights.case("b"), SweepSettings(), True),
        (Weights.case("a"), SweepSettings(), False),  # p3 = 0: one by one (docstring)
        (Weights.case("b"), SweepSettings(batch=False), False),
        (Weights.case("b"), SweepSettings(warm_start=True), False),
        (Weights.case("b"), SweepSettings(solver="scp", tol=1e-8), False),
    ],
    ids=["b", "a", "no-batch", "warm", "scp"],
)
def test_when_the_batch_is_taken(paper, weights, settings, expected) -> None:
    assert StepSolver(paper, weights, settings).batches is expected


def test_batched_rows_are_the_one_by_one_rows(paper) -> None:
    """40 steps (met and not met, stopped turbines), batched against one by one.

    Every step: the same status and the same request_met. Set-points to 1e-6 MW and MVAr (the
    issue's figure; the batch follows the serial iterates and rounds differently, measured
    5.7e-8 MVAr on a Q that ends a hair inside its bound), except on a step where the two end at
    different local optima (eq. (1) is not convex: below Pmin the objective rewards losses, and
    which turbines inject and which absorb Q to make them is a choice among local optima; the
    serial IPM's own end point there moves with a 1e-14 change of its start). Those are told by
    their objectives differing by more than 1e-12 pu^2 + 1e-9 relative (rounding of the same
    optimum: measured 1.2e-13 at most); measured on these steps: 1 of 40
    (step 24, 0.2 % apart, the batch's lower), so at most 2 are allowed.
    """
    solver = StepSolver(paper, Weights.case("b"), SweepSettings())
    requests, avails = _inputs(paper, 40)
    batched = solver.solve_batch(requests, avails)
    other_optimum = 0
    for k, step in enumerate(batched):
        assert not isinstance(step, str)
        alone = solver.solve(requests[k], avails[k], None).result
        r = step.result
        assert r.status is alone.status
        assert r.request_met is alone.request_met
        if abs(r.objective - alone.objective) > 1e-12 + 1e-9 * abs(alone.objective):
            other_optimum += 1
            assert r.objective == pytest.approx(alone.objective, rel=1e-2)
            continue
        np.testing.assert_allclose(r.p_mw, alone.p_mw, atol=1e-6)
        np.testing.assert_allclose(r.q_mvar, alone.q_mvar, atol=1e-6)
        assert [lim.kind for lim in r.verdict.limits] == [lim.kind for lim in alone.verdict.limits]
    assert other_optimum <= 2
    assert sum(s.result.request_met for s in batched) not in (0, len(batched))  # both kinds


def test_a_step_the_batch_does_not_verify_is_solved_alone(paper, monkeypatch) -> None:
    """The batch reports step 2 as an iteration limit: its row is then the serial one (optimal),
    and the other steps keep the batch's results."""
    import windcli.dispatch.batch as batch

    real = batch.solve_dispatch_batch_starts

    def spoiled(*args, **kwargs):
        out, starts = real(*args, **kwargs)
        out[2] = dataclasses.replace(out[2], status=SolverStatus.ITERATION_LIMIT)
        return out, starts

    monkeypatch.setattr(batch, "solve_dispatch_batch_starts", spoiled)
    solver = StepSolver(paper, Weights.case("b"), SweepSettings())
    requests, avails = _inputs(paper, 5)
    steps = solver.solve_batch(requests, avails)
    alone = solver.solve(requests[2], avails[2], None).result
    assert steps[2].result.status is SolverStatus.OPTIMAL
    assert steps[2].result.iterations == alone.iterations  # the serial solve's own count
    np.testing.assert_array_equal(steps[2].result.p_mw, alone.p_mw)


def test_a_batch_that_raises_gives_the_one_by_one_rows(paper, monkeypatch) -> None:
    import windcli.dispatch.batch as batch

    def broken(*args, **kwargs):
        raise FloatingPointError("broken batch")

    monkeypatch.setattr(batch, "solve_dispatch_batch_starts", broken)
    solver = StepSolver(paper, Weights.case("b"), SweepSettings())
    requests, avails = _inputs(paper, 4)
    steps = solver.solve_batch(requests, avails)
    for k, step in enumerate(steps):
        alone = solver.solve(requests[k], avails[k], None).result
        np.testing.assert_array_equal(step.result.p_mw, alone.p_mw)
        assert step.result.status is alone.status


def test_steps_with_the_same_inputs_are_solved_once(paper) -> None:
    # StepSolver.solve_batch: a step whose request and bounds an earlier step of the batch had
    # takes that step's row; the distinct steps' rows are those of the batch without repeats
    requests, avails = _inputs(paper, 4)
    order = [0, 1, 0, 2, 1, 0, 3]
    solver = StepSolver(paper, Weights.case("b"), SweepSettings())
    steps = solver.solve_batch([requests[i] for i in order], [avails[i] for i in order])
    assert solver.take_counts()["batch_duplicates"] == 3
    distinct = StepSolver(paper, Weights.case("b"), SweepSettings()).solve_batch(requests, avails)
    for k, i in enumerate(order):
        a, b = steps[k], distinct[i]
        assert not isinstance(a, str) and not isinstance(b, str), (a, b)
        first = steps[order.index(i)]
        assert not isinstance(first, str)
        np.testing.assert_array_equal(a.result.p_mw, first.result.p_mw)  # the copied row
        assert a.result.status is b.result.status and a.result.request_met is b.result.request_met
        # other blocks in the batch: the same optimum to round-off (docs/ipm.md, "Batched
        # solves": a block does not depend on the others beyond it; measured 1.2e-11 MW)
        np.testing.assert_allclose(a.result.p_mw, b.result.p_mw, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.result.q_mvar, b.result.q_mvar, rtol=0, atol=1e-9)


def test_a_step_the_plain_solve_fails_is_solved_as_windcli_dispatch(tmp_path) -> None:
    """On a park of 20 or more turbines ``windcli dispatch`` solves with ``starts="auto"`` (the
    nonconvex rule, other starts after a failure) and a sweep without: a step whose plain
    solve fails is solved again as the single dispatch solves it, so that its row is not a
    failure where the dispatch is optimal. The step: one of the four of the ROWP's measured
    year that ended at the iteration limit (666 MW cap, 133.2 MVAr, 10.597 m/s, case b), in
    the batch and alone; ``windcli dispatch`` is optimal in 42 iterations. Eq. (1) to 1e-9
    relative: both stop at tol 1e-10 (the sweep's row adds the batch's and the plain solve's
    failed iterations, not its answer)."""
    from windcli import api

    series = tmp_path / "s.csv"
    series.write_text("time,p_limit_mw,q_request_mvar,wind_ms\n0,666.0,133.2,10.597\n")
    park = load_park("data/rowp_regular.toml")
    for batch in (True, False):
        row = api.sweep(series, park, case="b", batch=batch).to_frame().iloc[0]
        single = api.dispatch(
            park, p_limit_mw=666.0, q_request_mvar=133.2, wind_ms=10.597, case="b"
        )
        assert row["status"] == "optimal" and single.result.status is SolverStatus.OPTIMAL, batch
        assert row["objective"] == pytest.approx(single.result.objective, rel=1e-9), batch
        assert row["iterations"] > 150  # the failed plain solve's iterations are counted


def _failed_steps() -> dict:
    """tests/data/rowp_sweep_failed_steps.json: issue 20's steps and where they come from."""
    import json

    return json.loads(Path("tests/data/rowp_sweep_failed_steps.json").read_text())


def _series(path: Path, names: tuple[str, ...], steps: list[dict]) -> Path:
    """A series CSV of ``steps`` (time, P cap, Q request and one wind per turbine)."""
    head = ",".join(["time", "p_limit_mw", "q_request_mvar", *(f"wind_ms:{n}" for n in names)])
    rows = [
        ",".join(
            [s["time"], repr(s["p_limit_mw"]), repr(s["q_request_mvar"])]
            + [repr(w) for w in s["wind_ms"]]
        )
        for s in steps
    ]
    path.write_text("\n".join([head, *rows]) + "\n")
    return path


def _single(park, step: dict, case: str):
    from windcli import api

    return api.dispatch(
        park,
        p_limit_mw=step["p_limit_mw"],
        q_request_mvar=step["q_request_mvar"],
        wind_ms=step["wind_ms"],
        case=case,
    ).result


def test_a_step_the_batch_hands_to_the_serial_ipm_is_rescued_too(tmp_path) -> None:
    """Issue 20: a batched step that needs the restoration phase is handed to the serial IPM by
    the batch (windcli.dispatch.batch, ``solved_alone``); where that plain solve fails, the row
    was kept as the failure, the rescue of the test above never ran, and the row said
    numerical_failure where ``windcli dispatch`` is optimal. The step: 2025-01-02 18:20 of the
    issue's series (tests/data/rowp_sweep_failed_steps.json: 444 MW cap, 88.8 MVAr, per-turbine
    winds, case b), whose plain solve stalls after two restorations (the step length below
    1e-10 five times, 76 iterations); ``windcli dispatch`` is optimal there (5 starts, IPOPT
    too). Eq. (1) and the set-points to 1e-9 relative / 1e-9 MW: the row's rescue is the
    single dispatch's solve on the same problem (measured: equal bit for bit), the margin only
    for rounding; the row's iterations add the failed plain solve's."""
    from windcli import api

    data = _failed_steps()
    step = data["steps"][2]
    assert step["time"] == "2025-01-02T18:20"
    park = load_park(data["park"])
    names = park.turbine_names
    series = _series(tmp_path / "s.csv", names, [step])
    single = _single(park, step, data["case"])
    assert single.status is SolverStatus.OPTIMAL
    for batch in (True, False):
        row = api.sweep(series, park, case=data["case"], batch=batch).to_frame().iloc[0]
        assert row["status"] == "optimal", (batch, row["message"])
        assert row["objective"] == pytest.approx(single.objective, rel=1e-9), batch
        p = row[[f"p_mw:{n}" for n in names]].to_numpy(dtype=float)
        np.testing.assert_allclose(p, single.p_mw, rtol=0, atol=1e-9, err_msg=str(batch))
        assert row["iterations"] > 76  # the failed plain solve's 76 are counted


def test_a_warm_step_restarted_cold_that_fails_is_rescued(tmp_path) -> None:
    """The same hole with --warm-start: 2025-01-02 17:40 warm from 17:30 (optimal); the warm
    start's active-set phase is not accepted, the step is solved cold, that cold solve stalls
    (85 iterations), and the row was kept as the failure (95 iterations: the phase's 10 too)
    without the rescue. Now it is the single dispatch (optimal, 5 starts); tolerances as in the
    test above (measured: equal bit for bit)."""
    from windcli import api

    data = _failed_steps()
    before, step = data["step_before"], data["steps"][1]
    assert (before["time"], step["time"]) == ("2025-01-02T17:30", "2025-01-02T17:40")
    park = load_park(data["park"])
    names = park.turbine_names
    series = _series(tmp_path / "s.csv", names, [before, step])
    single = _single(park, step, data["case"])
    assert single.status is SolverStatus.OPTIMAL
    rows = api.sweep(series, park, case=data["case"], warm_start=True).to_frame()
    row = rows.iloc[1]
    assert row["status"] == "optimal", row["message"]
    assert row["objective"] == pytest.approx(single.objective, rel=1e-9)
    p = row[[f"p_mw:{n}" for n in names]].to_numpy(dtype=float)
    np.testing.assert_allclose(p, single.p_mw, rtol=0, atol=1e-9)

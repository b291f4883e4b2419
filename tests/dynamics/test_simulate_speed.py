"""Event-dense runs (issue 22: a request every 2 s, 1 Hz wind): what is done once for all events
gives what the per-event work gave. The dispatches solved ahead in one batch are the single
dispatches; the operating points of many events in one call are those of each event alone; the
predictor's matrix form is its weights; and a run whose rule has no batch ends where the batched
run ends."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from windcli.cli import cli
from windcli.dispatch import resolve_availability
from windcli.dispatch.problem import Request, Weights
from windcli.dynamics.controller import operating
from windcli.dynamics.events import RequestEvent, WindSchedule
from windcli.dynamics.integrator import _EXTRAPOLATION, NewtonState
from windcli.dynamics.simulate import simulate
from windcli.dynamics.supervisor import DispatchSetpoints, WindcliDispatch
from windcli.network.park import load_park
from windcli.resource.availability import Availability, park_fleet

PAPER = load_park()
WEIGHTS = Weights.case("b")

#: winds of the events (1 Hz, each turbine its own) and the requests (every 2 s): inside the
#: deloaded range at these winds, Q of both signs
WINDS = np.array(
    [[12.0, 11.6, 12.3, 11.9, 12.1], [11.2, 11.8, 12.6, 12.2, 11.5], [12.8, 12.4, 11.7, 11.3, 12.0]]
)
REQUESTS = [Request(2.45, 0.6), Request(2.35, -0.3), Request(2.55, 0.2)]


def _avail(w: np.ndarray) -> Availability:
    return resolve_availability(PAPER, wind_ms=list(w))


def test_dispatches_solved_ahead_are_the_single_dispatches() -> None:
    rule = WindcliDispatch(PAPER, WEIGHTS)
    avails = [_avail(w) for w in WINDS]
    ahead = rule.many(REQUESTS, avails)
    assert all(a is not None for a in ahead)  # the plain dispatch: every request in the batch
    for req, av, got in zip(REQUESTS, avails, ahead, strict=True):
        alone = rule(req, av)
        assert got is not None and got.success and got.status == alone.status
        # the batched IPM follows the serial iterates; its linear algebra rounds differently
        # (measured 1.4e-12 MW / MVAr): 1e-9 is a thousand times that, far below the grid
        # codes' set-point accuracy
        np.testing.assert_allclose(got.p_mw, alone.p_mw, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.q_mvar, alone.q_mvar, rtol=0, atol=1e-9)
        assert got.pcc_p_mw is not None and alone.pcc_p_mw is not None
        assert abs(got.pcc_p_mw - alone.pcc_p_mw) < 1e-9  # the same reason


def test_a_rule_with_stopped_turbines_is_left_to_its_own_call() -> None:
    rule = WindcliDispatch(PAPER, WEIGHTS)
    av = _avail(WINDS[0])
    off = np.array([False, True, False, False, False])
    stopped = dataclasses.replace(
        av,
        p_max_mw=np.where(off, 0.0, av.p_max_mw),
        p_min_mw=np.where(off, 0.0, av.p_min_mw),
        stopped=off,
    )
    ahead = rule.many(REQUESTS[:2], [stopped, av])
    assert ahead[0] is None  # its Q box is closed by __call__: not the batch's problem
    assert len(ahead) == 2


def test_operating_points_of_many_events_in_one_call_are_each_events() -> None:
    fleet = park_fleet(PAPER)
    p_set = np.array([[0.50, 0.48, 0.52, 0.47, 0.51], [0.45, 0.49, 0.50, 0.52, 0.46]])
    many = operating(PAPER, fleet, WINDS[:2], p_set, "test")
    for k in range(2):
        one = operating(PAPER, fleet, WINDS[k], p_set[k], "test")
        for a, b in zip(many, one, strict=True):
            np.testing.assert_array_equal(a[k], b)  # elementwise functions: bit for bit
    po_many = operating(PAPER, fleet, WINDS, None, "test")[0]
    np.testing.assert_array_equal(po_many[2], operating(PAPER, fleet, WINDS[2], None, "test")[0])


def test_the_predictor_is_the_extrapolation_through_its_points() -> None:
    rng = np.random.default_rng(3)
    pts = [rng.standard_normal(7) for _ in range(4)]
    state = NewtonState()
    state.past, state.past_h = pts[1:], 0.01
    for q in range(4):
        state.order = q
        got = state.predict(pts[0], 0.01)
        want = sum(c * z for c, z in zip(_EXTRAPOLATION[q], pts, strict=False))
        # a matrix product sums in another order than the weight-by-weight sum: round-off of
        # the weights' sum of magnitudes (at most 15) times eps
        np.testing.assert_allclose(got, want, rtol=0, atol=15 * 4e-16 * 4)


def test_a_run_with_an_event_every_second_ends_where_the_serial_dispatches_end() -> None:
    t = np.arange(8.0)
    wind = WindSchedule(t_s=t, wind_ms=np.vstack([WINDS, WINDS, WINDS[:2]]))
    requests = [RequestEvent(1.0 + 2 * k, r.p_mw, r.q_mvar) for k, r in enumerate(REQUESTS)]

    class Serial:  # the default rule without its batch: every event dispatched alone
        def __init__(self) -> None:
            self.inner = WindcliDispatch(PAPER, WEIGHTS)

        def __call__(self, request: Request, availability: Availability) -> DispatchSetpoints:
            return self.inner(request, availability)

    runs = [
        simulate(
            PAPER,
            requests=requests,
            weights=WEIGHTS,
            wind=wind,
            t_end_s=8.0,
            step_s=0.05,
            dispatch=rule,
        )
        for rule in (None, Serial())
    ]
    assert all(r.success for r in runs), [r.message for r in runs]
    batched, serial = runs
    # 3 requests (1, 3, 5 s) and the wind changes at 2, 4, 6, 7 s (those at 1, 3, 5 s coincide)
    assert len(batched.requests) == len(serial.requests) == 7
    for a, b in zip(batched.requests, serial.requests, strict=True):
        np.testing.assert_allclose(a.p_set_mw, b.p_set_mw, rtol=0, atol=1e-9)  # as above
    # set-points equal to 1e-12 and Newton's tolerance 1e-10 (park pu, 100 MVA) each step:
    # measured 4.5e-10 MW over a minute of such events; 1e-7 MW leaves room for the run
    np.testing.assert_allclose(batched.pcc_p_mw, serial.pcc_p_mw, rtol=0, atol=1e-7)
    np.testing.assert_allclose(batched.omega_pu, serial.omega_pu, rtol=0, atol=1e-8)


# ---- --output-step: a long run written at a coarser step ------------------------------------


def test_every_keeps_the_first_sample_of_each_output_step_and_the_last() -> None:
    r = simulate(
        PAPER,
        requests=[RequestEvent(0.52, 2.5, 1.0)],  # an event off the output grid
        weights=WEIGHTS,
        wind=WindSchedule.constant([12.0], 5),
        t_end_s=2.03,
        step_s=0.01,
    )
    assert r.success, r.message
    thin = r.every(0.25)
    keep = [int(np.flatnonzero(np.isclose(r.t_s, t))[0]) for t in thin.t_s]
    # the multiples of 0.25 s (each a step boundary here) and the last sample, 2.03 s
    np.testing.assert_allclose(thin.t_s, [*(0.25 * np.arange(9)), 2.03], rtol=0, atol=1e-12)
    for name in ("p_mw", "q_mvar", "omega_pu", "pcc_p_mw", "states", "rotor_loss_mw"):
        np.testing.assert_array_equal(getattr(thin, name), getattr(r, name)[keep])  # the same
    np.testing.assert_array_equal(thin.h_s, r.h_s)  # per turbine: untouched
    assert thin.requests == r.requests and thin.wall_time_s == r.wall_time_s
    assert r.every(None) is r and r.every(0.01) is r  # not above the step: every sample


def test_cli_output_step_thins_the_series_not_the_summary(tmp_path: Path) -> None:
    runs = {}
    for label, extra in (("all", []), ("thin", ["--output-step", "0.5"])):
        out, js = tmp_path / label, tmp_path / f"{label}.json"
        res = CliRunner().invoke(
            cli,
            [
                *("simulate", "--case", "b", "--t-end", "6", "--step", "0.02", "--no-figures"),
                *("--out", str(out), "--json", str(js), *extra),
            ],
        )
        assert res.exit_code == 0, res.output
        rows = (out / "simulate.csv").read_text().splitlines()
        runs[label] = (rows, json.loads(js.read_text()))
    (all_rows, all_js), (thin_rows, thin_js) = runs["all"], runs["thin"]
    assert len(all_rows) == 1 + 301 and len(thin_rows) == 1 + 13  # header, 0..6 s every 0.5 s
    assert set(thin_rows) <= set(all_rows)  # the same samples, fewer of them
    for key in ("turbines", "pcc"):
        assert thin_js[key] == all_js[key]  # the summary is the whole run's
    bad = CliRunner().invoke(cli, ["simulate", "--output-step", "0", "--no-figures"])
    assert bad.exit_code == 2 and "--output-step" in bad.output

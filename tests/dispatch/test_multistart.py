"""The ipm solver's starts (windcli/dispatch/solvers/multistart.py, docs/ipm.md "More than one
start"): when it tries more than one, that it keeps the best optimum and reports every start;
and on the 74-turbine ROWP, against IPOPT (issue 20's test, slow)."""

from __future__ import annotations

from importlib.resources import files

import numpy as np
import pytest

from windcli.core.errors import InputError
from windcli.core.status import SolverStatus
from windcli.dispatch import DispatchProblem, Request, Weights, resolve_availability, solve_dispatch
from windcli.dispatch.solvers import SolveOptions, get_solver
from windcli.dispatch.solvers.ipm import AUTO_STARTS, auto_search, starts_for
from windcli.network.park import load_park

PAPER = load_park()
ROWP = str(files("windcli.data").joinpath("rowp_regular.toml"))  # the shipped ROWP
PAPER_AVAIL = resolve_availability(PAPER)


def _problem(park, available_mw, p_mw, q_mvar):  # type: ignore[no-untyped-def]
    av = resolve_availability(park, available_mw=[available_mw])
    return DispatchProblem(park, Request(p_mw, q_mvar), Weights.case("b"), av.p_max_mw, av.p_min_mw)


def test_auto_is_one_start_on_the_paper_park() -> None:
    """Below 20 turbines "auto" keeps the single cold start (the paper park's figures and
    histories stay as they were), even far below sum Pmin."""
    prob = _problem(PAPER, 0.5, 0.2, 0.0)
    assert prob.p_total_pu < float(np.sum(prob.p_min_pu))  # the request is below sum Pmin
    assert starts_for(prob, "auto") == 1
    assert starts_for(prob, None) == 1  # the solver's default: one start
    assert starts_for(prob, 4) == 4


def test_auto_starts_only_below_sum_pmin_on_a_large_park() -> None:
    """Above sum Po the starts ended within 1.3e-8 of each other (AUTO_STARTS's comment): one
    start there, as inside the reach; below sum Pmin the sign choices: several, and the swap
    search with any start count."""
    park = load_park(ROWP)
    inside = _problem(park, 8.0, 0.9 * 74 * 8.0, 0.0)
    below = _problem(park, 8.0, 0.5 * 74 * 8.0, 0.0)
    above = _problem(park, 8.0, 1.1 * 74 * 8.0, 0.0)
    assert starts_for(inside, "auto") == 1
    assert starts_for(below, "auto") == AUTO_STARTS
    assert starts_for(above, "auto") == 1
    assert [auto_search(p) for p in (inside, below, above)] == [False, True, False]


def test_one_start_below_sum_pmin_still_searches() -> None:
    """``starts=1`` on a large park below sum Pmin: the cold start and the swap search from its
    optimum (reported in extra["starts"]), never worse than the cold start alone."""
    from windcli.dispatch.solvers import SolveOptions, get_solver

    prob = _problem(load_park(ROWP), 4.862, 277.6, -39.6)
    ipm = get_solver("ipm")
    one = ipm.solve(prob, SolveOptions(extras={"starts": 1}))
    assert one.status is SolverStatus.OPTIMAL
    rep = one.extra["starts"]
    assert rep["names"][0] == "cold" and "swaps" in rep
    cold = next(o for n, o in zip(rep["names"], rep["objectives"], strict=True) if n == "cold")
    assert one.objective <= cold


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "three"])
def test_starts_must_be_a_whole_number_or_auto(bad: object) -> None:
    with pytest.raises(InputError, match="starts"):
        solve_dispatch(
            PAPER,
            Request(2.5, 1.0),
            Weights.case("b"),
            PAPER_AVAIL,
            options=SolveOptions(extras={"starts": bad}),
        )


def test_the_best_start_is_kept_and_every_start_reported() -> None:
    """Three starts on the paper park: the kept objective is the least of the reported ones,
    the report names each start, and the kept point is the one a single run from the same
    start reaches (the cold start's, here every start ends at the same optimum)."""
    prob = _problem(PAPER, 0.5685, 2.5, 1.0)
    ipm = get_solver("ipm")
    one = ipm.solve(prob, SolveOptions())
    three = ipm.solve(prob, SolveOptions(extras={"starts": 3}))
    rep = three.extra["starts"]
    assert "starts" not in one.extra  # one start: no report
    assert rep["n"] == 3 and rep["names"][:2] == ["cold", "share"]
    assert rep["names"][2] in ("relaxation", "random-q-1")  # the paper park is radial
    assert three.status is SolverStatus.OPTIMAL
    assert three.objective == min(rep["objectives"])
    assert rep["objectives"][0] == one.objective  # the cold start is the single run
    assert rep["iterations_total"] == sum(rep["iterations"])
    # the paper park's case b has one optimum: every start reaches it to the solver's
    # tolerance (1e-10 relative KKT; objectives within 1e-6 relative of ~1e-7 pu^2)
    assert rep["spread_rel"] <= 1e-6


def test_the_single_dispatch_asks_for_auto() -> None:
    """solve_dispatch gives the ipm solver starts="auto" unless told (the solver's own default
    is one start: sweeps and charts call it directly)."""
    from windcli.dispatch.solvers.ipm import with_dispatch_starts

    assert with_dispatch_starts(SolveOptions()).extra("starts") == "auto"
    assert with_dispatch_starts(SolveOptions(extras={"starts": 2})).extra("starts") == 2
    park = load_park(ROWP)
    av = resolve_availability(park, available_mw=[8.0])
    r = solve_dispatch(park, Request(400.0, -150.0), Weights.case("b"), av, objective="paper")
    # 400 MW is below sum Pmin = 473.6 MW: AUTO_STARTS starts, the relaxation's of two runs
    # (its point and its rounding)
    assert AUTO_STARTS == 3
    assert r.extra["starts"]["names"] == ["cold", "share", "relaxation", "rounded"]


def test_the_json_carries_the_report() -> None:
    """The dispatch result's extra carries the report (the JSON writes extra whole)."""
    r = solve_dispatch(
        PAPER,
        Request(2.5, 1.0),
        Weights.case("b"),
        PAPER_AVAIL,
        options=SolveOptions(extras={"starts": 2}),
        objective="paper",
    )
    assert r.extra["starts"]["n"] == 2


def _requests(n: int, seed: int) -> list[tuple[float, float, float]]:
    """Random requests on the ROWP: availability 2-10 MW per turbine, P from 0.2 to 1.2 of
    sum Po (below sum Pmin = 0.8 sum Po, inside, above), Q of both signs up to 0.4 P."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        a = rng.uniform(2.0, 10.0)
        p = rng.uniform(0.2, 1.2) * 74 * a
        out.append((a, p, rng.uniform(-0.4, 0.4) * p))
    return out


@pytest.mark.slow
def test_rowp_random_requests_against_ipopt() -> None:
    """Issue 20's test on the ROWP: no failure where IPOPT converges, and the objective never
    above IPOPT's by more than 1e-6 relative, on every request: inside the reach (one optimum)
    and outside it, below sum Pmin included, where the local optima of the Q signs are many
    (docs/ipm.md "Far below Pmin"): there the starts of "auto", the nonconvex rule and the swap
    search from every start's optimum reach IPOPT's optimum or a better one (measured on these
    8 requests: the largest difference +8.4e-9 relative, inside the reach; 4 of the 8 below
    IPOPT's by more than 1e-6, up to 2.0e-3). Where more than one start ran, the kept answer
    is the least optimum reported and never above the cold start's."""
    from windcli.dispatch.solvers.ipopt import solve_ipopt

    park = load_park(ROWP)
    ipm = get_solver("ipm")
    for a, p, q in _requests(8, 20):
        prob = _problem(park, a, p, q)
        ref = solve_ipopt(prob, x0=prob.initial_point())
        ours = ipm.solve(prob, SolveOptions(extras={"starts": "auto"}))
        if ref.status is SolverStatus.OPTIMAL:
            assert ours.status is SolverStatus.OPTIMAL, (a, p, q, ours.message)
        rel = (ours.objective - ref.objective) / abs(ref.objective)
        # 1e-6 relative is issue 20's bound (the optima themselves are pinned to ~1e-10
        # relative by the tolerance)
        assert rel <= 1e-6, (a, p, q, rel)
        if starts_for(prob, "auto") > 1:
            rep = ours.extra["starts"]
            assert ours.objective == min(
                f for f, s in zip(rep["objectives"], rep["statuses"], strict=True) if s == "optimal"
            )
            if rep["statuses"][0] == "optimal":  # the cold start's optimum, if it had one
                assert ours.objective <= rep["objectives"][0]


def test_the_swap_search_leaves_a_local_optimum_below_pmin() -> None:
    """Far below sum Pmin on the ROWP (bench_dispatch.py --park's request 14: 7.772 MW per
    turbine, 417.2 MW / -63.3 MVAr), the cold start's optimum is a local one (measured 3.6e-3
    above IPOPT's): the swap search moves turbines' Q to the other end of their box, every move
    lowering eq. (1), to a point of the equalities; the IPM from there ends below where it
    started (measured: at IPOPT's optimum, 1e-12 relative)."""
    import dataclasses

    from windcli.dispatch.solvers.multistart import swap_search
    from windcli.optimize.fixed import solve_without_fixed
    from windcli.optimize.ipm.serial import solve_ipm

    prob = _problem(load_park(ROWP), 7.772, 417.2, -63.3)
    ipm = get_solver("ipm")
    # the cold start alone, as the solver runs it (its options and the nonconvex rule), before
    # the swap search that ``starts=1`` adds below sum Pmin
    cold_opts = ipm.ipm_options(SolveOptions(), prob.n + prob.m_eq)  # type: ignore[attr-defined]
    cold_opts = dataclasses.replace(cold_opts, nonconvex_monotone=True)
    first = solve_without_fixed(solve_ipm, prob, cold_opts)
    assert first.status is SolverStatus.OPTIMAL
    x, f, moves = swap_search(prob, np.asarray(first.x))
    assert moves > 0
    assert f < first.objective
    assert f == prob.objective(x)
    # a power flow's point: the equalities to its tolerance (Newton to ~1e-10 pu)
    assert float(np.max(np.abs(prob.eq_constraints(x)))) < 1e-8
    q_lo, q_hi = np.asarray(prob.q_min_pu), np.asarray(prob.q_max_pu)
    q = x[prob.layout.qg]
    assert np.all(q >= q_lo - 1e-12) and np.all(q <= q_hi + 1e-12)  # within the Q box
    again = solve_without_fixed(solve_ipm, prob, cold_opts)
    assert again.objective == first.objective  # the cold start repeats
    from windcli.optimize.ipm.interface import IPMOptions

    resolved = solve_without_fixed(solve_ipm, prob, IPMOptions(nonconvex_monotone=True), x0=x)
    assert resolved.status is SolverStatus.OPTIMAL
    assert resolved.objective < first.objective


def test_a_repeated_optimum_is_searched_from_once() -> None:
    """On the ROWP at 8 MW per turbine, 400 MW / -150 MVAr (below sum Pmin) the four runs
    of "auto" (cold, share, the relaxation's point and its rounding) end at one optimum
    (measured: objectives within 7e-13 relative, the injections within SAME_POINT_PU): the
    swap search runs from the first only and the three others are reported as repeats; the
    search from another start's optimum would have taken the same moves to the same point
    (the rounded start's too: with the nonconvex rule it ends where the others do, 0.460955;
    without, solve_ipm from it ends at 0.460417). The report says where the time went, one
    entry per run."""
    import dataclasses

    from windcli.dispatch.solvers.multistart import (
        SAME_POINT_PU,
        candidate_starts,
        swap_search,
    )
    from windcli.optimize.fixed import solve_without_fixed
    from windcli.optimize.ipm.serial import solve_ipm

    prob = _problem(load_park(ROWP), 8.0, 400.0, -150.0)
    ipm = get_solver("ipm")
    out = ipm.solve(prob, SolveOptions(extras={"starts": "auto"}))
    rep = out.extra["starts"]
    assert rep["names"] == ["cold", "share", "relaxation", "rounded"]
    assert rep["repeats"] == 3
    assert len(rep["start_s"]) == len(rep["solve_s"]) == rep["n"]
    assert rep["start_s"][0] == 0.0 and rep["start_s"][2] > 0.0  # the relaxation's solve
    assert rep["start_s"][3] == 0.0  # the rounding's power flow: in the relaxation's entry
    # the returned time is every part's (sums of the same floats, so to round-off)
    parts = sum(rep["solve_s"]) + sum(rep["start_s"]) + rep["swap_search_s"]
    assert out.solve_time_s == pytest.approx(parts, rel=1e-12)
    # what the skip left out: the search from the share start's optimum, as from the cold one's
    opts = ipm.ipm_options(SolveOptions(), prob.n + prob.m_eq)  # type: ignore[attr-defined]
    opts = dataclasses.replace(opts, nonconvex_monotone=True)
    cold = solve_without_fixed(solve_ipm, prob, opts)
    share = solve_without_fixed(solve_ipm, prob, opts, x0=next(candidate_starts(prob))[0][1])
    lay = prob.layout
    gap = max(
        float(np.max(np.abs(np.asarray(cold.x)[s] - np.asarray(share.x)[s])))
        for s in (lay.pg, lay.qg)
    )
    assert gap <= SAME_POINT_PU
    from_cold, from_share = (swap_search(prob, np.asarray(r.x)) for r in (cold, share))
    assert from_cold[2] == from_share[2]  # the same number of moves
    assert float(np.max(np.abs(from_cold[0] - from_share[0]))) <= SAME_POINT_PU


def test_the_relaxation_start_only_where_the_first_two_agree() -> None:
    """ "auto" solves the relaxation for its start only where the cold and share starts ended
    at one optimum: on the ROWP at 7.508 MW per turbine, 327.2 MW / -95.5 MVAr they end at
    two (measured 5e-5 relative apart), so the third start is the first random one and no
    relaxation is solved (its start is made in a power flow's time, not the SOCP's)."""
    prob = _problem(load_park(ROWP), 7.508, 327.2, -95.5)
    out = get_solver("ipm").solve(prob, SolveOptions(extras={"starts": "auto"}))
    rep = out.extra["starts"]
    assert rep["names"][:3] == ["cold", "share", "random-q-1"]
    assert "relaxation" not in rep["names"]
    cold, share = rep["objectives"][:2]
    assert abs(cold - share) > 1e-6 * abs(cold)  # two optima, not one reached twice


def test_the_relaxation_rounded_finds_a_lower_optimum() -> None:
    """Below sum Pmin the relaxation's start is also run rounded, each string all at +Qmax or
    all at -Qmax (relaxation.rounded_injections), and that start can reach a sign choice the
    others miss: on the ROWP at 4.093 MW per turbine, 151.0 MW / 38.0 MVAr (seed 2 of
    benchmarks/bench_nonconvex.py's requests, rounded) cold, share and the relaxation's point
    all ended at 0.795991 (the swap search found no move; measured before the rounded start,
    commit 40677d8), the rounded start at 0.795738 and its swap search's re-solve at
    0.795083. The threshold 0.7955 lies between the two local optima (5.8e-4 relative from
    the old one, 5.3e-4 from the new; the IPM's objective is converged to ~1e-10 relative)."""
    prob = _problem(load_park(ROWP), 4.093, 151.0, 38.0)
    assert auto_search(prob)  # below sum Pmin on a large park: the starts and the search
    out = get_solver("ipm").solve(prob, SolveOptions(extras={"starts": "auto"}))
    rep = out.extra["starts"]
    assert rep["names"][:4] == ["cold", "share", "relaxation", "rounded"]
    assert out.status is SolverStatus.OPTIMAL
    assert out.objective < 0.7955
    assert rep["best"].startswith("rounded")
    # every other start's optimum (and its search) stays at the old one
    others = [
        f
        for name, f, st in zip(rep["names"], rep["objectives"], rep["statuses"], strict=True)
        if not name.startswith("rounded") and st == "optimal"
    ]
    assert min(others) > 0.7955


def test_thorough_exchanges_whole_strings_below_sum_pmin() -> None:
    """``starts="thorough"``: auto's runs, then below sum Pmin one more run from the best
    exchange of two whole strings' Q signs (multistart.string_exchange). On the ROWP at 4.564
    MW per turbine, 135.8 MW / -19.2 MVAr (bench_nonconvex.py's seed 0) auto ends at 1.742606
    (random-q-1's swap search, measured) and the exchange's run at 1.742093: the threshold
    1.7424 lies between the two local optima (1.2e-4 relative from the new, 1.8e-4 from the
    old; the IPM's objective converges to ~1e-10 relative). Auto's own runs stay as they are:
    the thorough report begins with auto's names."""
    prob = _problem(load_park(ROWP), 4.564, 135.8, -19.2)
    assert starts_for(prob, "thorough") == AUTO_STARTS
    ipm = get_solver("ipm")
    auto = ipm.solve(prob, SolveOptions(extras={"starts": "auto"}))
    thorough = ipm.solve(prob, SolveOptions(extras={"starts": "thorough"}))
    assert auto.status is thorough.status is SolverStatus.OPTIMAL
    rep_a, rep_t = auto.extra["starts"], thorough.extra["starts"]
    assert rep_t["names"][: rep_a["n"]] == rep_a["names"]
    assert rep_t["names"][-1].endswith("+strings") and rep_t["n"] == rep_a["n"] + 1
    assert auto.objective > 1.7424 > thorough.objective
    assert rep_t["best"].endswith("+strings")


def test_thorough_is_auto_where_nothing_lies_below_sum_pmin() -> None:
    """Within the reach (and on a small park) "thorough" is "auto": the same single start, the
    same answer bit for bit."""
    for park, args in ((PAPER, (0.6, 2.5, 0.5)), (load_park(ROWP), (8.0, 0.9 * 74 * 8.0, 0.0))):
        prob = _problem(park, *args)
        ipm = get_solver("ipm")
        a, t = (ipm.solve(prob, SolveOptions(extras={"starts": s})) for s in ("auto", "thorough"))
        assert starts_for(prob, "thorough") == starts_for(prob, "auto") == 1
        assert a.status is t.status is SolverStatus.OPTIMAL
        assert np.array_equal(a.x, t.x) and a.objective == t.objective


def test_the_rounding_keeps_the_relaxation_net_q() -> None:
    """rounded_injections: every turbine of a vertex group at one of its Q limits, a whole
    group at one sign, as many groups up as the relaxation's shares sum to (rounded), P the
    relaxation's (the ROWP's 400 MW / -150 MVAr at 8 MW per turbine)."""
    from windcli.dispatch.relaxation import (
        relaxation_tree,
        rounded_injections,
        solve_relaxation,
        vertex_groups,
    )

    park = load_park(ROWP)
    prob = _problem(park, 8.0, 400.0, -150.0)
    rel = solve_relaxation(prob)
    start = rounded_injections(prob, rel)
    assert start is not None
    pg, qg = start
    np.testing.assert_array_equal(pg, rel.p_mw / park.s_mva)
    tree = relaxation_tree(park)
    assert tree is not None
    sub, groups = vertex_groups(park, tree)
    lo, hi = np.asarray(prob.q_min_pu), np.asarray(prob.q_max_pu)
    q_rel = rel.q_mvar / park.s_mva
    shares, ups = 0.0, 0
    for g in groups:
        at_hi, at_lo = qg[sub[g]] == hi[sub[g]], qg[sub[g]] == lo[sub[g]]
        assert at_hi.all() or at_lo.all()  # the whole string at one limit
        ups += int(at_hi.all())
        shares += float(np.mean((q_rel[sub[g]] - lo[sub[g]]) / (hi[sub[g]] - lo[sub[g]])))
    assert ups == round(shares)
    outside = ~sub[groups].any(axis=0)  # turbines in no group keep the relaxation's Q
    np.testing.assert_array_equal(qg[outside], q_rel[outside])


def test_cli_starts_option() -> None:
    """--starts N prints the one-line report; a bad value is one clear line, exit 2."""
    from click.testing import CliRunner

    from windcli.cli import cli

    ok = CliRunner().invoke(cli, ["dispatch", "--case", "b", "--starts", "2"])
    assert ok.exit_code == 0, ok.output
    assert "starts: 2 (cold, share)" in ok.output
    ok = CliRunner().invoke(cli, ["dispatch", "--case", "b", "--starts", "thorough"])
    assert ok.exit_code == 0, ok.output  # the paper park: auto's one start, no report line
    for bad in ("0", "x", "1.5", "Thorough"):
        res = CliRunner().invoke(cli, ["dispatch", "--starts", bad])
        assert res.exit_code == 2
        assert "--starts" in res.output and "Traceback" not in res.output


def test_auto_retries_a_failed_first_start() -> None:
    """ "auto" tries the other starts where the first one did not end optimal on a large park
    (the ROWP inside the reach, with an iteration limit of 3 that no start meets: every start is
    reported, and the kept result is the cold one, as none is optimal); on the paper park it
    keeps the one start (a single dispatch there stays a sweep's step)."""
    ipm = get_solver("ipm")
    limited = SolveOptions(max_iter=3, extras={"starts": "auto"})
    out = ipm.solve(_problem(load_park(ROWP), 8.0, 0.9 * 74 * 8.0, 0.0), limited)
    rep = out.extra["starts"]
    assert rep["n"] == AUTO_STARTS
    assert set(rep["statuses"]) == {"iteration_limit"}
    assert out.status is SolverStatus.ITERATION_LIMIT and rep["best"] == "cold"
    assert out.objective == rep["objectives"][0]
    small = ipm.solve(_problem(PAPER, 0.5685, 2.5, 1.0), limited)
    assert small.status is SolverStatus.ITERATION_LIMIT and "starts" not in small.extra

"""Primal-dual warm start of our interior point method (issue 9, sec. 2).

A random walk of 200 consecutive requests and availabilities on the paper park (the walk of
benchmarks/bench_warmstart.py: request +-5 % of the available power per step, each Po +-5 % of
the rating), every step solved cold and warm from the previous warm result.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import bench_warmstart as walk

from windcli.core.status import SolverStatus
from windcli.network.park import load_park
from windcli.optimize.ipm.interface import IPMOptions, WarmStart
from windcli.optimize.ipm.serial import solve_ipm
from windcli.optimize.kkt import check_kkt

PARK = load_park()
#: tol 1e-12: at the default 1e-10 the objective itself is pinned only to ~1e-7 relative where
#: the request is nearly met (f ~ 1e-8 pu^2 against an objective scale of ~1e-2 at the start:
#: the stopping test is relative to the scaled problem), so two correct solves of the same
#: optimum could differ by more than the 1e-9 asked; at 1e-12 they agree to < 1e-9 (measured:
#: 8.8e-10 at worst over this walk)
OPTIONS = IPMOptions(tol=1e-12)


@pytest.fixture(scope="module")
def pairs() -> list[walk.Pair]:
    return walk.run(PARK, 200, 5, OPTIONS)


def test_warm_gives_the_cold_optimum(pairs: list[walk.Pair]) -> None:
    """Every step: warm and cold both optimal, and either the same optimum to 1e-9 relative in
    the objective, or two distinct local optima of this nonconvex problem (objectives apart by
    far more than the solvers' accuracy, points apart by > 1e-3 pu), each a KKT point by the
    shared checker. Nothing in between: a warm start that stopped short of the optimum fails."""
    distinct = 0
    for k, p in enumerate(pairs):
        assert p.cold.status is SolverStatus.OPTIMAL, f"step {k}: cold {p.cold.message}"
        assert p.warm.status is SolverStatus.OPTIMAL, f"step {k}: warm {p.warm.message}"
        rel = abs(p.warm.objective - p.cold.objective) / abs(p.cold.objective)
        if rel <= 1e-9:
            continue
        distinct += 1
        assert rel > 1e-5, f"step {k}: objectives differ by {rel:.1e}: neither equal nor distinct"
        assert np.max(np.abs(p.warm.x - p.cold.x)) > 1e-3, f"step {k}"
        problem = walk.problem_for(PARK, list(walk.random_walk(PARK, k + 1, 5))[k])
        for res in (p.cold, p.warm):
            # the checker's least-squares multipliers at the solver's point: 1e-8 (the solves
            # stop at 1e-12 in the IPM's own measure; the checker's active-set guess adds error)
            assert check_kkt(problem, res.x).worst < 1e-8, f"step {k}"
    # measured: 8 of the 200 steps end at another local optimum than the cold start's (the warm
    # chain stays on the branch of optima it is on); a guard against a warm start that wanders
    assert distinct <= 20


def test_warm_start_saves_iterations(pairs: list[walk.Pair]) -> None:
    """Measured on this walk: 5.4 warm against 10.7 cold (0.51) before the active-set phase,
    0.41 with it (4.40 against 10.73); the target is <= 0.6."""
    cold = np.mean([p.cold.iterations for p in pairs])
    warm = np.mean([p.warm.iterations + p.warm.warm_iterations_discarded for p in pairs])
    assert warm <= 0.6 * cold
    assert all(p.warm.warm_start in ("active_set", "used", "restarted") for p in pairs[1:])
    assert pairs[0].warm.warm_start == "cold"  # the first step has no previous solution


def test_warm_from_the_solution_itself_stops_at_once() -> None:
    step = next(iter(walk.random_walk(PARK, 1, 5)))
    problem = walk.problem_for(PARK, step)
    cold = solve_ipm(problem, OPTIONS)
    again = solve_ipm(problem, OPTIONS, warm_start=cold.warm())
    assert again.warm_start == "active_set"
    assert again.iterations <= 2
    assert again.objective == pytest.approx(cold.objective, rel=1e-9)
    # the interior point warm start alone (the phase off) stops at once too
    ipm = solve_ipm(problem, replace(OPTIONS, warm_active_set=False), warm_start=cold.warm())
    assert ipm.warm_start == "used"
    assert ipm.iterations <= 2
    assert ipm.objective == pytest.approx(cold.objective, rel=1e-9)


def test_a_bad_warm_start_restarts_cold() -> None:
    """A warm start far from the solution with absurd multipliers: the warm attempt is given
    warm_max_iter iterations, then the method restarts cold and says so."""
    step = next(iter(walk.random_walk(PARK, 1, 5)))
    problem = walk.problem_for(PARK, step)
    cold = solve_ipm(problem)
    n, m = problem.n, problem.m_eq
    bad = WarmStart(
        x=problem.x_upper.clip(-10, 10),  # every variable at its upper bound (or 10)
        lam_eq=np.full(m, 1e8),
        z_lower=np.full(n, 1e8),
        z_upper=np.zeros(n),
    )
    # the interior point warm start's own restart (the active-set phase has its test in
    # tests/optimize/test_active_set.py)
    res = solve_ipm(problem, IPMOptions(warm_max_iter=3, warm_active_set=False), warm_start=bad)
    assert res.warm_start == "restarted"
    assert res.warm_iterations_discarded == 3
    assert res.status is SolverStatus.OPTIMAL
    assert res.objective == cold.objective  # the cold run itself, bit for bit
    assert res.iterations == cold.iterations

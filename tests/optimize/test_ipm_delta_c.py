"""The lowered dual regularisation (windcli/optimize/ipm/rules.py, ``step_misses_linearisation``
and ``lowered_delta_c``; docs/ipm.md, "Rating rows with the machine capability"): the rule on
floats and on a batch axis alike, the floor, and that a problem whose steps meet their
linearisation keeps delta_c = 1e-9 (the recorded histories, tests/optimize/test_ipm_histories.py,
hold its iterations bit for bit)."""

from __future__ import annotations

import numpy as np
import pytest
from ipm_histories import CASES

from windcli.optimize.ipm import rules
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.serial import solve_ipm

TOL = 1e-10


def test_the_rule_asks_for_a_miss_an_inertia_correction_and_an_infeasibility() -> None:
    # (miss_l1, c_l1, feas, delta_w): missed by 1e-2 of c with delta_w > 0 and feas > tol
    assert rules.step_misses_linearisation(1e-4, 1e-2, 1e-6, TOL, 1e-4)
    assert not rules.step_misses_linearisation(1e-6, 1e-2, 1e-6, TOL, 1e-4)  # 1e-4 of c
    assert not rules.step_misses_linearisation(1e-4, 1e-2, 1e-6, TOL, 0.0)  # no correction
    assert not rules.step_misses_linearisation(1e-4, 1e-2, 1e-11, TOL, 1e-4)  # feasible


def test_the_rule_is_one_over_a_batch_axis() -> None:
    miss = np.array([1e-4, 1e-6, 1e-4, 1e-4])
    c_l1 = np.full(4, 1e-2)
    feas = np.array([1e-6, 1e-6, 1e-6, 1e-11])
    dw = np.array([1e-4, 1e-4, 0.0, 1e-4])
    got = rules.step_misses_linearisation(miss, c_l1, feas, TOL, dw)
    rows = zip(miss, c_l1, feas, dw, strict=True)
    want = [rules.step_misses_linearisation(a, c, f, TOL, w) for a, c, f, w in rows]
    assert list(got) == want == [True, False, False, False]


def test_delta_c_falls_a_hundredfold_to_its_floor() -> None:
    assert rules.lowered_delta_c(1e-9, 1e-13) == pytest.approx(1e-11, rel=1e-15)
    assert rules.lowered_delta_c(1e-12, 1e-13) == 1e-13
    assert rules.lowered_delta_c(1e-13, 1e-13) == 1e-13


@pytest.mark.parametrize("name", ["hs071", "paper_b", "generated_3x4"])
def test_steps_that_meet_their_linearisation_keep_delta_c(name: str) -> None:
    res = solve_ipm(CASES[name]())
    assert res.status.success
    assert res.stats["delta_c"] == IPMOptions().delta_c
    off = solve_ipm(CASES[name](), IPMOptions(lower_delta_c=False))
    assert off.iterations == res.iterations and np.array_equal(off.x, res.x)

"""The relaxation's cone program (windcli/dispatch/relaxation_cone.py) on problems with known
optima: the rows' signs, the cones' layout and the objective's constant."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from windcli.dispatch.relaxation_cone import ConeProgram, lin

#: Clarabel at 1e-10 on objectives of order 1: 1e-8 leaves a hundredfold margin
TOL = 1e-8


def test_projection_onto_a_disc() -> None:
    """min ||z - (1, 2)||^2 over ||z|| <= 1: z = (1, 2)/sqrt(5), value (sqrt(5) - 1)^2."""
    prog = ConeProgram()
    z = prog.variable(2)
    one = prog.variable()
    prog.eq(one - 1.0)
    prog.cones(one, [z[0], z[1]])
    prog.minimise_square(1.0, z - np.array([1.0, 2.0]))
    status, value, x = prog.solve(1.0, 1e-10, 100)
    assert status == "optimal" and x is not None
    assert value == pytest.approx((math.sqrt(5) - 1) ** 2, abs=TOL)
    assert z.value(x) == pytest.approx(np.array([1.0, 2.0]) / math.sqrt(5), abs=1e-6)


def test_rows_keep_their_signs_and_the_scale_only_scales() -> None:
    """min 3 (a + b - 4)^2 + (a - b)^2 with a >= 3, b == 0.5 a: a = 3 (its bound), b = 1.5,
    value 3 (0.5)^2 + 1.5^2 = 3; the objective times 10 gives 10 times the value."""
    prog = ConeProgram()
    ab = prog.variable(2, nonneg=True)
    a, b = ab[0], ab[1]
    prog.ge(a - 3.0)
    prog.eq(lin(sp.csr_matrix([[0.5, -1.0]]), ab))
    prog.minimise_square(3.0, a + b - 4.0)
    prog.minimise_square(1.0, a - b)
    for scale in (1.0, 10.0):
        status, value, x = prog.solve(scale, 1e-10, 100)
        assert status == "optimal" and x is not None
        assert value / scale == pytest.approx(3.0, abs=TOL)
        assert ab.value(x) == pytest.approx([3.0, 1.5], abs=1e-6)


def test_an_infeasible_program_says_so() -> None:
    prog = ConeProgram()
    y = prog.variable()
    prog.ge(y - 2.0)
    prog.ge(1.0 - y)
    prog.minimise_square(1.0, y)
    status, _, x = prog.solve(1.0, 1e-10, 100)
    assert status.startswith("infeasible") and x is None

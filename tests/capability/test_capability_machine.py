"""DFIG machine capability (windcli/turbine/capability.py) against an independent derivation.

The reference solves the lossless equivalent circuit directly in complex phasors: for a stator
reactive power Q_s it computes I_s, I_r and V_r from the circuit equations (not from the circle
formulas the module uses) and finds the largest and least feasible Q_s by bisection; the
grid-side converter's share is added on top. Three slips x three terminal voltages.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from windcli.core.errors import InputError
from windcli.turbine.capability import (
    CapabilityArrays,
    SpeedLine,
    inequalities,
    load_capability,
    q_range,
    speed_line,
    turbine_chart,
    wind_for_available_power,
)
from windcli.turbine.model import load_turbine_model

MODEL = load_turbine_model("paper-660kW")
CAP = load_capability(MODEL)


def _arrays(slip: float, n: int = 1) -> CapabilityArrays:
    """Constant slip: omega_r(P) = 1 - s for every P."""
    return CapabilityArrays.of([CAP] * n, SpeedLine(np.full(n, 1.0 - slip), np.zeros(n)))


def _circuit_ok(p_s: float, q_s: float, v: float, s: float) -> bool:
    """Every machine limit at stator output P_s + j Q_s, from the circuit equations."""
    xm, xss, xrr = CAP.x_m_pu, CAP.x_ss, CAP.x_rr
    i_out = complex(p_s, q_s).conjugate() / v  # S = V conj(I), V real
    i_s = -i_out  # motor convention in the circuit
    i_r = (v / 1j - xss * i_s) / xm  # V_s = j (X_ss I_s + X_m I_r)
    v_r = 1j * s * (xrr * i_r + xm * i_s)  # V_r / s = j (X_rr I_r + X_m I_s), R_r = 0
    return abs(i_s) <= CAP.i_s_max_pu and abs(i_r) <= CAP.i_r_max_pu and abs(v_r) <= CAP.v_r_max_pu


def _circuit_q_range(p_t: float, v: float, s: float) -> tuple[float, float] | None:
    """The turbine's Q range by bisection on the circuit, None where no Q is feasible."""
    p_s = p_t / (1.0 - s)  # lossless: P_t = P_s + P_r, P_r = -s P_s
    grid = np.linspace(-3.0, 3.0, 6001)
    ok = [q for q in grid if _circuit_ok(p_s, q, v, s)]
    if not ok or abs(p_t - p_s) > CAP.s_g_max_pu:
        return None
    inside = ok[len(ok) // 2]

    def edge(outside: float) -> float:
        a, b = inside, outside
        for _ in range(80):
            m = 0.5 * (a + b)
            if _circuit_ok(p_s, m, v, s):
                a = m
            else:
                b = m
        return a

    g = math.sqrt(CAP.s_g_max_pu**2 - (p_t - p_s) ** 2)
    return edge(-3.0) - g, edge(3.0) + g


@pytest.mark.parametrize("slip", [0.05, -0.1, -0.3])
@pytest.mark.parametrize("v", [0.95, 1.0, 1.05])
def test_q_range_matches_the_circuit(slip: float, v: float) -> None:
    # 1e-9 pu: the bisection halves a 3 pu bracket 80 times; the formulas are exact.
    # P = 0.5 pu keeps the rotor power |s| P_s within the converter's 0.1515 pu at s = -0.3
    p_t = 0.5
    rng = q_range(_arrays(slip), [p_t], v)
    ref = _circuit_q_range(p_t, v, slip)
    if ref is None:
        # s = -0.3 at 1.05 pu needs |V_r| ~ 0.3 * (X_m/X_ss) * 1.05 = 0.311 > 0.290 pu
        assert (slip, v) == (-0.3, 1.05)
        assert not rng.feasible[0]
        return
    lo, hi = ref
    assert rng.feasible[0]
    assert rng.q_min_pu[0] == pytest.approx(lo, abs=1e-9)
    assert rng.q_max_pu[0] == pytest.approx(hi, abs=1e-9)


def test_rotor_voltage_binds_only_at_large_slip() -> None:
    names = [q_range(_arrays(s), [0.5], 1.0).limit_q_max[0] for s in (0.05, -0.1, -0.3)]
    assert names == ["rotor_current", "rotor_current", "rotor_voltage"]
    assert q_range(_arrays(-0.1), [0.5], 1.0).limit_q_min[0] == "stator_current"


def test_converter_power_limit_makes_a_point_infeasible() -> None:
    # s = -0.3, P = 0.8 pu: the rotor power P - P/1.3 = 0.185 pu exceeds the converter's 0.1515
    rng = q_range(_arrays(-0.3), [0.8], 1.0)
    assert not rng.feasible[0]
    assert np.isnan(rng.q_max_pu[0])


def test_hand_derived_point() -> None:
    """P = 0.5 pu, s = -0.1, V = 1 (machine pu), by hand:

    P_s = 0.5 / 1.1 = 0.454545, P_r = 0.045455, converter G = sqrt(0.151515^2 - 0.045455^2)
    = 0.144537; stator: Q_s >= -sqrt(1 - 0.454545^2) = -0.890724; rotor current: centre
    -1/2.3461 = -0.426239, radius 2.3161/2.3461 * 1.1 = 1.085934, Q_s <= -0.426239 +
    sqrt(1.085934^2 - 0.454545^2) = 0.559985. Q in [-1.035261, 0.704522].
    """
    rng = q_range(_arrays(-0.1), [0.5], 1.0)
    # 2e-6 pu: the hand arithmetic above carries six decimals
    assert rng.q_converter_max_pu[0] == pytest.approx(0.144537, abs=2e-6)
    assert rng.q_min_pu[0] == pytest.approx(-1.035261, abs=2e-6)
    assert rng.q_max_pu[0] == pytest.approx(0.704522, abs=2e-6)


@settings(max_examples=40, deadline=None)
@given(
    p=st.floats(0.3, 0.95),
    q=st.floats(-0.6, 0.6),
    v=st.floats(0.9, 1.1),
    a=st.floats(1.0, 1.4),
    b=st.floats(-0.4, 0.0),
)
def test_derivatives_match_finite_differences(
    p: float, q: float, v: float, a: float, b: float
) -> None:
    arr = CapabilityArrays.of([CAP], SpeedLine(np.array([a]), np.array([b])))
    if abs(1.0 - (a + b * p)) < 0.02:  # the rotor voltage circle is singular at s = 0
        return
    # only where the functions are smooth: inside every circle and the converter's P limit
    # (outside, the floors that keep sqrt finite take over: the point is infeasible anyway)
    for dp in (-1e-5, 0.0, 1e-5):
        for dv in (-1e-5, 0.0, 1e-5):
            if not q_range(arr, [p + dp], v + dv).feasible[0]:
                return
    x = np.array([p, q, v])
    f = inequalities(arr, *([xi] for xi in x))
    eps = 1e-6
    for j in range(3):
        d = np.zeros(3)
        d[j] = eps
        fp = inequalities(arr, *([xi] for xi in x + d))
        fm = inequalities(arr, *([xi] for xi in x - d))
        fd = (fp.h - fm.h) / (2 * eps)
        # central differences: O(eps^2) truncation times the third derivatives, plus
        # round-off 1e-16/eps; 1e-5 relative covers both on this domain
        assert np.allclose(fd, f.grad[:, :, j], rtol=1e-5, atol=1e-6)
        if j == 0:
            g = (fp.grad - fm.grad) / (2 * eps)
            assert np.allclose(g[:, :, 0], f.hess[:, :, 0], rtol=1e-4, atol=1e-5)
            assert np.allclose(g[:, :, 2], f.hess[:, :, 1], rtol=1e-4, atol=1e-5)
        if j == 2:
            g = (fp.grad - fm.grad) / (2 * eps)
            assert np.allclose(g[:, :, 2], f.hess[:, :, 2], rtol=1e-4, atol=1e-5)


def test_inequalities_are_the_range() -> None:
    # h <= 0 exactly on [q_min, q_max]: at the ends the binding row is zero
    arr = _arrays(-0.1)
    rng = q_range(arr, [0.7], 1.02)
    for q, rows in ((rng.q_max_pu[0], slice(0, 3)), (rng.q_min_pu[0], slice(3, 6))):
        h = inequalities(arr, [0.7], [q], [1.02]).h[0]
        assert max(h[rows]) == pytest.approx(0.0, abs=1e-12)
        assert np.all(h <= 1e-12)


def test_speed_line_is_the_deloaded_line() -> None:
    from windcli.turbine.operating import deloaded_point, optimum_point

    w0, po, _ = optimum_point(MODEL, [12.0])
    w1, _, p1 = deloaded_point(MODEL, [12.0], [20.0], w0, po)
    line = speed_line(MODEL, [12.0], [20.0])
    assert line.omega_pu(po)[0] == pytest.approx(w0[0], abs=1e-12)
    assert line.omega_pu(p1)[0] == pytest.approx(w1[0], abs=1e-12)


def test_wind_for_available_power_inverts_the_power_curve() -> None:
    from windcli.turbine.operating import optimum_point

    u = wind_for_available_power(MODEL, [0.5685, 0.3])
    _, po, _ = optimum_point(MODEL, u)
    # bisection to 2^-60 of the wind range: far below 1e-9 MW
    assert po * MODEL.rated_power_mw == pytest.approx([0.5685, 0.3], abs=1e-9)
    assert u[0] == pytest.approx(12.0, abs=1e-6)


def test_turbine_chart_and_paper_box() -> None:
    chart = turbine_chart(MODEL, 12.0, (0.95, 1.0, 1.05), n_points=5)
    # at Po(12 m/s) = 0.5685 MW and 1 pu the machine reaches about the paper's +-0.28 MVAr box
    # overexcited (0.300) and more underexcited (-0.495); higher voltage widens both ends.
    # (0.301 / -0.496 before the rotor radius was calibrated on the electrical Po: the slip at
    # Po moved from -0.1008 to -0.0957, docs/turbine.md "Rotor loss")
    assert chart.q_max_mvar[1, -1] == pytest.approx(0.2999, abs=1e-4)
    assert chart.q_min_mvar[1, -1] == pytest.approx(-0.4947, abs=1e-4)
    assert np.all(np.diff(chart.q_max_mvar[:, -1]) > 0)
    assert np.all(np.diff(chart.q_min_mvar[:, -1]) < 0)


def test_turbine_chart_rejects_a_stopped_turbine() -> None:
    with pytest.raises(InputError, match="cut-in"):
        turbine_chart(MODEL, 2.0)

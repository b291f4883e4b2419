"""The turbine model: Cp (11)-(12), the optimum curve (10), (14)-(16), the deloaded points and line
(17)-(23), the steady-state pitch (24)-(25) and the deload search."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from windcli.core.errors import InputError
from windcli.dispatch import resolve_availability
from windcli.network.park import load_park
from windcli.turbine import load_turbine_model, operating_points, smallest_deload_pct
from windcli.turbine.aero import (
    aerodynamic_power_pu,
    cp_max,
    k_opt_pu,
    k_opt_si,
    lambda_opt,
    optimum_power_pu,
    optimum_speed_pu,
    power_coefficient,
    rated_wind_ms,
)
from windcli.turbine.losses import rotor_loss_of_output_pu, rotor_loss_pu
from windcli.turbine.model import model_from_dict, model_names
from windcli.turbine.operating import (
    deloaded_line_pu,
    deloaded_point,
    deloaded_power_eq23,
    optimum_point,
    optimum_speed_power,
    speed_reference_pu,
)

MODEL = load_turbine_model()
PO_12_MW = 0.5685  # the paper, sec. III-A
#: the rotor copper loss at Po(12 m/s), V = 1 pu, Q = 0.28 MVAr (windcli.turbine.losses): what the
#: rotor takes on top of the electrical Po (docs/turbine.md, "Rotor loss"), measured 5.314 kW
LOSS_12_MW = 0.005314


def cp_by_hand(lam: float, beta: float) -> float:
    inv = 1 / (lam + 0.08 * beta) - 0.035 / (beta**3 + 1)
    return 0.22 * (116 * inv - 0.4 * beta - 5) * math.exp(-12.5 * inv)


@pytest.mark.parametrize(
    ("lam", "beta", "expected"),
    [
        # hand-computed from (11)-(12): 1/lambda_i = 1/6 - 0.035 = 0.131667,
        # 0.22 (15.2733 - 5) e^-1.64583 = 0.22 * 10.2733 * 0.192852 = 0.4359
        (6.0, 0.0, 0.4359),
        # 1/lambda_i = 1/10.16 - 0.035/9 = 0.094536; 0.22 (10.9662 - 0.8 - 5) e^-1.18170
        # = 0.22 * 5.1662 * 0.306756 = 0.3486
        (10.0, 2.0, 0.3486),
        # 1/lambda_i = 1/5.4 - 0.035/126 = 0.184907; 0.22 (21.4493 - 2 - 5) e^-2.31134
        # = 0.22 * 14.4493 * 0.099128 = 0.3151
        (5.0, 5.0, 0.3151),
    ],
)
def test_cp_hand_points(lam: float, beta: float, expected: float) -> None:
    got = float(power_coefficient(lam, beta))
    assert got == pytest.approx(cp_by_hand(lam, beta), rel=1e-14)  # same formula, round-off only
    assert got == pytest.approx(expected, abs=1e-4)  # the hand values are rounded to 4 digits


def test_cp_maximum() -> None:
    # the figures: Cp max about 0.438 at lambda about 6.32 (beta = 0)
    assert cp_max() == pytest.approx(0.43821, abs=1e-5)
    assert lambda_opt() == pytest.approx(6.3250, abs=1e-3)
    lam = np.linspace(2, 14, 2001)
    assert power_coefficient(lam, 0.0).max() <= cp_max() + 1e-12  # the grid cannot beat the max
    betas = np.linspace(0, 30, 301)
    assert power_coefficient(lambda_opt(), betas).max() <= cp_max() + 1e-12


def test_calibration_reproduces_the_paper_power() -> None:
    # the electrical Po (after the rotor loss) is the paper's: the radius is solved for it (six
    # fixed-point passes contracting by ~0.005: round-off only)
    _, po, _ = optimum_point(MODEL, 12.0)
    assert float(po) * MODEL.rated_power_mw == pytest.approx(PO_12_MW, abs=1e-9)
    p_mec = float(optimum_power_pu(MODEL, 12.0)) * MODEL.rated_power_mw
    loss = float(rotor_loss_pu(MODEL, p_mec / 0.66, optimum_speed_pu(MODEL, 12.0))) * 0.66
    assert p_mec == pytest.approx(PO_12_MW + loss, abs=1e-12)
    assert loss == pytest.approx(LOSS_12_MW, abs=1e-6)  # printed to the W
    # 19.75 m without the loss (the rotor takes 0.93 % more): 19.845 m
    assert MODEL.rotor_radius_m == pytest.approx(19.8447, abs=1e-4)
    assert MODEL.diameter_printed_m == 22.0
    omega = float(optimum_speed_pu(MODEL, 12.0))
    assert omega * 1500 == pytest.approx(1643.5, abs=0.1)  # about 1650 rpm (issue 4)
    assert "calibrated" in MODEL.describe_calibration()


def test_rotor_loss_formula_and_its_inverse() -> None:
    # R_r |i_r|^2 by hand at the reference: i_qr = X_ss P_s/(X_m V), i_dr = (X_ss Q + V^2)/(X_m V)
    xss, xm = MODEL.xs_pu + MODEL.xm_pu, MODEL.xm_pu
    p_mec, w, q = 0.87, 1.1, 0.28 / 0.66
    by_hand = MODEL.rr_pu * ((xss * p_mec / w / xm) ** 2 + ((xss * q + 1.0) / xm) ** 2)
    assert float(rotor_loss_pu(MODEL, p_mec, w)) == pytest.approx(by_hand, rel=1e-14)
    # the loss of an output: L = loss(P + L) (the quadratic's root; round-off only)
    out = p_mec - by_hand
    assert float(rotor_loss_of_output_pu(MODEL, out, w)) == pytest.approx(by_hand, rel=1e-12)
    # the loss grows with Q over the paper's box (i_dr >= 0 there): the reference is its top
    qs = np.linspace(-0.28, 0.28, 29) / 0.66
    assert (np.diff(rotor_loss_pu(MODEL, p_mec, w, qs)) > 0).all()


def test_k_opt_and_p_opt_agree() -> None:
    """P_opt (10) at the optimum speed equals k_opt omega^3 (14)-(15), in SI and in pu."""
    u = np.array([5.0, 8.0, 12.0])
    omega = optimum_speed_pu(MODEL, u)
    p10 = optimum_power_pu(MODEL, u)
    np.testing.assert_allclose(k_opt_pu(MODEL) * omega**3, p10, rtol=1e-12)  # round-off only
    omega_t = omega * MODEL.omega_turbine_base_rad_s
    np.testing.assert_allclose(
        k_opt_si(MODEL) * omega_t**3 / 660e3, p10, rtol=1e-12
    )  # round-off only
    np.testing.assert_allclose(aerodynamic_power_pu(MODEL, omega, 0.0, u), p10, rtol=1e-12)


def test_rated_wind_and_limits() -> None:
    assert rated_wind_ms(MODEL) == pytest.approx(12.573, abs=1e-3)  # P_opt = 660 kW
    # the paper's turbine runs from 4.238 m/s, above its 4 m/s cut-in: below it the rotor at its
    # minimum speed 0.75 pu gives no more than its rotor loss (docs/turbine.md, "Speed window")
    assert MODEL.run_from_ms == pytest.approx(4.238, abs=1e-3)
    w0, po, beta0 = optimum_point(MODEL, [4.2, MODEL.run_from_ms, 12.0, 14.0, 25.0, 25.1])
    assert np.isnan(po[[0, 5]]).all()  # below the speed window's start, above cut-out: stopped
    assert po[1] > 0 and beta0[1] == 0.0
    np.testing.assert_allclose(po[3:5], 1.0)  # capped at 660 kW above rated wind
    assert (w0[1:5] <= MODEL.speed_max_pu).all()
    assert (beta0[3:5] > 0).all()  # pitch limits the power above rated wind


def test_optimum_speed_power_is_the_optimum_point_without_its_pitch() -> None:
    # the available power's path (no pitch scan) and the optimum point's agree bit for bit on
    # every segment: stopped below the window and above cut-out, speed-min, MPPT, rated
    u = np.concatenate([[3.0, 4.2, MODEL.run_from_ms, 25.0, 25.1], np.linspace(4.3, 24.9, 207)])
    w0, po, beta0 = optimum_point(MODEL, u)
    w0_fast, po_fast = optimum_speed_power(MODEL, u)
    np.testing.assert_array_equal(w0_fast, w0)
    np.testing.assert_array_equal(po_fast, po)
    assert (beta0[(u > 14.0) & (u <= 25.0)] > 0).all() and np.isnan(po_fast[[0, 1, 4]]).all()


def test_deloaded_line_end_points() -> None:
    # winds on the optimum-lambda segment (the speed window's low end, 0.75 pu, holds to
    # 8.21 m/s): there the paper's (20), (22) hold; below it omega_r0 is speed_min, not on (14)
    u = np.array([8.5, 10.0, 12.0])
    w0, po, _ = optimum_point(MODEL, u)
    w1, w1_free, p1 = deloaded_point(MODEL, u, 20.0, w0, po)
    np.testing.assert_allclose(deloaded_line_pu(w0, w0, w1, po, p1), po, rtol=1e-14)
    np.testing.assert_allclose(deloaded_line_pu(w1, w0, w1, po, p1), p1, rtol=1e-14)
    np.testing.assert_allclose(p1, 0.8 * po, rtol=1e-14)  # (18)-(19)
    # at beta = 0 over-speeding gives P1 plus the rotor loss it costs (our reading of (20);
    # the bisection converges to ~1e-15)
    loss1 = rotor_loss_of_output_pu(MODEL, p1, w1_free)
    np.testing.assert_allclose(aerodynamic_power_pu(MODEL, w1_free, 0.0, u), p1 + loss1, rtol=1e-9)
    # without the loss the unlimited points lie on one P = k_op1 omega^3 (20), (22); with it
    # (its Q part is the same at every speed) k_op1 moves by 0.8 % between 8.5 and 12 m/s
    # (measured; 2.8 % from 6 m/s on the paper's line without the speed window); 4 % tells that
    # from a deloaded point off the reading of (20)
    k_op1 = (p1 + loss1) / w1_free**3
    assert np.ptp(k_op1) / k_op1[0] < 0.04
    ratio = w1_free / w0
    w = np.linspace(0, 1, 5)[:, None] * (w1_free - w0) + w0
    np.testing.assert_allclose(
        deloaded_power_eq23(w, w0, po, 0.8, ratio),
        deloaded_line_pu(w, w0, w1_free, po, p1),
        rtol=1e-12,
    )  # (23) is (17) rewritten; round-off only
    # 12 m/s needs 1.50 pu for the unlimited point: the line ends at the 1.2 pu limit
    assert w1_free[2] == pytest.approx(1.4966, abs=1e-4)
    assert w1[2] == MODEL.speed_max_pu


def test_operating_points_at_12_ms() -> None:
    po = PO_12_MW
    op = operating_points(MODEL, [12.0] * 3, [po, 0.9 * po, 0.8 * po])
    np.testing.assert_allclose(op.omega_ref_pu, [1.0957, 1.1478, 1.2], atol=1e-4)
    np.testing.assert_allclose(op.pitch_deg, [0.0, 2.1575, 5.1380], atol=1e-4)
    # the rotor takes the set-point plus its loss (the tolerance)
    np.testing.assert_allclose(op.p_aero_mw, op.p_set_mw + op.rotor_loss_mw, rtol=1e-6)
    assert op.rotor_loss_mw[0] == pytest.approx(LOSS_12_MW, abs=1e-6)
    assert op.speed_limited.all() and not op.curve_moved.any()
    np.testing.assert_allclose(op.t_mec_pu * op.omega_ref_pu, op.p_aero_mw / 0.66, rtol=1e-12)


def test_paper_monotonicity_where_speed_limited() -> None:
    """At 12 m/s: a lower set-point gives a higher speed reference and a larger pitch angle."""
    p = np.linspace(PO_12_MW, 0.8 * PO_12_MW, 41)
    op = operating_points(MODEL, np.full(p.size, 12.0), p)
    assert (np.diff(op.omega_ref_pu) > 0).all()
    assert (np.diff(op.pitch_deg) > 0).all()


def test_pitch_is_not_monotonic_on_the_unlimited_line() -> None:
    """Documented finding (docs/turbine.md): where the deloaded point is reached below the speed
    limit, beta is 0 at both ends of the line by construction, so it cannot rise all the way."""
    po_8 = float(optimum_point(MODEL, 8.0)[1]) * 0.66  # 0.16648 MW (at speed_min 0.75 pu)
    p = np.linspace(po_8, 0.8 * po_8, 21)
    op = operating_points(MODEL, np.full(p.size, 8.0), p)
    assert not op.speed_limited.any()
    assert (np.diff(op.omega_ref_pu) > 0).all()  # the speed reference does rise
    assert op.pitch_deg[-1] == pytest.approx(0.0, abs=1e-9)
    assert op.pitch_deg.max() > 3.0


def test_deload_search_smallest_curve() -> None:
    po = np.full(5, PO_12_MW)
    p = np.array([0.5, 0.8, 0.75, 0.7, 0.69]) * PO_12_MW
    d = smallest_deload_pct(MODEL, po, p, 20.0)
    np.testing.assert_array_equal(d[1:], [20.0, 25.0, 30.0, 35.0])
    assert d[0] == 50.0
    assert np.isnan(smallest_deload_pct(MODEL, po[:1], [0.1 * PO_12_MW], 20.0)).all()
    op = operating_points(MODEL, [12.0], [0.7 * PO_12_MW])
    assert op.curve_moved[0] and op.deload_pct[0] == 30.0
    p_mec = 0.7 * PO_12_MW + float(op.rotor_loss_mw[0])
    assert float(op.p_aero_mw[0]) == pytest.approx(p_mec, rel=1e-6)


#: the winds at which the paper's turbine runs (from 4.238 m/s, docs/turbine.md "Speed window")
RUNNING_MS = st.floats(MODEL.run_from_ms, 25.0)


@settings(max_examples=60, deadline=None)
@given(
    u=RUNNING_MS,
    frac=st.floats(0.0, 1.0),
    deload=st.sampled_from([0.0, 10.0, 20.0, 35.0]),
)
def test_steady_state_meets_the_set_point(u: float, frac: float, deload: float) -> None:
    _, po, _ = optimum_point(MODEL, u)
    p_set = float(po) * (1 - frac * deload / 100) * MODEL.rated_power_mw
    op = operating_points(MODEL, [u], [p_set], deload)
    p_mec = p_set + float(op.rotor_loss_mw[0])  # the rotor takes the set-point and its loss
    assert float(op.p_aero_mw[0]) == pytest.approx(p_mec, rel=1e-6)  # the tolerance
    assert 0.0 <= float(op.pitch_deg[0]) <= MODEL.pitch_max_deg
    assert float(op.omega_r0_pu[0]) - 1e-12 <= float(op.omega_ref_pu[0]) <= MODEL.speed_max_pu
    assert float(op.p1_mw[0]) - 1e-9 <= p_set <= float(op.po_mw[0]) + 1e-9
    # the speed reference lies on the deloaded line (17)
    if op.omega_r1_pu[0] > op.omega_r0_pu[0]:
        line = deloaded_line_pu(
            op.omega_ref_pu, op.omega_r0_pu, op.omega_r1_pu, po, op.p1_mw / 0.66
        )
        assert float(line[0]) * 0.66 == pytest.approx(p_set, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(u=RUNNING_MS, a=st.floats(0.0, 1.0), b=st.floats(0.0, 1.0))
def test_lower_set_point_higher_speed(u: float, a: float, b: float) -> None:
    po = float(optimum_point(MODEL, u)[1]) * 0.66
    p = np.array([1 - 0.2 * min(a, b), 1 - 0.2 * max(a, b)]) * po
    op = operating_points(MODEL, [u, u], p)
    assert op.omega_ref_pu[1] >= op.omega_ref_pu[0] - 1e-12


def test_speed_reference_inverts_the_line() -> None:
    w = speed_reference_pu([0.5, 0.45], 1.0, 1.2, 0.5, 0.4)
    np.testing.assert_allclose(w, [1.0, 1.1])
    np.testing.assert_allclose(speed_reference_pu(0.45, 1.2, 1.2, 0.5, 0.4), 1.2)  # vertical


def test_bad_input() -> None:
    with pytest.raises(InputError, match="wind speed"):
        operating_points(MODEL, [-1.0])
    with pytest.raises(InputError, match="at most Po"):
        operating_points(MODEL, [12.0], [0.6])
    with pytest.raises(InputError, match="stopped"):
        operating_points(MODEL, [3.0], [0.1])
    with pytest.raises(InputError, match="largest deloaded curve"):
        operating_points(MODEL, [12.0], [0.05])
    with pytest.raises(InputError, match="P1"):
        operating_points(MODEL, [12.0], [0.4], search=False)
    with pytest.raises(InputError, match="paper-660kW"):
        load_turbine_model("no-such-turbine")
    op = operating_points(MODEL, [3.0, 26.0])
    assert op.state() == ["stopped", "stopped"]
    assert op.row(0)["pitch_deg"] is None


def test_model_file_errors() -> None:
    doc = {"turbine": {"name": "x"}, "rotor": {"cut_in_ms": 4.0}}
    with pytest.raises(InputError, match="cut_out_ms"):
        model_from_dict(doc)
    assert "paper-660kW" in model_names()


def test_dispatch_power_curve_from_the_model() -> None:
    park = load_park()
    av = resolve_availability(park, wind_ms=[12.0])
    np.testing.assert_allclose(av.p_max_mw, PO_12_MW, atol=1e-4)  # the tolerance
    np.testing.assert_allclose(av.p_min_mw, 0.4548, atol=1e-4)  # Table II's far turbines
    av = resolve_availability(park, wind_ms=[3.0, 8.0, 12.0, 14.0, 30.0])
    assert av.stopped is not None and av.stopped.tolist() == [True, False, False, False, True]
    np.testing.assert_allclose(av.p_max_mw[[0, 4]], 0.0)
    assert av.p_max_mw[3] == pytest.approx(0.66)


def _pitch_full_scan(model, w, u, p):
    """steady_state_pitch_deg as it was: the scan and the bisection for every element."""
    from windcli.turbine.aero import aerodynamic_power_pu
    from windcli.turbine.operating import BISECTION_STEPS, PITCH_SCAN_STEP_DEG

    step = PITCH_SCAN_STEP_DEG
    grid = np.arange(0.0, model.pitch_max_deg + 0.5 * step, step)
    excess = aerodynamic_power_pu(model, w[:, None], grid[None, :], u[:, None]) - p[:, None]
    crossed = excess <= 1e-12 * np.abs(p[:, None])
    first = np.argmax(crossed, axis=1)
    found = crossed[np.arange(len(p)), first]
    lo, hi = grid[np.maximum(first - 1, 0)], grid[first]
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        above = aerodynamic_power_pu(model, w, mid, u) > p
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    return np.where(found, np.where(first == 0, 0.0, hi), np.nan)


def test_pitch_scans_only_where_needed_with_the_same_bits() -> None:
    """The scan runs only where beta = 0 does not reach P; the results are those of the scan
    over every element, bit for bit (NaN where no pitch reaches P or an input is NaN)."""
    from windcli.turbine.operating import steady_state_pitch_deg

    model = load_turbine_model(load_park(None).turbine_model[0])
    rng = np.random.default_rng(5)
    n = 3000
    u = rng.uniform(0.0, 30.0, n)
    w = rng.uniform(0.5, 1.3, n)
    p = rng.uniform(-0.1, 1.2, n)
    u[::97] = np.nan
    got = steady_state_pitch_deg(model, w, u, p)
    want = _pitch_full_scan(model, w, u, p)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.sum(got > 0) > 100 and np.sum(got == 0) > 100 and np.isnan(got).any()

"""The fifth-order DFIG (windcli.dynamics.machines.fifth_order, ``--dfig fifth-order``): flat start,
the third-order model's steady states, the energy balance with the stator field, the step it
needs, and the CLI option."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli
from windcli.dispatch.problem import Weights
from windcli.dynamics.dae import _tile_params, turbine_params
from windcli.dynamics.events import RequestEvent, WindSchedule
from windcli.dynamics.machines import fifth_order as f5
from windcli.dynamics.machines.third_order import OMEGA_B_RAD_S
from windcli.dynamics.result import SimulationResult
from windcli.dynamics.simulate import simulate
from windcli.dynamics.summary import energy_balance
from windcli.network.park import load_park

PAPER_REQUEST = RequestEvent(5.0, 2.5, 1.0)  # sec. III: 2.5 MW, 1.0 MVAr at 5 s
WIND_12 = WindSchedule.constant([12.0], 5)


def run(model: str, t_end_s: float, step_s: float, case: str = "b") -> SimulationResult:
    return simulate(
        load_park(),
        requests=[PAPER_REQUEST],
        weights=Weights.case(case),
        wind=WIND_12,
        t_end_s=t_end_s,
        step_s=step_s,
        model=model,
    )


@pytest.fixture(scope="module")
def pair() -> tuple[SimulationResult, SimulationResult]:
    # 20 s: the P and Q loops have settled, the speeds are within 1e-4 pu of their references
    return run("fifth-order", 20.0, 0.01), run("third-order", 20.0, 0.01)


def stator_field_mj(r: SimulationResult) -> np.ndarray:
    """Energy into the stator field, the integral of Re(conj(i_s) d psi_s)/omega_b (the
    trapezoidal rule on the samples, as simulate does for the rotor field). [MJ]"""
    params, _ = turbine_params(load_park())
    ns, nt = r.states.shape[:2]
    flat = r.states.reshape(ns * nt, -1)
    i_ds, i_qs, _, _ = f5.FifthOrderDFIG()._currents(_tile_params(params, ns), flat, r.v_pu.ravel())
    i_s = (i_ds + 1j * i_qs).reshape(ns, nt)
    psi = (flat[:, f5.PSI_DS] + 1j * flat[:, f5.PSI_QS]).reshape(ns, nt)
    inc = np.real(np.conj(0.5 * (i_s[1:] + i_s[:-1])) * np.diff(psi, axis=0))
    return np.asarray(inc.sum(axis=0) * r.rated_mw / OMEGA_B_RAD_S)


def test_flat_start_without_event() -> None:
    r = simulate(
        load_park(),
        requests=[],
        weights=Weights.case("b"),
        wind=WIND_12,
        t_end_s=5.0,
        step_s=0.01,
        model="fifth-order",
    )
    assert r.success and r.model == "fifth-order" and r.states.shape[2] == 11
    # the criterion: every state within 1e-6 of its initial value (measured 0.0): the
    # equilibrium is the third-order one with psi_s = -j v_s
    assert np.max(np.abs(r.states - r.states[0])) < 1e-6


def test_same_steady_states_as_the_third_order_model(
    pair: tuple[SimulationResult, SimulationResult],
) -> None:
    fifth, third = pair
    assert fifth.success, fifth.message
    a = fifth.requests[-1]
    # the stator transients change the first 0.1-0.2 s after the request, not where the run
    # ends: 2e-6 (MW, MVAr, pu, deg) at 20 s (measured 4e-7 deg, 5e-10 MW; the slow
    # speed/pitch tail is common to both)
    for attr in ("p_mw", "q_mvar", "omega_pu", "pitch_deg", "pcc_p_mw"):
        x, y = getattr(fifth, attr)[-1], getattr(third, attr)[-1]
        assert np.allclose(x, y, atol=2e-6), attr
    assert np.allclose(fifth.q_mvar[-1], a.q_set_mvar, rtol=1e-6)
    assert abs(fifth.pcc_p_mw[-1] - 2.5) <= 0.01 * 2.5  # the 1 % of the request


def test_energy_balance_with_the_stator_field(
    pair: tuple[SimulationResult, SimulationResult],
) -> None:
    fifth, _ = pair
    eb = energy_balance(fifth)  # counts the rotor loss and the rotor field, not the stator's
    sf = stator_field_mj(fifth)
    # P = omega T_e - R_r |i_r|^2 - Re(conj(i_r) d psi_r + conj(i_s) d psi_s)/omega_b with R_s
    # = 0; the field integrals are trapezoidal rules on the samples (second order): at 10 ms
    # the balance closes to 1e-5 MJ once the stator field is counted (measured 7.8e-6 MJ over
    # 10 s, 3.9e-6 MJ at 5 ms, 7.9e-7 MJ at 1 ms), against kinetic energy changes of 0.6 MJ
    assert np.all(np.abs(eb.error_mj - sf) < 2e-5)
    assert np.max(np.abs(eb.kinetic_change_mj)) > 0.2


def test_stator_transient_is_fast_and_needs_a_fine_step() -> None:
    # over the 0.3 s after the request: the stator flux mode (50 Hz in the d-q frame) is
    # resolved at 1 ms and 0.5 ms, which agree; 10 ms aliases it (trapezoidal rule: A-stable,
    # so bounded, but at the wrong frequency)
    fine, finer = run("fifth-order", 5.3, 0.001), run("fifth-order", 5.3, 0.0005)
    coarse = run("fifth-order", 5.3, 0.01)
    assert np.array_equal(fine.t_s, finer.t_s[::2])
    k = fine.t_s >= 5.0
    scale = np.max(np.abs(finer.p_mw))
    d_fine = np.max(np.abs(fine.p_mw[k] - finer.p_mw[::2][k]))
    # the step-halving criterion, 0.5 % of the largest |P|, at 1 ms (measured 0.07 %)
    assert d_fine < 0.005 * scale
    kc = coarse.t_s >= 5.0
    d_coarse = np.max(np.abs(coarse.p_mw[kc] - finer.p_mw[::20][kc]))
    # 10 ms does not resolve the stator transient (measured 0.65 %, above the criterion)
    assert d_coarse > 2.0 * d_fine


def test_cli_fifth_order(tmp_path: Path) -> None:
    js = tmp_path / "s.json"
    args = ["simulate", "--t-end", "6", "--step", "0.01", "--no-figures", "--out", str(tmp_path)]
    res = CliRunner().invoke(
        cli, [*args, "--dfig", "fifth-order", "--json", str(js)], catch_exceptions=False
    )
    assert res.exit_code == 0, res.output
    data = json.loads(js.read_text())
    assert data["dfig_model"] == "fifth-order"
    assert data["turbines"][0]["rotor_loss_mj"] > 0

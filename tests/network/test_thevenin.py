"""The Thevenin grid ([grid] s_sc_mva, x_over_r): park file, power flow, dispatch
(windcli/network/thevenin.py, docs/control-modes.md)."""

from __future__ import annotations

import copy
import math
import tomllib
from typing import Any

import numpy as np
import pytest
from park_docs import park_to_doc

from windcli.core.errors import InputError
from windcli.dispatch import Request, Weights, resolve_availability, solve_dispatch
from windcli.dispatch.problem import DispatchProblem
from windcli.network.park import load_park, paper_park_path, park_from_dict
from windcli.network.powerflow import solve_power_flow
from windcli.network.thevenin import thevenin_network

DOC = tomllib.loads(paper_park_path().read_text())
BASE_DIR = paper_park_path().parent


def paper_doc(**grid: Any) -> dict[str, Any]:
    doc = copy.deepcopy(DOC)
    doc["grid"].update(grid)
    return doc


def thevenin_park(s_sc_mva: float = 25.0, x_over_r: float = 10.0) -> Any:
    return park_from_dict(paper_doc(s_sc_mva=s_sc_mva, x_over_r=x_over_r), base_dir=BASE_DIR)


PARK = thevenin_park()
PAPER = load_park()


def test_impedance_from_short_circuit_power() -> None:
    z = PARK.thevenin_z_pu
    # |Z| = s_mva / s_sc_mva = 100 / 25 = 4 pu; X/R = 10
    assert abs(z) == pytest.approx(4.0, rel=1e-15)
    assert z.imag / z.real == pytest.approx(10.0, rel=1e-15)
    assert not PAPER.has_thevenin and PARK.has_thevenin


@pytest.mark.parametrize(
    ("grid", "field"),
    [
        ({"s_sc_mva": 25.0}, "grid.x_over_r"),
        ({"x_over_r": 10.0}, "grid.s_sc_mva"),
        ({"s_sc_mva": -5.0, "x_over_r": 10.0}, "grid.s_sc_mva"),
        ({"s_sc_mva": 0.0, "x_over_r": 10.0}, "grid.s_sc_mva"),
        ({"s_sc_mva": 1.01e5, "x_over_r": 10.0}, "grid.s_sc_mva"),  # |Z| below 1e-3 pu
        ({"s_sc_mva": 25.0, "x_over_r": 0.0}, "grid.x_over_r"),
        ({"s_sc_mva": 25.0, "x_over_r": "ten"}, "grid.x_over_r"),
        ({"s_sc_mva": 25.0, "x_over_r": 10.0, "r_over_x": 0.1}, "grid"),
    ],
)
def test_bad_thevenin_keys(grid: dict[str, Any], field: str) -> None:
    with pytest.raises(InputError) as info:
        park_from_dict(paper_doc(**grid), base_dir=BASE_DIR)
    assert field in str(info.value)


def test_export_round_trip_keeps_the_grid() -> None:
    again = park_from_dict(park_to_doc(PARK), base_dir=BASE_DIR)
    assert again.grid_s_sc_mva == PARK.grid_s_sc_mva
    assert again.grid_x_over_r == PARK.grid_x_over_r
    assert "s_sc_mva" not in park_to_doc(PAPER)["grid"]


def test_expanded_network_keeps_the_park_indices() -> None:
    net = thevenin_network(PARK)
    assert net.n_bus == PARK.n_bus + 1 and net.n_branch == PARK.n_branch + 1
    assert net.bus_names[: PARK.n_bus] == PARK.bus_names
    assert net.grid_bus == PARK.n_bus  # the source, appended
    assert net.branch_from[-1] == PARK.grid_bus and not net.branch_is_line[-1]
    assert np.array_equal(net.turbine_bus, PARK.turbine_bus)
    assert thevenin_network(PAPER) is PAPER  # infinite bus: the park itself


def injections(park: Any, p_mw: float, q_mvar: float) -> Any:
    s = np.zeros(park.n_bus, dtype=complex)
    s[park.turbine_bus] = (p_mw + 1j * q_mvar) / park.s_mva
    return s


def test_power_flow_obeys_the_source_behind_z() -> None:
    """Physics: V_src = V_pcc - Z_th I with I = conj(S_th / V_pcc), S_th the delivered power."""
    pf = solve_power_flow(PARK, injections(PARK, 0.5, 0.2))
    assert pf.converged
    v = pf.v_pu * np.exp(1j * pf.theta_rad)
    pcc, src = PARK.grid_bus, PARK.n_bus
    s_th = pf.delivered_pu
    i = np.conj(s_th / v[pcc])
    # 1e-12: the Newton tolerance of the power flow (1e-12 pu mismatch)
    assert abs(v[pcc] - PARK.thevenin_z_pu * i - v[src]) < 1e-11
    assert abs(v[src] - 1.0) == 0.0  # the source is the slack at grid.v_pu, 0 rad
    # the park's own balance: delivered = injected - the park's losses (Z_th's are the grid's)
    loss_park = np.sum(pf.flows.p_loss_pu[: PARK.n_branch])
    assert s_th.real == pytest.approx(5 * 0.5 / PARK.s_mva - loss_park, abs=1e-12)
    # the PCC rises above the source when the park exports P through R_th and Q through X_th
    assert pf.v_pu[pcc] > 1.0


def test_hand_written_source_bus_gives_the_same_flow() -> None:
    """The expansion equals a park file that writes the source bus and Z_th by hand (with the
    source as its infinite bus): same PCC voltage, same power entering Z_th."""
    z = PARK.thevenin_z_pu
    doc = copy.deepcopy(DOC)
    doc["bus"].append({"name": "SRC", "kv": 63.0})
    doc["branch"].append(
        {"from": "GRID", "to": "SRC", "r_pu": z.real, "x_pu": z.imag, "kind": "transformer"}
    )
    doc["grid"]["bus"] = "SRC"
    hand = park_from_dict(doc, base_dir=BASE_DIR)
    a = solve_power_flow(PARK, injections(PARK, 0.5, -0.1))
    b = solve_power_flow(hand, injections(hand, 0.5, -0.1))
    k = PARK.n_branch  # Z_th is the last branch in both
    # 1e-12: both converge to 1e-12 pu on the same equations
    assert abs(a.delivered_pu - b.flows.s_from_pu[k]) < 1e-12
    assert np.allclose(a.v_pu, b.v_pu, atol=1e-12, rtol=0)


def test_stiff_grid_tends_to_the_infinite_bus() -> None:
    """s_sc -> infinity: the Thevenin dispatch tends to the infinite bus's, to first order in
    |Z_th| (ten times the short-circuit power, a tenth of the difference)."""
    av = resolve_availability(PAPER)
    a = solve_dispatch(PAPER, Request(2.5, 1.0), Weights.case("b"), av)
    diffs = []
    for s_sc in (1e4, 1e5):  # |Z_th| = 1e-2, 1e-3 pu
        b = solve_dispatch(thevenin_park(s_sc_mva=s_sc), Request(2.5, 1.0), Weights.case("b"), av)
        assert b.success, b.message
        diffs.append(
            np.array(
                [
                    b.bus_v_pu[PAPER.grid_bus] - 1.0,
                    b.pcc_p_mw - a.pcc_p_mw,
                    b.pcc_q_mvar - a.pcc_q_mvar,
                    b.objective - a.objective,
                ]
            )
        )
    # |V_pcc - 1| <= |Z_th| |S| (S = 0.027 pu): 2.7e-4 and 2.7e-5 pu
    assert abs(diffs[0][0]) < 2.7e-4 and abs(diffs[1][0]) < 2.7e-5
    # first order in |Z_th|: the ratio of the differences is 10 up to the second-order term
    # (measured 10.00 +- 0.01; 2 % allows for the solvers' 1e-10 tolerance on the small ones)
    assert diffs[0] / diffs[1] == pytest.approx(np.full(4, 10.0), rel=0.02)


@pytest.mark.parametrize("case", ["a", "b"])
def test_dispatch_with_a_thevenin_grid(case: str) -> None:
    av = resolve_availability(PARK)
    r = solve_dispatch(PARK, Request(2.5, 1.0), Weights.case(case), av)
    assert r.success, r.message
    # the checks of judge(): the power flow at the injections reproduces the PCC to 1 kW
    assert r.power_flow_mismatch_pu < 1e-8
    assert r.kkt is not None and r.kkt.worst < 1e-6
    if case == "a":  # p3 = 0: the request is met exactly (objective 0 reachable)
        assert r.request_met
    assert r.bus_names == PARK.bus_names  # the park's buses; the source is in extra["grid"]
    g = r.extra["grid"]
    assert g["pcc_v_pu"] == pytest.approx(r.bus_v_pu[PARK.grid_bus], abs=1e-15)
    assert g["source_v_pu"] == pytest.approx(1.0, abs=1e-15)
    assert g["pcc_v_pu"] > 1.0  # exporting P and Q through Z_th lifts the PCC
    assert "grid" in r.to_dict()


def test_infinite_bus_problem_is_unchanged() -> None:
    """Without s_sc_mva the problem has the infinite bus's size and rows (Table II rests on
    that; tests/studies/test_table2.py holds the figures)."""
    av = resolve_availability(PAPER)
    prob = DispatchProblem(PAPER, Request(2.5, 1.0), Weights.case("b"), av.p_max_mw, av.p_min_mw)
    assert prob.net is PAPER and prob.prepared.pcc_free_index is None
    assert prob.m_eq == 2 * PAPER.n_bus + int(PAPER.branch_is_line.sum())
    thev = DispatchProblem(PARK, Request(2.5, 1.0), Weights.case("b"), av.p_max_mw, av.p_min_mw)
    assert thev.n == prob.n + 2  # the PCC's V and angle
    assert thev.m_eq == prob.m_eq + 2  # the PCC's balance


@pytest.mark.parametrize("solver", ["socp", "ipopt"])
def test_other_solvers_decline_a_thevenin_grid(solver: str) -> None:
    av = resolve_availability(PARK)
    with pytest.raises(InputError, match="infinite bus"):
        solve_dispatch(PARK, Request(2.5, 1.0), Weights.case("a"), av, solver=solver)


def test_compare_skips_the_solvers_that_decline() -> None:
    from windcli.dispatch.compare import compare_solvers

    av = resolve_availability(PARK)
    c = compare_solvers(PARK, Request(2.5, 1.0), Weights.case("a"), av)
    names = {r.solver for r in c.results}
    assert "ipm" in names and "socp" not in names
    assert any(s == "socp" for s, _ in c.skipped)


def test_scp_solves_a_thevenin_grid() -> None:
    av = resolve_availability(PARK)
    a = solve_dispatch(PARK, Request(2.5, 1.0), Weights.case("b"), av)
    b = solve_dispatch(PARK, Request(2.5, 1.0), Weights.case("b"), av, solver="scp")
    assert a.success and b.success, b.message
    # the same optimum by two methods: eq. (1) agrees to the tolerance of the two solvers' KKT
    # points (1e-10 relative); the PCC voltage to 1e-6 pu (a weakly determined Q split)
    assert b.objective == pytest.approx(a.objective, rel=1e-5)
    assert math.isclose(b.extra["grid"]["pcc_v_pu"], a.extra["grid"]["pcc_v_pu"], abs_tol=1e-6)


def test_simulate_refuses_a_thevenin_grid(
    tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    """The simulation's network has the infinite bus only: one line, exit 2, no traceback."""
    import tomli_w

    from windcli.cli import main

    path = tmp_path / "thevenin.toml"
    path.write_text(tomli_w.dumps(paper_doc(s_sc_mva=25.0, x_over_r=10.0)))
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--park", str(path)])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "grid.s_sc_mva" in err and "Traceback" not in err


def test_power_flow_matches_pandapower_with_the_source_behind_z() -> None:
    """An independent Newton (pandapower, when installed): its external grid at a source bus
    behind Z_th (a per-unit impedance), every park branch an impedance as in
    tests/network/test_pandapower_reference.py; the PCC voltage and the power entering Z_th
    agree."""
    pp = pytest.importorskip("pandapower")
    import warnings

    net = pp.create_empty_network(sn_mva=PARK.s_mva)
    buses = [
        pp.create_bus(net, vn_kv=float(kv), name=n)
        for n, kv in zip(PARK.bus_names, PARK.bus_kv, strict=True)
    ]
    src = pp.create_bus(net, vn_kv=float(PARK.bus_kv[PARK.grid_bus]), name="source")
    pp.create_ext_grid(net, src, vm_pu=PARK.grid_v_pu, va_degree=0.0)
    for k in range(PARK.n_branch):
        pp.create_impedance(
            net,
            buses[PARK.branch_from[k]],
            buses[PARK.branch_to[k]],
            rft_pu=float(PARK.branch_r_pu[k]),
            xft_pu=float(PARK.branch_x_pu[k]),
            sn_mva=PARK.s_mva,
        )
    z = PARK.thevenin_z_pu
    zth = pp.create_impedance(
        net, buses[PARK.grid_bus], src, rft_pu=z.real, xft_pu=z.imag, sn_mva=PARK.s_mva
    )
    p_mw, q_mvar = 0.55, -0.2
    for b in PARK.turbine_bus:
        pp.create_sgen(net, buses[b], p_mw=p_mw, q_mvar=q_mvar)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pandapower's own deprecation warnings
        pp.runpp(net, tolerance_mva=1e-11)
    ours = solve_power_flow(PARK, injections(PARK, p_mw, q_mvar))
    # 1e-9: pandapower stops at 1e-11 MVA (1e-13 pu), ours at 1e-12 pu; the rest is round-off
    assert net.res_bus.vm_pu[buses[PARK.grid_bus]] == pytest.approx(
        ours.v_pu[PARK.grid_bus], abs=1e-9
    )
    d = ours.delivered_pu * PARK.s_mva
    assert net.res_impedance.p_from_mw[zth] == pytest.approx(d.real, abs=1e-9)
    assert net.res_impedance.q_from_mvar[zth] == pytest.approx(d.imag, abs=1e-9)

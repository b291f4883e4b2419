"""Our Newton power flow against pandapower's (an independent implementation), when installed.

Every branch is entered in pandapower as a per-unit series impedance on the park's base
(``create_impedance``), which is exactly our model for the paper's parks (no charging, nominal
ratio); turbines are static generators (generation positive), the grid bus an external grid.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from windcli.network.generate import generate_park_doc
from windcli.network.park import Park, load_park, park_from_dict
from windcli.network.powerflow import solve_power_flow

pp = pytest.importorskip("pandapower")


def _pandapower_net(park: Park, p_mw: np.ndarray, q_mvar: np.ndarray):  # type: ignore[no-untyped-def]
    net = pp.create_empty_network(sn_mva=park.s_mva)
    buses = [
        pp.create_bus(net, vn_kv=float(kv), name=n)
        for n, kv in zip(park.bus_names, park.bus_kv, strict=True)
    ]
    pp.create_ext_grid(
        net, buses[park.grid_bus], vm_pu=park.grid_v_pu, va_degree=np.degrees(park.grid_theta_rad)
    )
    for k in range(park.n_branch):
        pp.create_impedance(
            net,
            buses[park.branch_from[k]],
            buses[park.branch_to[k]],
            rft_pu=float(park.branch_r_pu[k]),
            xft_pu=float(park.branch_x_pu[k]),
            sn_mva=park.s_mva,
        )
    for i in range(park.n_turbine):
        pp.create_sgen(
            net, buses[park.turbine_bus[i]], p_mw=float(p_mw[i]), q_mvar=float(q_mvar[i])
        )
    return net


@pytest.mark.parametrize(
    "park",
    [
        load_park(),
        park_from_dict(generate_park_doc(3, 4)),
        park_from_dict(generate_park_doc(2, 3, meshed=True)),
    ],
    ids=["paper", "3x4", "meshed"],
)
def test_power_flow_matches_pandapower(park: Park) -> None:
    rng = np.random.default_rng(3)
    p = rng.uniform(0.3, 0.6, park.n_turbine)
    q = rng.uniform(-0.28, 0.28, park.n_turbine)
    s_spec = np.zeros(park.n_bus, dtype=complex)
    np.add.at(s_spec, park.turbine_bus, (p + 1j * q) / park.s_mva)
    ours = solve_power_flow(park, s_spec)
    net = _pandapower_net(park, p, q)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pandapower's own deprecation notices
        pp.runpp(net, tolerance_mva=1e-12, max_iteration=30)
    # both converge to 1e-12 pu mismatch: voltages agree to ~1e-10
    np.testing.assert_allclose(ours.v_pu, net.res_bus.vm_pu.to_numpy(), atol=1e-8)
    np.testing.assert_allclose(
        np.degrees(ours.theta_rad), net.res_bus.va_degree.to_numpy(), atol=1e-6
    )
    # what the park delivers = minus what the external grid injects
    d = ours.delivered_pu * park.s_mva
    assert d.real == pytest.approx(-float(net.res_ext_grid.p_mw.iloc[0]), abs=1e-7)
    assert d.imag == pytest.approx(-float(net.res_ext_grid.q_mvar.iloc[0]), abs=1e-7)

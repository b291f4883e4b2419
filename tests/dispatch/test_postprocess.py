"""dispatch --setpoints, --shunts, --deload-search and the shunt study."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli
from windcli.dispatch import Request, Weights, resolve_availability, solve_dispatch
from windcli.dispatch.variants.deload import dispatch_with_deload_search, turbine_setpoints
from windcli.network.park import load_park, paper_park_path
from windcli.turbine.model import load_turbine_model
from windcli.turbine.operating import operating_points

PAPER = load_park()
SHUNT_PARK = paper_park_path().with_name("paper_park_shunts.toml")


def test_setpoints_equal_the_turbine_model_operating_points() -> None:
    av = resolve_availability(PAPER, wind_ms=[12.0])
    r = solve_dispatch(PAPER, Request(2.5, 1.0), Weights.case("b"), av)
    op = turbine_setpoints(PAPER, av, r)
    ref = operating_points(load_turbine_model(), np.full(5, 12.0), r.p_mw)
    np.testing.assert_allclose(op.omega_ref_pu, ref.omega_ref_pu, rtol=0, atol=0)
    # turbines at Po run at the optimum speed with no pitch; reduced ones speed up (Fig. 13)
    at_po = r.p_mw >= r.p_max_mw - 1e-6
    assert np.all(op.pitch_deg[at_po] < 1e-6)
    assert np.all(op.omega_ref_pu[~at_po] > op.omega_ref_pu[at_po].max())


def test_deload_search_moves_far_turbines() -> None:
    """A request below every turbine's P1 (2.274 MW with 20 % deload) needs deeper curves."""
    av = resolve_availability(PAPER, wind_ms=[12.0])
    plain = solve_dispatch(PAPER, Request(1.8, 0.8), Weights.case("b"), av)
    assert np.allclose(plain.p_mw, plain.p_min_mw, atol=1e-6)  # stuck at the old range
    r, search = dispatch_with_deload_search(PAPER, Request(1.8, 0.8), Weights.case("b"), av)
    assert search.widened and r.success
    # now the request is met (to the IPM's tolerance, scaled: 1e-6 MW is ample)
    assert r.pcc_p_mw == pytest.approx(1.8, abs=1e-3)
    assert set(search.moved) and all(n in PAPER.turbine_names for n in search.moved)
    for name, pct in search.moved_with_deload():
        i = PAPER.turbine_names.index(name)
        # the smallest sufficient deload: its P1 is at most the set-point (to 1e-6 MW)
        assert pct > 20.0
        assert (1 - pct / 100) * av.p_max_mw[i] <= r.p_mw[i] + 1e-6
    # a request inside the range changes nothing
    _, s2 = dispatch_with_deload_search(PAPER, Request(2.5, 1.0), Weights.case("b"), av)
    assert not s2.widened and not s2.moved


def test_dispatch_cli_setpoints_shunts_and_search(tmp_path: Path) -> None:
    out = tmp_path / "d.json"
    res = CliRunner().invoke(
        cli,
        [
            "dispatch",
            "--park",
            str(SHUNT_PARK),
            "--case",
            "b",
            "--wind",
            "12",
            "--setpoints",
            "--shunts",
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    t = data["turbines"][2]
    assert {"omega_ref_pu", "pitch_deg", "cp", "t_mec_pu"} <= set(t)
    for row in data["shunts"]:
        # sec. II-A: |V^2 y_sh| <= |Q_inj| with the same sign, and Q is conserved exactly
        assert abs(row["q_shunt_mvar"]) <= abs(row["q_inj_mvar"]) + 1e-12
        assert row["q_shunt_mvar"] + row["q_generator_mvar"] == pytest.approx(row["q_inj_mvar"])
    res = CliRunner().invoke(
        cli, ["dispatch", "--case", "b", "--p-request", "1.8", "--deload-search"]
    )
    assert res.exit_code == 0 and "moved to a new curve" in res.output


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--setpoints", "--available", "0.5"], "--wind"),
        (["--shunts"], "shunt"),
    ],
)
def test_postprocess_bad_input(args: list[str], says: str) -> None:
    res = CliRunner().invoke(cli, ["dispatch", *args])
    assert res.exit_code == 2
    assert says in res.output


def test_study_shunts(tmp_path: Path) -> None:
    res = CliRunner().invoke(cli, ["study", "shunts", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "shunts.csv").read_text().count("\n") == 1 + 2 * 5  # header + 2 cases
    assert "| b | WT10 |" in (tmp_path / "shunts.md").read_text()

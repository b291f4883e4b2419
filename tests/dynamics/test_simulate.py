"""``windcli simulate`` and windcli.dynamics: the issue's tests (flat start, settling, final
operating points, the paper's speed/pitch claim where the model supports it, energy balance,
step halving, figures) and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from windcli.cli import cli, main
from windcli.dispatch.problem import Weights
from windcli.dynamics.events import RequestEvent, WindSchedule, _step_grid
from windcli.dynamics.result import SimulationResult
from windcli.dynamics.simulate import simulate
from windcli.dynamics.summary import energy_balance, settling_times_s
from windcli.network.park import load_park
from windcli.turbine.model import load_turbine_model
from windcli.turbine.operating import operating_points, steady_state_pitch_deg

PAPER_REQUEST = RequestEvent(5.0, 2.5, 1.0)  # sec. III: 2.5 MW, 1.0 MVAr at 5 s
WIND_12 = WindSchedule.constant([12.0], 5)  # sec. III-A: 12 m/s at every turbine


def run(case: str, t_end_s: float = 30.0, step_s: float = 0.01, **kw: object) -> SimulationResult:
    return simulate(
        load_park(),
        requests=[PAPER_REQUEST],
        weights=Weights.case(case),
        wind=WIND_12,
        t_end_s=t_end_s,
        step_s=step_s,
        **kw,  # type: ignore[arg-type]
    )


@pytest.fixture(scope="module", params=["a", "b"])
def paper_run(request: pytest.FixtureRequest) -> SimulationResult:
    # 30 s: the slowest mode (the rotor speeding up to 1.2 pu with the pitch loop) has settled
    # to ~1e-8 pu by 25 s after the request (measured), so final values are steady states
    return run(request.param)


def test_flat_start_without_event() -> None:
    r = simulate(
        load_park(), requests=[], weights=Weights.case("a"), wind=WIND_12, t_end_s=10.0, step_s=0.01
    )
    assert r.success
    # the criterion: every state within 1e-6 of its initial value for 10 s
    assert np.max(np.abs(r.states - r.states[0])) < 1e-6
    # on the optimum curve: the rotor takes the optimum mechanical power and delivers it less
    # its copper loss R_r |i_r|^2; that is Po at 12 m/s (sec. III-A) and the little the loss at
    # 0.27 MVAr and 1.05 pu falls short of the availability's at 0.28 MVAr and 1 pu
    # (docs/turbine.md; measured +0.33 to +0.37 kW)
    op = operating_points(load_turbine_model(), np.full(5, 12.0))
    assert r.rotor_loss_mw is not None
    assert np.allclose(r.p_mec_mw[-1], op.p_aero_mw, atol=1e-9)
    assert np.allclose(r.p_mw[-1] + r.rotor_loss_mw[-1], r.p_mec_mw[-1], atol=1e-9)
    assert np.all(r.p_mw[-1] >= 0.5685) and np.all(r.p_mw[-1] <= 0.5685 + 1e-3)
    assert np.allclose(r.q_mvar[-1], 0.27, atol=1e-9)  # the pre-request 0.27 MVAr


def test_setpoints_and_pcc_reached(paper_run: SimulationResult) -> None:
    r = paper_run
    a = r.requests[-1]
    # the criterion: each turbine within 1 % of its set-point, the PCC within 1 % of
    # the request
    assert np.all(np.abs(r.p_mw[-1] - a.p_set_mw) <= 0.01 * a.p_set_mw)
    assert np.all(np.abs(r.q_mvar[-1] - a.q_set_mvar) <= 0.01 * np.abs(a.q_set_mvar))
    assert abs(r.pcc_p_mw[-1] - 2.5) <= 0.01 * 2.5
    assert abs(r.pcc_q_mvar[-1] - 1.0) <= 0.01 * 1.0
    # and the PCC agrees with the dispatch's own PCC: to the Newton tolerance (1e-10 pu on
    # 100 MVA = 1e-8 MW; 1e-6 leaves room for the controllers' last exponential tail) where
    # every turbine has a set-point below Po (case a); turbines asked for Po (case b: WT02,
    # WT04) follow the optimum curve and give the little the availability's rotor loss at
    # 0.28 MVAr overstates (measured +0.22 kW each): within 1 kW
    deloaded = a.p_set_mw < 0.5685 - 1e-6
    assert np.allclose(r.p_mw[-1, deloaded], a.p_set_mw[deloaded], atol=1e-6)
    assert np.all(r.p_mw[-1, ~deloaded] >= a.p_set_mw[~deloaded] - 1e-9)
    tol = 1e-6 if deloaded.all() else 1e-3
    assert abs(r.pcc_p_mw[-1] - a.dispatch_pcc_p_mw) < tol
    assert abs(r.pcc_q_mvar[-1] - a.dispatch_pcc_q_mvar) < tol
    settle = settling_times_s(r)
    assert np.all(np.isfinite(settle))
    assert np.all(settle < 5.0)  # "responding in a very fast way" (sec. III): measured < 1 s


def test_reduced_turbines_speed_up_and_pitch(paper_run: SimulationResult) -> None:
    # Figs. 9, 10, 13, 14. At 12 m/s the deloaded line is speed-limited and the steady pitch
    # rises monotonically as the set-point falls (docs/turbine.md), so the claim is asserted
    # here; below ~9.6 m/s the model does not support it all the way (docs/turbine.md)
    r = paper_run
    a = r.requests[-1]
    reduced = a.p_set_mw < 0.5685 - 1e-6
    assert reduced.any()
    assert np.all(r.omega_pu[-1, reduced] > r.omega_pu[0, reduced] + 1e-3)
    assert np.all(r.pitch_deg[-1, reduced] > r.pitch_deg[0, reduced] + 0.1)
    # turbines kept at Po stay where they were (case b: WT02, WT04)
    kept = ~reduced
    assert np.allclose(r.omega_pu[-1, kept], r.omega_pu[0, kept], atol=1e-6)


def test_final_points_are_the_turbine_steady_states(paper_run: SimulationResult) -> None:
    r = paper_run
    a = r.requests[-1]
    model = load_turbine_model()
    op = operating_points(model, np.full(5, 12.0), a.p_set_mw)
    assert r.rotor_loss_mw is not None
    loss = r.rotor_loss_mw[-1]
    # the steady state of the turbine issue (speed reference (24), steady-state pitch) is the
    # end of the run: 1e-6 pu / 1e-4 deg leave room for the remaining exponential tail at 30 s
    # (measured 1e-8 pu, 1e-7 deg). The pitch is the steady pitch of the mechanical power the
    # turbine takes, P_set + R_r |i_r|^2 at its own Q and V; the operating point's takes the
    # loss at the availability's reference (0.28 MVAr, 1 pu): up to 0.08 deg apart (measured,
    # case b WT10, whose Q is the lowest)
    assert np.allclose(r.omega_pu[-1], op.omega_ref_pu, atol=1e-6)
    # (a turbine asked for Po follows the optimum curve: the optimum mechanical power, 0 deg)
    at_po = a.p_set_mw >= op.po_mw - 1e-6
    p_mec = np.where(at_po, op.p_aero_mw, a.p_set_mw + loss) / model.rated_power_mw
    pitch = steady_state_pitch_deg(model, r.omega_pu[-1], 12.0, p_mec)
    assert np.allclose(r.pitch_deg[-1], pitch, atol=1e-4)
    assert np.all(np.abs(r.pitch_deg[-1] - op.pitch_deg) < 0.1)
    assert np.allclose(r.p_mec_mw[-1], r.p_mw[-1] + loss, atol=1e-6)  # P_mec = P + R_r |i_r|^2


def test_energy_balance(paper_run: SimulationResult) -> None:
    eb = energy_balance(paper_run)
    # mechanical in minus electrical out minus the rotor loss = change of kinetic energy; the
    # integrals by the trapezoidal rule on the samples, which is the integrator's own rule (the
    # loss is a function of the states), so the balance holds to the Newton tolerance
    # (measured 1.5e-10 MJ against changes of up to 0.6 MJ)
    assert np.all(np.abs(eb.error_mj) < 1e-6)
    assert np.max(np.abs(eb.kinetic_change_mj)) > 0.2  # the balance is not trivially 0 = 0


@pytest.mark.parametrize("case", ["a", "b"])
def test_halving_the_step(case: str) -> None:
    # 10 s with the request at 5 s holds the fast part of the response (the P and Q loops
    # settle in < 1 s; the rest is slow and smooth)
    coarse, fine = run(case, t_end_s=10.0, step_s=0.01), run(case, t_end_s=10.0, step_s=0.005)
    assert np.array_equal(coarse.t_s, fine.t_s[::2])
    for attr in ("p_mw", "q_mvar", "omega_pu", "pitch_deg", "v_pu", "i_dr_pu", "i_qr_pu"):
        x, y = getattr(coarse, attr), getattr(fine, attr)[::2]
        # the criterion: < 0.5 % of the quantity's largest magnitude (measured: at most
        # 0.23 %, Q of case b right after the request)
        assert np.max(np.abs(x - y)) < 0.005 * np.max(np.abs(y)), attr


def test_wind_steps_reach_the_new_optimum() -> None:
    # beyond the paper: one turbine's wind drops before the request, then all drop to 10 m/s,
    # where every set-point exceeds Po: each turbine returns to the optimum curve (14)
    wind = WindSchedule(
        np.array([0.0, 2.0, 15.0]),
        np.array([[12.0] * 5, [12.0, 11.0, 12.0, 12.0, 12.0], [10.0] * 5]),
    )
    r = simulate(
        load_park(),
        requests=[PAPER_REQUEST],
        weights=Weights.case("b"),
        wind=wind,
        t_end_s=50.0,
        step_s=0.02,
    )
    assert r.success
    op = operating_points(load_turbine_model(), np.full(5, 10.0))
    # on the optimum curve the speed mode decays with tau = 2 H omega^2 / (3 P) ~ 5 s (the
    # aerodynamic slope is zero at the Cp peak); before that the output is capped at what the
    # turbine gave before the drop (supervisor.py: no spike of kinetic energy above it), which
    # takes the first ~10 s of the 0.18-0.28 pu speed drop, so 35 s after the drop about e^-5
    # of it remains: 2e-3 pu. P within 1 % of Po: on the optimum curve a turbine also gives
    # what the availability's reference rotor loss (0.28 MVAr) overstates at its own Q
    # (measured up to +0.70 %, WT10), never less than Po
    assert np.allclose(r.p_mw[-1], op.po_mw, rtol=1e-2)
    assert np.all(r.p_mw[-1] >= op.po_mw * (1 - 1e-3))
    assert np.allclose(r.omega_pu[-1], op.omega_r0_pu, atol=2e-3)


def test_newton_failure_keeps_what_was_computed() -> None:
    r = run("b", t_end_s=10.0, newton_max_iter=1)
    assert r.status == "newton_failed"
    assert "t = 5.01 s" in r.message
    assert r.t_s[-1] == pytest.approx(5.0)  # everything up to the last converged step
    assert np.all(np.isfinite(r.states))


@settings(max_examples=50, deadline=None)
@given(
    events=st.lists(st.floats(0.0, 20.0, allow_nan=False), max_size=4),
    t_end=st.floats(0.5, 20.0),
    step=st.floats(0.001, 0.5),
)
def test_step_grid_hits_every_event(events: list[float], t_end: float, step: float) -> None:
    t = _step_grid(events, t_end, step)
    assert t[0] == 0.0 and t[-1] == pytest.approx(t_end, abs=1e-12)
    assert np.all(np.diff(t) > 0)
    assert np.all(np.diff(t) <= step * (1 + 1e-9))
    for e in events:
        if 0.0 < e < t_end:
            assert np.min(np.abs(t - e)) < 1e-12


# ------------------------------------------------------------------------------------ CLI
def test_cli_writes_series_figures_and_json(tmp_path: Path) -> None:
    out, js = tmp_path / "out", tmp_path / "s.json"
    res = CliRunner().invoke(
        cli,
        [
            "simulate",
            "--case",
            "b",
            "--t-end",
            "8",
            "--step",
            "0.02",
            "--out",
            str(out),
            "--json",
            str(js),
        ],
        catch_exceptions=False,
    )
    assert res.exit_code == 0, res.output
    assert "WT10" in res.output
    data = json.loads(js.read_text())
    assert data["step_s"] == 0.02 and data["wall_time_s"] > 0
    assert [t["name"] for t in data["turbines"]] == ["WT02", "WT04", "WT06", "WT08", "WT10"]
    for key in (
        "p_set_mw",
        "q_set_mvar",
        "p_final_mw",
        "q_final_mvar",
        "omega_initial_pu",
        "omega_final_pu",
        "pitch_initial_deg",
        "pitch_final_deg",
        "settling_time_s",
    ):
        assert key in data["turbines"][0]
    assert set(data["pcc"]) >= {"p_final_mw", "q_final_mvar"}
    header = (out / "simulate.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and "WT02_omega_pu" in header and header[-1] == "pcc_q_mvar"
    for stem in ("p", "q", "omega", "pitch", "v", "i_dr", "i_qr", "pcc", "overview"):
        png = out / f"simulate-{stem}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_cli_figures_svg_titles_and_dpi(tmp_path: Path) -> None:
    # issue 12 sec. 4: every figure titled with the park, the case and the request, symbols
    # and units on the axes, --format and --dpi
    out = tmp_path / "svg"
    res = CliRunner().invoke(
        cli,
        [
            *("simulate", "--case", "b", "--t-end", "7", "--step", "0.05"),
            *("--format", "svg", "--out", str(out)),
        ],
    )
    assert res.exit_code == 0, res.output
    omega = (out / "simulate-omega.svg").read_text()
    for text in ("park paper, case b, request 2.5 MW, 1 MVAr at 5 s", "Figs. 9 / 13"):
        assert text in omega, text
    assert "pu of synchronous speed" in omega
    assert "pu of the machine base" in (out / "simulate-i_dr.svg").read_text()
    sheet = (out / "simulate-overview.svg").read_text()
    assert "windcli simulate: park paper, case b" in sheet and "Figs. 10 / 14" in sheet
    assert not list(out.glob("*.png"))
    # the resolution: the same figure at twice the dpi has twice the pixels on a side
    sizes = []
    for dpi in ("50", "100"):
        d = tmp_path / dpi
        res = CliRunner().invoke(
            cli,
            [
                *("simulate", "--case", "b", "--t-end", "7", "--step", "0.05"),
                *("--dpi", dpi, "--out", str(d)),
            ],
        )
        assert res.exit_code == 0, res.output
        head = (d / "simulate-p.png").read_bytes()[16:24]  # IHDR width, height
        sizes.append((int.from_bytes(head[:4], "big"), int.from_bytes(head[4:], "big")))
    assert sizes[1] == (2 * sizes[0][0], 2 * sizes[0][1])


def test_cli_requests_and_wind_files(tmp_path: Path) -> None:
    req = tmp_path / "req.csv"
    req.write_text("t_s,p_mw,q_mvar\n1,2.6,1.0\n3,2.4,0.9\n")
    wind = tmp_path / "wind.csv"
    wind.write_text("t_s,WT10,WT02,WT04,WT06,WT08\n0,12,12,12,12,12\n2,11.5,12,12,12,12\n")
    js = tmp_path / "s.json"
    res = CliRunner().invoke(
        cli,
        [
            "simulate",
            "--requests-file",
            str(req),
            "--wind-file",
            str(wind),
            "--t-end",
            "6",
            "--step",
            "0.02",
            "--no-figures",
            "--out",
            str(tmp_path / "o"),
            "--json",
            str(js),
        ],
        catch_exceptions=False,
    )
    assert res.exit_code == 0, res.output
    data = json.loads(js.read_text())
    # the file's requests at 1 and 3 s, and the re-dispatch of the first at the wind change (2 s)
    assert [r["t_s"] for r in data["requests"]] == [1.0, 2.0, 3.0]
    assert data["pcc"]["p_request_mw"] == 2.4


def _main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    with pytest.raises(SystemExit) as info:
        main(argv)
        raise SystemExit(0)
    return int(info.value.code or 0), capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--request-at", "50", "--t-end", "10"], "request time"),
        (["--request-at", "-1"], "request time"),
        (["--step", "0"], "--step"),
        (["--step", "-0.01"], "--step"),
        (["--wind", "12,12"], "--wind"),
    ],
)
def test_bad_options_exit_2(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _main(["simulate", "--out", str(tmp_path), *args], capsys)
    assert code == 2
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("t_s,WT02,WT04,WT06,WT08,WT10\n0,12,12,,12,12\n", "column 'WT06'"),
        ("t_s,WT02,WT04,WT06,WT08,WT10\n0,12,12,abc,12,12\n", "abc"),
        ("t_s,WT02,WT04,WT06,WT08,WT10\n0,12,12,12,12\n", "row 2"),
        ("t_s,a,b,c\n0,12,12,12\n", "turbine columns"),
        ("t_s,wind_ms\n0,12\n3,200\n", "wind speed in"),  # beyond any wind (30: a stop)
        ("t_s,wind_ms\n0,12\n3,-1\n", "wind speed in"),
    ],
)
def test_bad_wind_file_exit_2(
    text: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    wind = tmp_path / "wind.csv"
    wind.write_text(text)
    code, err = _main(["simulate", "--wind-file", str(wind), "--out", str(tmp_path)], capsys)
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1


def test_newton_failure_exit_1_keeps_csv(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    code, err = _main(
        ["simulate", "--case", "b", "--t-end", "8", "--newton-max-iter", "1", "--out", str(out)],
        capsys,
    )
    assert code == 1
    assert "t = 5.01 s" in err
    rows = (out / "simulate.csv").read_text().splitlines()
    assert len(rows) == 1 + 501  # header + 0 .. 5.00 s at 0.01 s


def test_speed_and_pitch_settling(paper_run: SimulationResult) -> None:
    # issue 12 sec. 3: P and Q settle in < 1 s, but the speed and pitch of the deloaded turbines
    # take about 10 s (measured case b: speed 9.7 s, pitch 10.7 s; case a: 9.5 s, 10.3 s)
    from windcli.dynamics.summary import motion_settling

    r = paper_run
    m = motion_settling(r)
    assert m is not None and m.t_event_s == 5.0
    reduced = r.requests[-1].p_set_mw < 0.5685 - 1e-6
    assert np.all((m.omega_s[reduced] > 5.0) & (m.omega_s[reduced] < 20.0))
    assert np.all((m.pitch_s[reduced] > 5.0) & (m.pitch_s[reduced] < 20.0))
    assert np.all(settling_times_s(r) < 1.0)  # the P, Q figure is not the speed's
    assert m.settled.all()  # 30 s: settled


def test_cli_warns_when_the_run_ends_before_settling(tmp_path: Path) -> None:
    js = tmp_path / "s.json"
    res = CliRunner().invoke(
        cli,
        [
            *("simulate", "--case", "b", "--t-end", "10", "--step", "0.02", "--no-figures"),
            *("--out", str(tmp_path / "o"), "--json", str(js)),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "warning: speed or pitch not settled at the end of the run for WT06, WT08, WT10" in (
        res.output
    )
    rows = json.loads(js.read_text())["turbines"]
    assert [t["motion_settled"] for t in rows] == [True, True, False, False, False]

"""windcli dispatch --wind W --wind-direction D: the availability behind the wakes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli, main
from windcli.network.park import load_park

pytest.importorskip("py_wake")


def test_dispatch_uses_the_wake_availability(tmp_path) -> None:
    from windcli.resource.wake import wake_available_mw

    js = tmp_path / "w.json"
    args = ["dispatch", "--wind", "12", "--wind-direction", "270", "--case", "b", "--json", str(js)]
    res = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    po = [t["p_max_mw"] for t in json.loads(js.read_text())["turbines"]]
    want = wake_available_mw(load_park(None), 12.0, 270.0)
    # the same power curve at the same effective wind speeds: equal to round-off
    np.testing.assert_allclose(po, want, rtol=1e-12)
    assert po[0] > po[-1]  # wind from the west: WT02 (west end) is free, the rest in its wake


@pytest.mark.parametrize("wind", [[], ["--wind", "12,11,10,9,8"]])
def test_wind_direction_needs_one_wind_speed(wind, capsys) -> None:
    with pytest.raises(SystemExit) as exc:  # through the entry point: one line, exit status 2
        main(["dispatch", *wind, "--wind-direction", "270"])
    assert exc.value.code == 2
    assert "--wind-direction needs one --wind value" in capsys.readouterr().err


# ---- the wake options wherever --wind-direction is taken -----------------------------------

EXACT_NOJ = {"wake_model": "noj", "direction_sigma_deg": 0.0}


def _settings(**flat: object):  # type: ignore[no-untyped-def]
    from windcli.resource.wake import settings_from

    return settings_from(**flat)  # type: ignore[arg-type]


def test_dispatch_takes_the_wake_options(tmp_path) -> None:
    from windcli.resource.wake import wake_available_mw

    js = tmp_path / "w.json"
    args = ["dispatch", "--wind", "12", "--wind-direction", "270", "--case", "b", "--json", str(js)]
    extra = ["--wake-model", "noj", "--direction-sigma", "0"]
    res = CliRunner().invoke(cli, args + extra, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    po = [t["p_max_mw"] for t in json.loads(js.read_text())["turbines"]]
    park = load_park(None)
    want = wake_available_mw(park, 12.0, 270.0, wake=_settings(**EXACT_NOJ))
    # the same power curve at the same effective wind speeds: equal to round-off
    np.testing.assert_allclose(po, want, rtol=1e-12)
    # and not the default's (Jensen's exact wake is shallower than the averaged Gaussian)
    assert not np.allclose(want, wake_available_mw(park, 12.0, 270.0), rtol=1e-3)


@pytest.mark.parametrize("command", ["dispatch", "sweep", "simulate"])
def test_wake_options_need_a_wind_direction(command: str, capsys, tmp_path) -> None:
    series = tmp_path / "s.csv"
    series.write_text("time,p_request_mw,q_request_mvar,wind_ms\n0,2.0,0.5,10\n")
    args = {
        "sweep": ["--series", str(series), "--out", str(tmp_path / "o")],
    }.get(command, ["--wind", "12"])
    with pytest.raises(SystemExit) as exc:
        main([command, *args, "--direction-sigma", "0"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "need --wind-direction" in err and "--direction-sigma" in err


def test_sweep_and_simulate_take_the_wake_options(tmp_path) -> None:
    from windcli import api
    from windcli.resource.wake import wake_availability

    series = tmp_path / "s.csv"
    series.write_text("time,p_request_mw,q_request_mvar,wind_ms\n0,2.6,0.5,10\n")
    rows = api.sweep(series, case="b", wind_direction_deg=270.0, **EXACT_NOJ).to_frame()
    d = api.dispatch(p_request_mw=2.6, q_request_mvar=0.5, case="b", wind_ms=10.0,
                     wind_direction_deg=270.0, **EXACT_NOJ)  # fmt: skip
    # the sweep's step is the single dispatch (the batch solves it to the same tolerance)
    assert rows["pcc_p_mw"][0] == pytest.approx(d.pcc_p_mw, abs=1e-6)
    r = api.simulate(None, case="b", p_request_mw=2.0, q_request_mvar=0.5, wind_ms=10.0,
                     t_end_s=6.0, step_s=0.05, model="reduced", wind_direction_deg=270.0,
                     **EXACT_NOJ)  # fmt: skip
    wakes = wake_availability(load_park(None), 10.0, 270.0, wake=_settings(**EXACT_NOJ))
    np.testing.assert_array_equal(r.wind.wind_ms[0], wakes.effective_wind_ms)


def _study(**values: object) -> dict[str, object]:
    return {
        "study": {"name": "w", "kind": "scenarios", "park": "paper_park.toml"},
        "defaults": {"case": "b", "wind_ms": 12.0, "p_mw": 2.5, "q_mvar": 0.5},
        "scenario": [{"name": "s", **values}],
    }


def test_a_study_takes_the_wake_keys() -> None:
    from windcli.resource.wake import wake_availability
    from windcli.studies.scenario import read_study, run_study

    data = Path(__file__).resolve().parents[2] / "data"
    doc = _study(wind_direction_deg=270.0, **EXACT_NOJ)
    run = run_study(read_study(doc, "w.toml", data))
    want = wake_availability(load_park(None), 12.0, 270.0, wake=_settings(**EXACT_NOJ))
    # the same curve at the same wind: the sum to round-off
    assert run.rows[0]["available_mw"] == pytest.approx(want.p_available_mw.sum(), rel=1e-12)
    default = wake_availability(load_park(None), 12.0, 270.0)
    assert abs(want.p_available_mw.sum() - default.p_available_mw.sum()) > 0.01  # not the default


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"direction_sigma_deg": 0.0}, "direction_sigma_deg = 0.0: expected only with wind_dir"),
        ({"wind_direction_deg": 270.0, "wake_model": "fuga"}, "wake_model = 'fuga'"),
        ({"wind_direction_deg": 270.0, "direction_sigma_deg": 99.0}, "direction_sigma_deg = 99"),
    ],
)
def test_bad_wake_keys_in_a_study(values: dict[str, object], message: str) -> None:
    from windcli.core.errors import InputError
    from windcli.studies.scenario import read_study

    with pytest.raises(InputError, match=message) as info:
        read_study(_study(**values), "w.toml", None)
    assert "w.toml" in str(info.value) and "scenario 's'" in str(info.value)

"""``windcli turbine curves`` and ``windcli turbine operating-point`` through click's CliRunner."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from windcli.cli import cli, main


def invoke(args: list[str]):  # type: ignore[no-untyped-def]
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(argv)
        raise SystemExit(0)
    out, err = capsys.readouterr()
    return int(info.value.code or 0), out, err


@pytest.mark.parametrize(
    "args", [["turbine"], ["turbine", "curves"], ["turbine", "operating-point"]]
)
def test_help(args: list[str]) -> None:
    r = invoke([*args, "--help"])
    assert r.exit_code == 0 and "Usage:" in r.stdout


def test_operating_point_json(tmp_path: Path) -> None:
    path = tmp_path / "op.json"
    r = invoke(
        ["turbine", "operating-point", "--wind", "12", "--p-set", "0.51165", "--json", str(path)]
    )
    assert r.exit_code == 0, r.output
    assert "calibration" in r.stdout and "19.8447" in r.stdout
    d = json.loads(path.read_text())
    assert d["state"] == "operating"
    assert d["omega_ref_pu"] == pytest.approx(1.1478, abs=1e-4)  # printed to 4 digits
    assert d["pitch_deg"] == pytest.approx(2.1575, abs=1e-4)
    # the rotor takes the set-point and its copper loss (docs/turbine.md, "Rotor loss")
    assert d["p_aero_mw"] == pytest.approx(0.51165 + d["rotor_loss_mw"], rel=1e-6)
    assert d["rotor_loss_mw"] == pytest.approx(0.004665, abs=1e-6)
    for key in ("omega_r0_pu", "omega_r1_pu", "lambda", "cp", "t_mec_pu", "deload_pct"):
        assert key in d


def test_operating_point_default_is_po_and_search(tmp_path: Path) -> None:
    path = tmp_path / "op.json"
    assert (
        invoke(["turbine", "operating-point", "--wind", "12", "--json", str(path)]).exit_code == 0
    )
    assert json.loads(path.read_text())["p_set_mw"] == pytest.approx(0.5685, abs=1e-4)
    r = invoke(
        ["turbine", "operating-point", "--wind", "12", "--p-set", "0.4", "--json", str(path)]
    )
    d = json.loads(path.read_text())
    assert r.exit_code == 0 and d["curve_moved"] and d["deload_pct"] == 30.0


def test_operating_point_stopped(tmp_path: Path) -> None:
    path = tmp_path / "op.json"
    r = invoke(["turbine", "operating-point", "--wind", "3", "--json", str(path)])
    assert r.exit_code == 0 and "stopped" in r.stdout
    d = json.loads(path.read_text())
    assert d["state"] == "stopped" and d["pitch_deg"] is None


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--wind", "-1"], "wind speed"),
        (["--wind", "12", "--p-set", "0.6"], "Po"),
        (["--wind", "3", "--p-set", "0.1"], "stopped"),
        (["--wind", "12", "--p-set", "0.4", "--no-search"], "P1"),
        (["--wind", "12", "--model", "no-such"], "no-such"),
        (["--wind", "nan"], "--wind"),
    ],
)
def test_operating_point_bad_input(
    args: list[str], says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = run_main(["turbine", "operating-point", *args], capsys)
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("error:") and says in err
    assert out == ""


def test_curves_write_csv_and_png(tmp_path: Path) -> None:
    r = invoke(["turbine", "curves", "--wind", "3,8,12", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert "speed-limited" in r.stdout and "stopped" in r.stdout
    text = (tmp_path / "turbine-curves.csv").read_text(encoding="utf-8")
    rows = list(csv.DictReader(text.splitlines()))
    assert {row["curve"] for row in rows} == {"optimum", "deloaded", "beta0", "line"}
    line12 = [
        row for row in rows if row["curve"] == "line" and float(row["wind_speed_ms"] or 0) == 12
    ]
    assert float(line12[0]["p_mw"]) == pytest.approx(0.5685, abs=1e-4)
    assert (tmp_path / "turbine-curves.png").read_bytes()[:4] == b"\x89PNG"


def test_dispatch_wind_through_the_model(tmp_path: Path) -> None:
    path = tmp_path / "d.json"
    r = invoke(["dispatch", "--wind", "3,12,12,12,12", "--p-request", "2.0", "--json", str(path)])
    assert r.exit_code == 0, r.output
    d = json.loads(path.read_text())
    assert d["turbines"][0]["p_max_mw"] == 0.0  # below cut-in: stopped, no active power
    assert d["turbines"][1]["p_max_mw"] == pytest.approx(0.5685, abs=1e-4)

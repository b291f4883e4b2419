"""``windcli capability`` and ``windcli turbine capability`` through click's CliRunner."""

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


def test_help() -> None:
    for args in (["capability"], ["turbine", "capability"]):
        r = invoke([*args, "--help"])
        assert r.exit_code == 0 and "Usage:" in r.stdout


def test_capability_json_csv_png(tmp_path: Path) -> None:
    js = tmp_path / "chart.json"
    r = invoke(
        [
            "capability",
            "--v-grid",
            "1.0,1.05",
            "--p",
            "2.4,2.5",
            "--grid-code",
            "vde-4110",
            "--out",
            str(tmp_path),
            "--json",
            str(js),
            "--figure",
        ]
    )
    assert r.exit_code == 0, r.output
    data = json.loads(js.read_text())
    assert data["park"] == "paper" and data["wind_ms"] == [12.0] * 5
    assert len(data["points"]) == 4
    for p in data["points"]:
        assert {
            "v_grid_pu",
            "p_mw",
            "q_min_mvar",
            "q_max_mvar",
            "limit_q_min",
            "limit_q_max",
        } <= set(p)
        assert p["q_min_mvar"] < p["q_max_mvar"]
        assert {"kind", "where", "bound", "marginal"} <= set(p["limit_q_max"])
    gc = data["grid_code"]
    assert gc["name"] == "vde-4110" and gc["p_base_mw"] == pytest.approx(3.3)
    # 4110 asks +-0.33 x 3.3 = +-1.089 MVAr: the box park (+1.19 at 1.0 pu, +0.95 at 1.05 pu
    # where bus voltages hit 1.1 pu) fails first at 1.05 pu
    assert gc["passed"] is False
    assert gc["first_failure"]["v_grid_pu"] == 1.05
    rows = list(csv.DictReader((tmp_path / "capability.csv").read_text().splitlines()))
    assert len(rows) == 4 and "margin_mvar" in rows[0]
    assert (tmp_path / "capability.png").stat().st_size > 0


def test_available_and_machine(tmp_path: Path) -> None:
    js = tmp_path / "c.json"
    r = invoke(
        [
            "capability",
            "--available",
            "0.5",
            "--v-grid",
            "1",
            "--points",
            "3",
            "--q-capability",
            "machine",
            "--out",
            str(tmp_path),
            "--json",
            str(js),
        ]
    )
    assert r.exit_code == 0, r.output
    data = json.loads(js.read_text())
    assert data["available_mw"] == [0.5] * 5 and "wind_ms" not in data
    assert data["q_capability"] == "machine"
    mid = data["points"][1]
    assert mid["limit_q_max"]["detail"] in ("rotor_current", "stator_current", "rotor_voltage")


def test_undelivered_point_is_null_with_a_reason(tmp_path: Path) -> None:
    js = tmp_path / "c.json"
    r = invoke(
        [
            "capability",
            "--v-grid",
            "1.0,1.2",
            "--p",
            "2.5",
            "--out",
            str(tmp_path),
            "--json",
            str(js),
        ]
    )
    # a grid at 1.2 pu puts every bus above v_max = 1.1 pu; our IPM does not yet prove that
    # infeasible (it ends in a line-search failure), so the command says the solver failed
    # (exit 1) and the JSON holds no numbers for that point
    assert r.exit_code == 1, r.output
    bad = json.loads(js.read_text())["points"][1]
    assert bad["v_grid_pu"] == 1.2
    assert bad["q_min_mvar"] is None and bad["q_max_mvar"] is None and bad["reason"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["capability", "--grid-code", "vde-9999"], "--grid-code"),
        (["capability", "--p", "3.5"], "--p"),
        (["capability", "--v-grid", "-1"], "--v-grid"),
        (["capability", "--points", "1"], "--points"),
        (["capability", "--pf", "1.2"], "--pf"),
        (["capability", "--pf", "0"], "--pf"),
        (["capability", "--reserve-mw", "0.7"], "--reserve-mw"),
        (["turbine", "capability", "--wind", "30"], "cut-out"),
    ],
)
def test_bad_input_exits_2(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, _, err = run_main([*argv, "--out", str(tmp_path)], capsys)
    assert code == 2
    assert needle in err and "Traceback" not in err


def test_turbine_capability(tmp_path: Path) -> None:
    js = tmp_path / "t.json"
    r = invoke(
        [
            "turbine",
            "capability",
            "--wind",
            "10",
            "--v",
            "0.95,1.05",
            "--points",
            "5",
            "--out",
            str(tmp_path),
            "--json",
            str(js),
        ]
    )
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader((tmp_path / "turbine-capability.csv").read_text().splitlines()))
    assert len(rows) == 10
    assert {r["v_pu"] for r in rows} == {"0.95", "1.05"}
    data = json.loads(js.read_text())
    assert data["assumptions"]["rotor_current_max_pu"] == 1.1
    assert (tmp_path / "turbine-capability.png").stat().st_size > 0


def test_power_factor_line(tmp_path: Path) -> None:
    js = tmp_path / "c.json"
    r = invoke(
        [
            "capability",
            "--v-grid",
            "1",
            "--p",
            "2.4,2.6",
            "--pf",
            "0.95",
            "--pf-sense",
            "leading",
            "--out",
            str(tmp_path),
            "--json",
            str(js),
            "--figure",  # the power factor's line drawn too
        ]
    )
    assert r.exit_code == 0, r.output
    assert (tmp_path / "capability.png").stat().st_size > 0
    pf = json.loads(js.read_text())["power_factor"]
    # Q = -0.3287 P = -0.79 / -0.85 MVAr: inside the box chart's [-1.64, 1.20]
    assert [p["ok"] for p in pf["points"]] == [True, True]
    assert pf["points"][0]["q_mvar"] == pytest.approx(-0.328684 * 2.4, abs=1e-5)


@pytest.mark.parametrize(
    ("extra", "figure"),
    [
        ([], "capability.png"),
        (["--figure"], "capability.png"),
        (["--format", "svg"], "capability.svg"),
        (["--no-figure"], None),
    ],
    ids=["default", "figure", "format", "no-figure"],
)
def test_the_figure_unless_told_not_to(
    tmp_path: Path, extra: list[str], figure: str | None
) -> None:
    """The chart's figure is drawn by default, as every command that writes figures draws them
    (simulate's --no-figures); with --no-figure the CSV alone is written (and matplotlib is not
    needed)."""
    r = invoke(["capability", "--v-grid", "1", "--points", "2", "--out", str(tmp_path), *extra])
    assert r.exit_code == 0, r.output
    drawn = sorted(p.name for p in tmp_path.iterdir() if p.name != "capability.csv")
    assert drawn == ([] if figure is None else [figure])
    assert (tmp_path / "capability.csv").stat().st_size > 0


def test_the_chart_imports_no_plotting_or_other_solver(tmp_path: Path) -> None:
    """``windcli capability --no-figure`` imports no matplotlib (its import was 0.55 s of the
    paper park's command, docs/capability.md "Speed"), nor the other solvers' back-ends or
    pandas; with the figure it imports matplotlib (so the probe can see it)."""
    import subprocess
    import sys

    heavy = ("matplotlib", "cvxpy", "pandas", "casadi", "scipy.optimize", "clarabel")
    probe = (
        "import json, sys\n"
        "from windcli.cli import main\n"
        "code = 0\n"
        "try:\n    main(sys.argv[1:])\nexcept SystemExit as exc:\n    code = exc.code\n"
        f"print(json.dumps([code, [m for m in {heavy!r} if m in sys.modules]]), file=sys.stderr)\n"
    )
    args = ["capability", "--v-grid", "1", "--points", "3", "--out", str(tmp_path)]
    for extra, want in ((["--no-figure"], []), ([], ["matplotlib"])):
        done = subprocess.run(
            [sys.executable, "-c", probe, *args, *extra],
            capture_output=True,
            text=True,
            check=False,
            timeout=120,
        )
        code, loaded = json.loads(done.stderr.strip().splitlines()[-1])
        assert code in (0, None), done.stderr
        assert loaded == want

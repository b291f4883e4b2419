"""Every shipped study of the scenario kind, at reduced size where it is long, with its claims
asserted; the study CLI (list, run, table2); bad study files give exit 2 naming the key."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from windcli.cli import cli, main
from windcli.core.errors import InputError
from windcli.studies.runner import study_names
from windcli.studies.scenario import load_study_doc, load_study_file, read_study, run_study

SCENARIO_STUDIES = [n for n in study_names() if load_study_doc(n)[0]["study"].get("kind")]


def _reduced(name: str):
    spec = load_study_file(name)
    if spec.series:  # a synthetic year: the first two days, every 6th hour (8 steps)
        spec = dataclasses.replace(spec, scenarios=spec.scenarios[:8])
    return spec


#: the studies that take seconds even reduced (start-stop: 6.5 s, measured with --durations)
SLOW_STUDIES = {"start-stop"}


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_STUDIES else n for n in SCENARIO_STUDIES],
)
def test_shipped_study_claims_hold(name: str) -> None:
    if name.startswith("wake") or name == "rowp-year":  # rowp-year: PyWake's measured year
        pytest.importorskip("py_wake")  # the optional extra .[wake]
    run = run_study(_reduced(name))
    assert run.claims, f"study {name} asserts nothing"
    for c in run.claims:
        assert c.holds, f"{name}: {c.text}: {c.detail}"
    opt = [r for r in run.rows if r["method"] == "optimum"]
    assert all(r["status"] == "optimal" for r in opt)


def test_the_shipped_set_is_what_the_issue_lists() -> None:
    shipped = {"table2", "extremes", "unequal-wind", "loss-weight", "rules", "start-stop"}
    assert shipped | {"pcc-chart", "wake-direction"} <= set(study_names())


def test_rules_study_reports_energy_per_method() -> None:
    run = run_study(_reduced("rules"))
    methods = {e["method"] for e in run.energy}
    assert methods == {"optimum", "even", "proportional", "fixed_q"}
    for e in run.energy:
        assert e["hours"] == pytest.approx(48.0)  # 8 steps of 6 h
        assert e["losses_mwh"] > 0


def _run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def test_cli_list_and_run(tmp_path: Path) -> None:
    res = _run(["study", "list"])
    assert res.exit_code == 0
    for name in SCENARIO_STUDIES:
        assert name in res.output
    out = tmp_path / "lw"
    res = _run(["study", "run", "loss-weight", "--out", str(out)])
    assert res.exit_code == 0, res.output
    names = {p.name for p in out.iterdir()}
    assert {"results.csv", "results.md", "report.md", "claims.json", "tradeoff.png"} <= names
    claims = json.loads((out / "claims.json").read_text())["claims"]
    assert claims and all(c["holds"] for c in claims)
    assert "holds" in (out / "report.md").read_text()


def test_cli_table2_short_form(tmp_path: Path) -> None:
    res = _run(["study", "table2", "--out", str(tmp_path / "t2")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "t2" / "table2.csv").is_file()


def test_a_failing_claim_exits_1(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(
        '[study]\nname = "x"\nkind = "scenarios"\n[defaults]\ncase = "a"\n'
        '[[scenario]]\nname = "above"\np_mw = 3.0\n'
        '[[claim]]\ntext = "met"\nkind = "all"\ncolumn = "request_met"\nequals = true\n',
        encoding="utf-8",
    )
    res = _run(["study", "run", str(f), "--out", str(tmp_path / "o")])
    assert res.exit_code == 1
    assert "FAILS" in res.output


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[study]\nname = "x"\nkind = "scenarios"\nprak = "a"\n', "study.prak"),
        ('[study]\nname = "x"\nkind = "scenarios"\n[defaults]\np_mv = 2.0\n', "defaults.p_mv"),
        ('[study]\nname = "x"\nkind = "scenarios"\n[[scenario]]\np_mw = "big"\n', "p_mw"),
        ('[study]\nname = "x"\nkind = "scenarios"\npark = "nowhere.toml"\n', "study.park"),
        ('[study]\nkind = "scenarios"\n', "study.name"),
        ('[study]\nname = "x"\nkind = "scenarios"\n[grid]\np3 = 3\n', "grid.p3"),
        (
            '[study]\nname = "x"\nkind = "scenarios"\n[[claim]]\ntext = "t"\nkind = "maybe"\n',
            "claim[0].kind",
        ),
        ('[study]\nname = "x"\nkind = "scenarios"\n[[scenario]]\nrules = ["best"]\n', "rules"),
        (
            '[study]\nname = "x"\nkind = "scenarios"\n[defaults]\nobjective = "cheap"\n',
            "defaults.objective",
        ),
        (
            '[study]\nname = "x"\nkind = "scenarios"\n[series]\nmeasured = "nowhere"\n',
            "series.measured",
        ),
    ],
)
def test_bad_study_files_name_the_key(tmp_path: Path, text: str, needle: str, capsys) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        load_study_file(str(f))
    with pytest.raises(SystemExit) as exit_info:  # the entry point: one line, exit status 2
        main(["study", "run", str(f), "--out", str(tmp_path / "o")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_unknown_key_suggests_the_nearest() -> None:
    with pytest.raises(InputError, match="did you mean 'park'"):
        read_study({"study": {"name": "x", "kind": "scenarios", "prak": 1}}, "s.toml", None)


def test_a_scenario_takes_a_p_limit() -> None:
    """A curtailment cap in a study file (issue 19): over without deep cuts, met with them,
    met below the cap where the wind allows no more."""
    doc = {
        "study": {"name": "limits", "kind": "scenarios", "park": "paper_park.toml"},
        "defaults": {"case": "b", "wind_ms": 12.0, "q_mvar": 0.5},
        "scenario": [
            {"name": "cap", "p_limit_mw": 2.0},
            {"name": "deep", "p_limit_mw": 2.0, "deload_search": True, "allow_stop": True},
            {"name": "above", "p_limit_mw": 3.0},
        ],
    }
    rows = {r["scenario"]: r for r in run_study(read_study(doc, "<test>", None)).rows}
    assert not rows["cap"]["request_met"] and rows["cap"]["pcc_p_mw"] > 2.2
    # at the cap: the IPM's 1e-10 tolerance on a 100 MVA base, 1e-6 MW with room
    assert rows["deep"]["request_met"] and rows["deep"]["pcc_p_mw"] <= 2.0 + 1e-6
    assert rows["above"]["request_met"] and rows["above"]["pcc_p_mw"] < 3.0
    with pytest.raises(InputError, match="p_limit_mw"):
        bad = {**doc, "scenario": [{"name": "neg", "p_limit_mw": -1.0}]}
        run_study(read_study(bad, "<test>", None))


def test_a_measured_series_steps_its_10_minute_record() -> None:
    """``[series] measured = "pywake"``: PyWake's 10-minute winds, ``every`` counting 10-minute
    steps and each scenario standing for its share of hours (rowp-year: every 36th, 6 h)."""
    pytest.importorskip("py_wake")
    from windcli.resource.measured import measured_wind_ms

    spec = load_study_file("rowp-year")
    assert len(spec.scenarios) == 1460  # 52,559 steps, every 36th
    ws = measured_wind_ms("pywake")
    second = spec.scenarios[1]
    assert (second.name, second.time_h, second.step_h) == ("t=6h", 6.0, 6.0)
    assert second.values["wind_ms"] == pytest.approx(ws[36])
    assert second.values["objective"] == "paper"

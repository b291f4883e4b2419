"""windcli.api: the documented example runs, results are typed and framed, errors name the
Python parameters (and the command line says the flags)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from windcli import api
from windcli.cli import cli, main
from windcli.cli.params import PARAMETER_FLAGS
from windcli.core.errors import InputError

DOCS = Path(__file__).resolve().parents[2] / "docs" / "api.md"


def test_the_documented_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    blocks = re.findall(r"```python\n(.*?)```", DOCS.read_text(encoding="utf-8"), re.S)
    assert blocks, "docs/api.md has no python block"
    exec(compile(blocks[0], str(DOCS), "exec"), {})  # its own asserts check the results
    out = capsys.readouterr().out
    assert "optimal" in out


def test_dispatch_is_the_cli_dispatch(tmp_path: Path) -> None:
    d = api.dispatch(p_request_mw=2.2, q_request_mvar=0.4, case="b", wind_ms=[11, 11.5, 12, 12, 9])
    jpath = tmp_path / "d.json"
    res = CliRunner().invoke(
        cli,
        [
            "dispatch",
            "--case",
            "b",
            "--p-request",
            "2.2",
            "--q-request",
            "0.4",
            "--wind",
            "11,11.5,12,12,9",
            "--json",
            str(jpath),
        ],
    )
    assert res.exit_code == 0, res.output
    ref = json.loads(jpath.read_text())
    assert d.status == ref["status"] and d.request_met is ref["request_met"]
    frame = d.to_frame()
    assert list(frame.index) == [t["name"] for t in ref["turbines"]]
    # the same code path on the same inputs: equal to the last bit
    np.testing.assert_array_equal(frame["p_mw"], [t["p_mw"] for t in ref["turbines"]])
    np.testing.assert_array_equal(frame["q_mvar"], [t["q_mvar"] for t in ref["turbines"]])
    assert d.pcc_p_mw == ref["pcc"]["p_mw"] and d.losses_kw == ref["losses_kw"]
    assert d.verdict.startswith("request")


def test_failed_dispatch_frame_has_no_setpoints() -> None:
    d = api.dispatch(max_iter=1)
    assert d.status == "iteration_limit" and not d.success
    assert d.to_frame()["p_mw"].isna().all()


def test_sweep_accepts_a_frame_and_a_path(tmp_path: Path) -> None:
    frame = pd.DataFrame(
        {
            "time": [0.0, 600.0],
            "p_request_mw": [2.0, 2.1],
            "q_request_mvar": [0.3, 0.3],
            "available_mw": [0.5, 0.52],
        }
    )
    path = tmp_path / "s.csv"
    frame.to_csv(path, index=False)
    a = api.sweep(frame, case="b")
    b = api.sweep(path, case="b")
    pd.testing.assert_frame_equal(a.to_frame(), b.to_frame())
    assert len(a) == 2 and a.files == ()
    assert a.summary.n_step == 2


@pytest.mark.parametrize(
    ("call", "parameter"),
    [
        (lambda: api.dispatch(wind_ms=[10, 11]), "wind_ms"),
        (lambda: api.dispatch(available_mw=-1), "available_mw"),
        (lambda: api.dispatch(p_request_mw=float("nan")), "p_request_mw"),
        (lambda: api.dispatch(case="c"), "case"),
        (lambda: api.dispatch(weights=(0, 0, 0)), "weights"),
        (lambda: api.dispatch(solver="cplex"), "solver"),
        (lambda: api.dispatch(tol=1.0), "tol"),
        (lambda: api.dispatch(max_iter=0), "max_iter"),
        (lambda: api.dispatch(park=3.5), "park"),  # type: ignore[arg-type]
        (lambda: api.sweep({"time": [0]}, workers=0), "workers"),
        (lambda: api.sweep(_one_step(), chunk_steps=0), "chunk_steps"),
        (lambda: api.sweep(_one_step(), resume=True), "resume"),
        (lambda: api.sweep(42), "series"),  # type: ignore[arg-type]
    ],
)
def test_errors_name_python_parameters(call: object, parameter: str) -> None:
    with pytest.raises(InputError) as info:
        call()  # type: ignore[operator]
    assert info.value.source == parameter
    assert str(info.value).startswith(f"{parameter}: ")
    assert "--" not in str(info.value).split(":")[0]


def _one_step() -> dict[str, list[float]]:
    return {"time": [0.0], "p_request_mw": [1.0], "q_request_mvar": [0.0], "wind_ms": [10.0]}


def test_every_mapped_parameter_is_a_parameter_of_the_api() -> None:
    """The flag table names only real parameters (of dispatch or sweep)."""
    import inspect

    params = set(inspect.signature(api.dispatch).parameters) | set(
        inspect.signature(api.sweep).parameters
    )
    assert set(PARAMETER_FLAGS) <= params


def test_cli_says_the_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A library error raised with a parameter name reaches the terminal with the flag."""
    series = tmp_path / "s.csv"
    series.write_text("time,p_request_mw,q_request_mvar,wind_ms\n0,1,0,10\n")
    with pytest.raises(SystemExit) as info:
        main(["sweep", "--series", str(series), "--out", str(tmp_path / "o"), "--resume"])
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert err.startswith("error: --resume: folder"), err


def test_simulate_is_the_library_simulation() -> None:
    """api.simulate is the front door of windcli.dynamics.run.simulate_park: the same run, and
    its option rules (bad input names the Python parameter)."""
    from windcli.dynamics.run import simulate_park

    kw = {"case": "b", "t_end_s": 1.0, "request_at_s": 0.2, "model": "reduced"}
    ours, theirs = api.simulate(None, **kw), simulate_park(None, **kw)
    assert ours.status == theirs.status == "completed"
    np.testing.assert_array_equal(ours.pcc_p_mw, theirs.pcc_p_mw)
    with pytest.raises(InputError, match="case"):
        api.simulate(case="b", weights=(1.0, 0.0, 0.0))

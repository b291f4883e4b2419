"""Hostile inputs to ``windcli simulate`` (issue 8, sec. 4): each ends in one clear line and exit
status 2 (bad input) or 1 (a solve that fails), never a traceback or an out-of-memory."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from windcli.cli import main
from windcli.network.park import paper_park_path

PARK_TEXT = Path(paper_park_path()).read_text()


def _invoke(args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Run ``windcli simulate`` as the console script does (windcli.cli.main turns InputError
    into one line and exit 2); a traceback would escape as an exception other than SystemExit."""
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--no-figures", "--out", str(tmp_path / "out"), *args])
        raise SystemExit(0)
    cap = capsys.readouterr()
    return int(info.value.code or 0), cap.out + cap.err


def test_wind_change_after_the_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the wind file's only change lies after --t-end: once a ValueError in the settling times
    # (the re-dispatch at 50 s became the "last request" of a 10 s run)
    wind = tmp_path / "w.csv"
    wind.write_text("t_s,wind_ms\n0,12\n50,11\n")
    js = tmp_path / "s.json"
    code, out = _invoke(
        ["--wind-file", str(wind), "--t-end", "10", "--step", "0.05", "--json", str(js)],
        tmp_path,
        capsys,
    )
    assert code == 0, out
    data = json.loads(js.read_text())
    assert [r["t_s"] for r in data["requests"]] == [5.0]  # no re-dispatch beyond the run
    assert all(t["settling_time_s"] is not None for t in data["turbines"])


@pytest.mark.parametrize(
    "args", [["--t-end", "1e6"], ["--step", "1e-7"], ["--t-end", "1e5", "--step", "1e-3"]]
)
def test_too_many_samples_is_refused_before_the_run(
    args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # once an attempt to allocate 26 GiB (1e8 samples x 5 turbines x 7 states)
    code, out = _invoke(args, tmp_path, capsys)
    assert code == 2
    assert "--t-end/--step" in out and "samples" in out and "Traceback" not in out
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_tight_voltage_park_fails_as_a_solve(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # V limits 0.999..1.001 pu: the dispatch cannot meet them; once an IndexError in the summary
    park = tmp_path / "tight.toml"
    park.write_text(
        PARK_TEXT.replace("v_min_pu = 0.9\n", "v_min_pu = 0.999\n").replace(
            "v_max_pu = 1.1\n", "v_max_pu = 1.001\n"
        )
    )
    assert "v_max_pu = 1.001" in park.read_text()
    code, out = _invoke(["--park", str(park), "--t-end", "8"], tmp_path, capsys)
    assert code == 1
    assert "dispatch of the request at t = 5 s" in out and "Traceback" not in out


def test_markup_in_a_turbine_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    park = tmp_path / "markup.toml"
    park.write_text(PARK_TEXT.replace('"WT02"', '"[/]"'))
    js = tmp_path / "s.json"
    code, out = _invoke(["--park", str(park), "--t-end", "6", "--json", str(js)], tmp_path, capsys)
    assert code == 0, out
    assert json.loads(js.read_text())["turbines"][0]["name"] == "[/]"


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        # the request options are bounded where they are parsed (windcli/cli/options.py)
        (["--p-request", "1e308"], "--p-request"),
        (["--q-request", "-1e308"], "--q-request"),
        (["--weights", "1e300,1,1"], "--weights"),
    ],
)
def test_huge_requests_and_weights(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # once OverflowError inside the dispatch
    code, out = _invoke([*args, "--t-end", "6"], tmp_path, capsys)
    assert code == 2
    assert needle in out and "Traceback" not in out


def test_huge_request_in_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    req = tmp_path / "r.csv"
    req.write_text("t_s,p_mw,q_mvar\n1,1e308,0\n")
    code, out = _invoke(["--requests-file", str(req), "--t-end", "3"], tmp_path, capsys)
    assert code == 2 and "P at t = 1 s" in out


def test_duplicate_request_time_reads_cleanly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    req = tmp_path / "r.csv"
    req.write_text("t_s,p_mw,q_mvar\n1,2.5,1\n1,2.4,1\n")
    code, out = _invoke(["--requests-file", str(req), "--t-end", "3"], tmp_path, capsys)
    assert code == 2
    assert "= 1.0: expected times strictly increasing" in out  # not np.float64(1.0)

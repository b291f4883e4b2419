"""windcli sweep: every row is the single dispatch of its step, the chunked engine gives the same
rows serially, in processes and on Dask, an interrupted sweep resumes without losing or
recomputing a step, and bad series are one line with the row and the column."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from windcli import api
from windcli.cli import cli, main
from windcli.network.park import load_park

PAPER = ("WT02", "WT04", "WT06", "WT08", "WT10")


def write_series(
    path: Path,
    n: int,
    *,
    per_turbine: bool = True,
    kind: str = "wind_ms",
    seed: int = 3,
    start_s: float = 0.0,
) -> Path:
    """A slowly varying series (10-minute steps) on the paper park: winds around 9-12 m/s, a
    request that sometimes the park can meet and sometimes not."""
    rng = np.random.default_rng(seed)
    lines = []
    if kind == "wind_ms":
        base = np.clip(10.0 + np.cumsum(rng.normal(0.0, 0.3, n)), 5.0, 14.0)
        vals = base[:, None] + rng.normal(0.0, 0.4, (n, len(PAPER)))
    else:
        vals = np.clip(0.45 + rng.normal(0.0, 0.05, (n, len(PAPER))), 0.05, 0.66)
    p = 1.6 + 0.6 * np.sin(np.arange(n) / 4.0)
    q = 0.3 + 0.2 * np.cos(np.arange(n) / 5.0)
    if per_turbine:
        header = ["time", "p_request_mw", "q_request_mvar", *(f"{kind}:{t}" for t in PAPER)]
    else:
        header = ["time", "p_request_mw", "q_request_mvar", kind]
    lines.append(",".join(header))
    for k in range(n):
        cells = vals[k] if per_turbine else vals[k, :1]
        lines.append(
            ",".join(
                [f"{start_s + 600 * k:g}", f"{p[k]:.4f}", f"{q[k]:.4f}"]
                + [f"{v:.3f}" for v in cells]
            )
        )
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(argv)
        raise SystemExit(0)
    out, err = capsys.readouterr()
    code = info.value.code
    return (0 if code is None else int(code)), out, err


# ---- every row equals a single windcli dispatch ---------------------------------------------


@pytest.mark.parametrize(
    ("case", "kind", "warm", "batch"),
    [
        ("b", "wind_ms", False, True),
        ("a", "available_mw", False, True),
        ("b", "wind_ms", False, False),
        ("a", "available_mw", False, False),
        ("b", "wind_ms", True, False),
    ],
    ids=["b-wind", "a-available", "b-wind-serial", "a-available-serial", "b-wind-warm"],
)
def test_rows_equal_single_dispatches(
    tmp_path: Path, case: str, kind: str, warm: bool, batch: bool
) -> None:
    """Each row (warm-started within its chunk or not) against `windcli dispatch --json` on the
    same inputs. Cold rows solved one by one (--no-batch) are the dispatch to rounding (1e-12:
    the same code path). Cold rows of the batched IPM (the default with p3 > 0) to 1e-7 MW and
    MVAr (the issue asks 1e-6): it follows the serial IPM's iterates, with batched linear algebra
    that rounds differently (measured 1e-8 MW on the paper park, docs/ipm.md). Case a (p3 = 0)
    is solved one by one even with the batch on: its optimum is not unique where the request is
    met, and batched it ended 4.5e-9 MVAr away here (2.7e-6 MW on 1 of 60 steps elsewhere), so
    its rows must be the dispatch to 1e-12 - which fails if case a is batched.
    Warm-started rows (--warm-start, case b): P to 1e-4 MW and Q to 1e-3 MVAr:
    where the request is met the objective is nearly flat in how the turbines share P and Q
    (only the p3 loss term sees it), so tol 1e-10 fixes that split only to ~3.5e-5 MW on the
    paper park from another start (benchmarks/bench_sweep.py, 500 steps; docs/scale.md)."""
    series = write_series(tmp_path / "s.csv", 6, kind=kind)
    out = tmp_path / "out"
    res = CliRunner().invoke(
        cli,
        ["sweep", "--series", str(series), "--case", case, "--out", str(out), "--chunk-steps", "3"]
        + (["--warm-start"] if warm else [])
        + ([] if batch else ["--no-batch"]),
        catch_exceptions=False,
    )
    assert res.exit_code == 0, res.output
    rows = pd.read_parquet(out / "sweep.parquet")
    # steps 2, 3 and 5, 6: the chunks' later steps; case a (p3 = 0) starts every step cold. A
    # warm start whose active-set phase is not accepted is the cold solve (warm_start false):
    # measured, 3 of the 4 used it here
    assert not rows["warm_start"].iloc[[0, 3]].any()
    assert rows["warm_start"].sum() >= (3 if (warm and case == "b") else 0)
    assert rows["warm_start"].sum() <= (4 if (warm and case == "b") else 0)
    src = pd.read_csv(series)
    col = "--wind" if kind == "wind_ms" else "--available"
    for k in range(len(src)):
        values = ",".join(str(src[f"{kind}:{t}"][k]) for t in PAPER)
        jpath = tmp_path / f"d{k}.json"
        single = CliRunner().invoke(
            cli,
            [
                "dispatch",
                "--case",
                case,
                "--p-request",
                str(src["p_request_mw"][k]),
                "--q-request",
                str(src["q_request_mvar"][k]),
                col,
                values,
                "--json",
                str(jpath),
            ],
            catch_exceptions=False,
        )
        assert single.exit_code == 0, single.output
        d = json.loads(jpath.read_text())
        row = rows.iloc[k]
        p_tol, q_tol = (
            (1e-4, 1e-3)
            if row["warm_start"]
            else (1e-7, 1e-7)
            if (batch and case == "b")
            else (1e-12, 1e-12)
        )
        assert row["status"] == d["status"]
        assert bool(row["request_met"]) is d["request_met"]
        assert row["pcc_p_mw"] == pytest.approx(d["pcc"]["p_mw"], abs=p_tol)
        assert row["pcc_q_mvar"] == pytest.approx(d["pcc"]["q_mvar"], abs=p_tol)
        assert row["shortfall_p_mw"] == pytest.approx(d["shortfall_p_mw"], abs=p_tol)
        assert row["shortfall_q_mvar"] == pytest.approx(d["shortfall_q_mvar"], abs=p_tol)
        assert row["losses_kw"] == pytest.approx(d["losses_kw"], abs=1e3 * p_tol)  # MW in kW
        for t in d["turbines"]:
            assert row[f"p_mw:{t['name']}"] == pytest.approx(t["p_mw"], abs=p_tol)
            assert row[f"q_mvar:{t['name']}"] == pytest.approx(t["q_mvar"], abs=q_tol)


def test_warm_start_gives_the_cold_optimum(tmp_path: Path) -> None:
    """Warm-started rows against every step solved cold: the objective to 1e-9 relative (the
    issue's figure; both stop at tol 1e-10) or 1e-12 pu^2 absolute where the request is nearly
    met (objective ~1e-6 pu^2: the stopping test is on the scale of the gradient, not of the
    objective's value; 1e-12 pu^2 is a deviation of 1e-6 pu), P to 1e-4 MW and Q to 1e-3 MVAr
    (test_rows_equal_single_dispatches says why)."""
    series = write_series(tmp_path / "s.csv", 12)
    warm = api.sweep(series, case="b", chunk_steps=12, warm_start=True).to_frame()
    cold = api.sweep(series, case="b", chunk_steps=12).to_frame()
    # every step but the first tries the warm start; measured, 10 of the 11 used it (the other's
    # active-set phase was not accepted: the cold solve)
    assert not warm["warm_start"].iloc[0] and warm["warm_start"].sum() >= 10
    assert not cold["warm_start"].any()
    assert (warm["status"] == "optimal").all()
    np.testing.assert_allclose(warm["objective"], cold["objective"], rtol=1e-9, atol=1e-12)
    p_cols = [f"p_mw:{t}" for t in PAPER]
    q_cols = [f"q_mvar:{t}" for t in PAPER]
    np.testing.assert_allclose(warm[p_cols], cold[p_cols], rtol=0, atol=1e-4)
    np.testing.assert_allclose(warm[q_cols], cold[q_cols], rtol=0, atol=1e-3)


def test_a_failed_warm_start_is_solved_again_cold(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The automatic cold restart: a warm start that does not converge costs time, never the
    row (here the active-set phase is off and every interior point warm start is cut to one
    iteration, so each is restarted cold; then the phase alone, given no Newton step, so that
    it falls back to the cold solve at once). A row's iterations count the discarded ones."""
    import dataclasses

    from windcli.dispatch.solvers.ipm import IPMSolver

    real = IPMSolver.ipm_options
    series = write_series(tmp_path / "s.csv", 4)
    # one by one, as the warm sweep solves (the batch's least-loss pass 1 starts warm where
    # the request is short, batch_least_loss.first_pass_warm: other rounding of the excess)
    cold = api.sweep(series, case="b", batch=False).to_frame()
    for changes, discarded in (
        ({"warm_active_set": False, "warm_max_iter": 1}, 1),
        ({"warm_active_set_max_iter": 0}, 0),
    ):

        def failing(
            self: IPMSolver, options: Any, size: int | None = None, changes: Any = changes
        ) -> Any:
            return dataclasses.replace(real(self, options, size), **changes)

        monkeypatch.setattr(IPMSolver, "ipm_options", failing)
        rows = api.sweep(series, case="b", warm_start=True).to_frame()
        assert (rows["status"] == "optimal").all()
        assert not rows["warm_start"].any()  # every step ended cold ...
        # ... and is the cold solve, exactly, with the discarded iterations counted
        others = [c for c in rows.columns if c != "iterations"]
        pd.testing.assert_frame_equal(rows[others], cold[others])
        extra = (rows["iterations"] - cold["iterations"]).to_list()
        assert extra == [0] + [discarded] * 3, changes


# ---- the same rows whoever runs the chunks ---------------------------------------------------


def test_workers_give_the_serial_rows(tmp_path: Path) -> None:
    series = write_series(tmp_path / "s.csv", 8)
    serial = api.sweep(series, case="b", chunk_steps=3).to_frame()
    parallel = api.sweep(series, case="b", chunk_steps=3, workers=2).to_frame()
    pd.testing.assert_frame_equal(serial, parallel)  # exactly, row for row


def test_dask_cluster_gives_the_serial_rows(tmp_path: Path) -> None:
    """A running cluster reached by its address (a LocalCluster in this process, one worker
    thread: the same chunk function, the spec scattered to the worker)."""
    distributed = pytest.importorskip("dask.distributed")
    series = write_series(tmp_path / "s.csv", 6)
    serial = api.sweep(series, case="b", chunk_steps=2).to_frame()
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, scheduler_port=0, dashboard_address=None
    ) as cluster:
        out = tmp_path / "out"
        on_dask = api.sweep(
            series, case="b", chunk_steps=2, scheduler=cluster.scheduler_address, out_dir=out
        )
    pd.testing.assert_frame_equal(serial, on_dask.to_frame())
    pd.testing.assert_frame_equal(serial, pd.read_parquet(out / "sweep.parquet"))
    assert on_dask.summary.extra["dask_workers"] == 1


@pytest.mark.slow  # the client tries to connect until its 10 s timeout
def test_unreachable_scheduler_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("dask.distributed")
    series = write_series(tmp_path / "s.csv", 2)
    args = ["sweep", "--series", str(series), "--out", str(tmp_path / "o")]
    # a port the system gave this test and nothing listens on (bound, never listening), rather
    # than a fixed one that another process may hold
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        port = held.getsockname()[1]
        code, _, err = run_main([*args, "--scheduler", f"tcp://127.0.0.1:{port}"], capsys)
    assert code == 2 and err.startswith("error: --scheduler: address"), err


# ---- outputs, summary, failed steps -------------------------------------------------------------


def test_outputs_and_summary(tmp_path: Path) -> None:
    series = write_series(tmp_path / "s.csv", 5, per_turbine=False)
    out = tmp_path / "out"
    res = CliRunner().invoke(
        cli, ["sweep", "--series", str(series), "--case", "b", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert "energy requested" in res.output
    rows = pd.read_parquet(out / "sweep.parquet")
    csv_rows = pd.read_csv(out / "sweep.csv")
    assert list(rows.columns)[:14] == [
        "time",
        "p_request_mw",
        "q_request_mvar",
        "p_limit_mw",  # nan: no limit column in this series
        "status",
        "iterations",
        "warm_start",
        "pcc_p_mw",
        "pcc_q_mvar",
        "losses_kw",
        "objective",
        "request_met",
        "shortfall_p_mw",
        "shortfall_q_mvar",
    ]
    assert [c for c in rows.columns if c.startswith("p_mw:")] == [f"p_mw:{t}" for t in PAPER]
    assert list(csv_rows.columns) == list(rows.columns)
    np.testing.assert_allclose(csv_rows["pcc_p_mw"], rows["pcc_p_mw"], rtol=1e-9)  # %.10g
    summary = json.loads((out / "summary.json").read_text())
    hours = 600 / 3600  # every step lasts 10 minutes (the last as long as the one before)
    assert summary["steps"] == 5 and summary["optimal"] == 5
    assert summary["energy_requested_mwh"] == pytest.approx(rows["p_request_mw"].sum() * hours)
    assert summary["energy_delivered_mwh"] == pytest.approx(rows["pcc_p_mw"].sum() * hours)
    assert summary["deviation_mwh"] == pytest.approx(rows["shortfall_p_mw"].sum() * hours)
    assert summary["losses_mwh"] == pytest.approx(rows["losses_kw"].sum() * hours / 1e3)
    assert summary["not_met"] == int((~rows["request_met"]).sum())
    assert summary["run"]["computed_steps"] == 5


def test_iso_times_give_energy_by_duration(tmp_path: Path) -> None:
    text = (
        "time,p_request_mw,q_request_mvar,available_mw\n"
        "2024-01-01 00:00,1.0,0.0,0.3\n"
        "2024-01-01T00:30,1.0,0.0,0.3\n"
        "2024-01-01T01:30,1.0,0.0,0.3\n"
    )
    path = tmp_path / "s.csv"
    path.write_text(text)
    s = api.sweep(path)
    assert s.to_frame()["time"].dtype.kind == "M"
    # 0.5 h + 1 h + 1 h (the last step as long as the one before) at 1 MW requested
    assert s.summary.energy_requested_mwh == pytest.approx(2.5)


def test_failed_step_is_a_row_not_a_crash(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    series = write_series(tmp_path / "s.csv", 3)
    out = tmp_path / "out"
    code, _, err = run_main(
        ["sweep", "--series", str(series), "--out", str(out), "--max-iter", "2"], capsys
    )
    assert code == 1, err
    assert "3 of 3 steps not optimal" in err
    rows = pd.read_parquet(out / "sweep.parquet")
    assert (rows["status"] == "iteration_limit").all()
    assert rows["pcc_p_mw"].isna().all() and rows["p_mw:WT02"].isna().all()
    assert not rows["request_met"].any()
    assert rows["message"].str.len().min() > 0
    assert json.loads((out / "summary.json").read_text())["not_optimal"] == 3


# ---- bad series: exit 2, the row and the column ---------------------------------------------

GOOD = "time,p_request_mw,q_request_mvar,wind_ms\n0,2.0,0.5,10\n600,2.0,0.5,11\n1200,2.0,0.5,12\n"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (GOOD.replace("0.5,11", "0.5,"), "row 2 (line 3), column 'wind_ms' = '(missing)'"),
        (GOOD.replace("600,2.0", "600,abc"), "row 2 (line 3), column 'p_request_mw' = 'abc'"),
        (GOOD.replace("0.5,12", "0.5,nan"), "row 3 (line 4), column 'wind_ms' = 'nan'"),
        (GOOD.replace("0.5,12", "0.5,-3"), "row 3 (line 4), column 'wind_ms' = '-3'"),
        (GOOD.replace("1200,", "600,"), "row 3 (line 4), column 'time' = '600'"),
        (GOOD.replace("1200,", "xyz,"), "row 3 (line 4), column 'time' = 'xyz'"),
        (GOOD.replace("600,2.0,0.5,11", "600,2.0,0.5"), "row 2 (line 3) = '600,2.0,0.5'"),
        (
            "time,p_request_mw,q_request_mvar,available_mw\n0,1,0,0.5\n600,1,0,0.7\n",
            "row 2 (line 3), column 'available_mw' = 0.7: expected at most the rated power of WT02",
        ),
        (GOOD.replace("wind_ms", "wind_ms:WT99"), "column 'wind_ms:WT99' = 'WT99'"),
        (GOOD.replace("wind_ms", "wind_ms:WT4"), "(did you mean wind_ms:WT04?)"),
        (GOOD.replace("q_request_mvar", "q_requst_mvar"), "(did you mean 'q_request_mvar'?)"),
        (GOOD.replace(",wind_ms", ",speed"), "column 'speed'"),
        (
            "time,p_request_mw,q_request_mvar,wind_ms:WT02\n0,1,0,10\n",
            "missing wind_ms:WT04",
        ),
        (
            "time,p_request_mw,q_request_mvar,wind_ms,available_mw\n0,1,0,10,0.5\n",
            "one kind of availability",
        ),
        ("time,p_request_mw,q_request_mvar,wind_ms\n", "a header line and at least one data row"),
    ],
    ids=[
        "missing",
        "non-numeric",
        "nan",
        "negative",
        "time-not-increasing",
        "time-not-a-time",
        "short-row",
        "above-rated",
        "unknown-turbine",
        "nearest-turbine",
        "misspelt-column",
        "unknown-column",
        "turbine-without-column",
        "two-kinds",
        "no-rows",
    ],
)
def test_bad_series_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    path = tmp_path / "s.csv"
    path.write_text(text)
    out = tmp_path / "out"
    code, _, err = run_main(["sweep", "--series", str(path), "--out", str(out)], capsys)
    assert code == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: "), err
    assert expected in lines[0], err
    assert not out.exists()  # checked before any work or output


def test_out_under_a_file_is_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    series = write_series(tmp_path / "s.csv", 2)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    under = blocker / "sub"
    code, _, err = run_main(["sweep", "--series", str(series), "--out", str(under)], capsys)
    assert code == 2 and err.startswith("error: --out: path"), err
    code, _, err = run_main(["sweep", "--series", str(series), "--out", str(blocker)], capsys)
    assert code == 2 and "is a file" in err, err


# ---- interrupted and resumed ----------------------------------------------------------------


def test_interrupted_sweep_resumes_without_recomputing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C after two chunks: exit 130, the two chunk files kept; --resume computes the other
    chunks only, and the table is the one an uninterrupted sweep writes."""
    import windcli.sweep.scale as scale

    series = write_series(tmp_path / "s.csv", 10)
    args = ["sweep", "--series", str(series), "--case", "b", "--chunk-steps", "3"]
    reference = api.sweep(series, case="b", chunk_steps=3).to_frame()
    computed: list[int] = []
    real = scale.run_chunk

    def interrupting(spec: Any, chunk: Any, on_step: Any = None) -> Any:
        if len(computed) == 2:
            raise KeyboardInterrupt
        computed.append(chunk.index)
        return real(spec, chunk, on_step)

    monkeypatch.setattr(scale, "run_chunk", interrupting)
    out = tmp_path / "out"
    code, _, err = run_main([*args, "--out", str(out)], capsys)
    assert code == 130, err
    assert "6 of 10 steps are kept" in err and "--resume" in err
    assert sorted(p.name for p in (out / "chunks").glob("chunk-*")) == [
        "chunk-000000.parquet",
        "chunk-000001.parquet",
    ]
    assert not (out / "sweep.parquet").exists()

    computed.clear()
    monkeypatch.setattr(
        scale,
        "run_chunk",
        lambda spec, chunk, on_step=None: (
            computed.append(chunk.index),
            real(spec, chunk, on_step),
        )[1],
    )
    code, _, err = run_main([*args, "--out", str(out), "--resume"], capsys)
    assert code == 0, err
    assert computed == [2, 3]  # only the chunks without a file
    pd.testing.assert_frame_equal(pd.read_parquet(out / "sweep.parquet"), reference)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["computed_steps"] == 4 and summary["run"]["resumed_steps"] == 6


def test_the_table_is_its_chunk_files_read_back(tmp_path: Path) -> None:
    """A sweep's table is made from the chunk frames it wrote, not from reading its chunk files
    back: the same frame, every dtype and bit (Parquet round-trips each column), whatever the
    rows hold (a stopped step's nan, a message, the least-loss columns)."""
    from windcli.sweep.store import SweepStore

    series = write_series(tmp_path / "s.csv", 10)
    out = tmp_path / "out"
    run = api.sweep(series, case="b", chunk_steps=3, out_dir=out)
    read_back = SweepStore(out).read_chunks(4)
    assert run.to_frame().equals(read_back)
    pd.testing.assert_frame_equal(run.to_frame(), read_back, check_exact=True)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "sweep.parquet"), read_back)


@pytest.mark.slow
def test_killed_sweep_resumes(tmp_path: Path) -> None:
    """SIGKILL while it runs (a real process): every chunk file on disk is whole, no temporary
    file is left behind, and --resume computes exactly the steps without a file."""
    series = write_series(tmp_path / "s.csv", 24)
    out = tmp_path / "out"
    base = [
        sys.executable,
        "-c",
        "from windcli.cli import main; main()",
        "sweep",
        "--series",
        str(series),
        "--case",
        "b",
        "--chunk-steps",
        "2",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(base, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "chunks").glob("chunk-*.parquet"))) >= 2:
            break
        time.sleep(0.02)
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    kept = sorted((out / "chunks").glob("chunk-*.parquet"))
    kept_rows = sum(len(pd.read_parquet(p)) for p in kept)  # each one readable, whole
    assert kept_rows == 2 * len(kept)
    if proc.returncode == -signal.SIGKILL:
        assert not (out / "sweep.parquet").exists()
    res = subprocess.run([*base, "--resume"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert not list((out / "chunks").glob(".*.tmp"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["resumed_steps"] == kept_rows
    assert summary["run"]["computed_steps"] == 24 - kept_rows
    reference = api.sweep(series, case="b", chunk_steps=2).to_frame()
    pd.testing.assert_frame_equal(pd.read_parquet(out / "sweep.parquet"), reference)


def test_resume_refuses_other_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    series = write_series(tmp_path / "s.csv", 2)
    out = tmp_path / "out"
    args = ["sweep", "--series", str(series), "--out", str(out)]
    assert run_main(args, capsys)[0] == 0
    code, _, err = run_main([*args, "--case", "b", "--resume"], capsys)
    assert code == 2 and err.startswith("error: --resume: inputs"), err
    code, _, err = run_main(
        ["sweep", "--series", str(series), "--out", str(tmp_path / "new"), "--resume"], capsys
    )
    assert code == 2 and err.startswith("error: --resume: folder"), err


def test_resume_refuses_rows_of_other_code(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The digest covers the code (the version number stayed 0.1.0 across many changes): rows
    of an earlier windcli are not mixed with this one's."""
    from windcli.sweep import engine

    series = write_series(tmp_path / "s.csv", 2)
    args = ["sweep", "--series", str(series), "--out", str(tmp_path / "out")]
    assert run_main(args, capsys)[0] == 0
    monkeypatch.setattr(engine, "code_digest", lambda: "another windcli")
    code, _, err = run_main([*args, "--resume"], capsys)
    assert code == 2 and err.startswith("error: --resume: inputs"), err


def test_source_digest_sees_every_source_file(tmp_path: Path) -> None:
    """One byte changed in any .py or .c file, or a file added, changes the digest; other files
    do not."""
    from windcli.sweep.engine import source_digest

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "k.c").write_text("int f(void) { return 1; }\n")
    first = source_digest(pkg)
    assert source_digest(pkg) == first
    (pkg / "notes.txt").write_text("not code")
    assert source_digest(pkg) == first
    (pkg / "sub" / "k.c").write_text("int f(void) { return 2; }\n")
    second = source_digest(pkg)
    assert second != first
    (pkg / "sub" / "b.py").write_text("")
    assert source_digest(pkg) != second
    assert source_digest(pkg, "numpy 2") != source_digest(pkg, "numpy 3")


def test_a_new_sweep_replaces_the_old_one(tmp_path: Path) -> None:
    """An output folder holds one sweep: a rerun with fewer chunks leaves no stale chunk."""
    out = tmp_path / "out"
    api.sweep(write_series(tmp_path / "a.csv", 6), out_dir=out, chunk_steps=2)
    assert len(list((out / "chunks").glob("chunk-*"))) == 3
    api.sweep(write_series(tmp_path / "b.csv", 2), out_dir=out, chunk_steps=2)
    assert len(list((out / "chunks").glob("chunk-*"))) == 1
    assert len(pd.read_parquet(out / "sweep.parquet")) == 2


def test_series_reads_per_turbine_names_of_a_generated_park(tmp_path: Path) -> None:
    from windcli.network.generate import dumps_park, generate_park_doc

    park_path = tmp_path / "g.toml"
    park_path.write_text(dumps_park(generate_park_doc(2, 2, preset="paper")))
    names = load_park(park_path).turbine_names
    cols = ",".join(f"available_mw:{n}" for n in names)
    vals = ",".join("0.4" for _ in names)
    path = tmp_path / "s.csv"
    path.write_text(f"time,p_request_mw,q_request_mvar,{cols}\n0,1.2,0.2,{vals}\n")
    frame = api.sweep(path, park_path, case="b").to_frame()
    assert frame["status"].tolist() == ["optimal"]
    assert [c for c in frame.columns if c.startswith("p_mw:")] == [f"p_mw:{n}" for n in names]


def test_frame_csv_is_the_pandas_text() -> None:
    """frame_csv writes what pandas' to_csv writes (the booleans as true/false): floats to 10
    significant digits, NaN empty, inf, -0, integers, and RFC 4180 quoting of a message."""
    from windcli.sweep.store import frame_csv

    rng = np.random.default_rng(1)
    n = 40
    frame = pd.DataFrame(
        {
            "time": np.arange(n) * 600.0,
            "status": ["optimal"] * (n - 1) + ["numerical_failure"],
            "message": ["", 'a, "quoted"\nmessage', None, "plain"] * (n // 4),
            "iterations": rng.integers(0, 200, n),
            "warm_start": rng.random(n) < 0.5,
            "request_met": rng.random(n) < 0.5,
            "p_mw:WT,1": rng.normal(0.0, 1e3, n) * 10.0 ** rng.integers(-12, 12, n),
        }
    )
    frame.loc[3, "p_mw:WT,1"] = np.nan
    frame.loc[4, "p_mw:WT,1"] = np.inf
    frame.loc[5, "p_mw:WT,1"] = -0.0
    frame.loc[6, "time"] = -np.inf
    old = frame.copy()
    for col in ("warm_start", "request_met"):
        old[col] = np.where(old[col].to_numpy(), "true", "false")
    for f in (frame, frame.iloc[:0]):
        o = old.iloc[: len(f)]
        assert frame_csv(f) == o.to_csv(index=False, float_format="%.10g", lineterminator="\n")


def test_iso_times_in_sweep_csv_are_date_times(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """sweep.csv writes ISO times as date-times (as pandas' to_csv did), not as nanoseconds
    since 1970 (frame_csv took a datetime64 column's tolist(), which gives integers)."""
    path = tmp_path / "s.csv"
    path.write_text(
        "time,p_request_mw,q_request_mvar,available_mw\n"
        "2024-01-01 00:00,1.0,0.0,0.3\n"
        "2024-01-01T00:30,1.0,0.0,0.3\n"
    )
    out = tmp_path / "out"
    code, _, err = run_main(["sweep", "--series", str(path), "--out", str(out)], capsys)
    assert code == 0, err
    times = (out / "sweep.csv").read_text().splitlines()[1:]
    assert [t.split(",")[0] for t in times] == ["2024-01-01 00:00:00", "2024-01-01 00:30:00"]


def test_frame_csv_other_dtypes_are_the_pandas_text() -> None:
    """Date-times (with NaT, sub-second, dates only), time deltas and float32 as pandas writes
    them."""
    from windcli.sweep.store import frame_csv

    t = np.array(["2024-01-01T00:10", "NaT", "2024-01-01T00:20:00.5"], dtype="datetime64[ns]")
    frames = [
        pd.DataFrame({"time": t, "x": [1.0, 2.0, 3.0]}),
        pd.DataFrame({"time": t[[0, 1]].astype("datetime64[D]").astype("datetime64[ns]")}),
        pd.DataFrame({"dt": np.diff(t[[0, 2, 0]]), "y": np.float32([0.1, 1e-7])}),
    ]
    for f in frames:
        assert frame_csv(f) == f.to_csv(index=False, float_format="%.10g", lineterminator="\n")


def _stopping_series(path: Path, n: int, seed: int) -> Path:
    """Paper park, winds around 9 m/s with a turbine below cut-in (stopped: P = Q = 0, fixed
    variables) on ~15 % of its steps, requests jumping between 0.2 and 3.5 MW."""
    rng = np.random.default_rng(seed)
    wind = 9.0 + np.cumsum(rng.normal(0.0, 0.5, n))[:, None] + rng.normal(0.0, 0.5, (n, 5))
    wind = np.clip(wind, 0.0, 30.0)
    wind[rng.random((n, 5)) < 0.15] = 2.0
    p, q = rng.uniform(0.2, 3.5, n), rng.uniform(-0.5, 0.8, n)
    lines = ["time,p_request_mw,q_request_mvar," + ",".join(f"wind_ms:{t}" for t in PAPER)]
    for k in range(n):
        cells = [f"{600 * k}", f"{p[k]:.4f}", f"{q[k]:.4f}", *(f"{v:.3f}" for v in wind[k])]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_warm_sweep_rows_solved_cold_are_the_single_dispatch(tmp_path: Path) -> None:
    """A --warm-start row whose warm start was not taken (warm_start false) is the single
    dispatch bit for bit, also with a stopped turbine: the cold solve takes the fixed variables
    out as the registry's IPM does (it solved the whole problem: 12 of 30 such rows differed,
    by up to 3.3e-7 MW, every one with a stopped turbine)."""
    # seed 2: on seed 1 the active-set phase's inner updates (docs/ipm.md, round 5) take the
    # warm start on 47 of 60 steps and leave 4 cold rows with a stopped turbine (33 and 10
    # before); seed 2 leaves 11 of them, with 32 warm rows
    path = _stopping_series(tmp_path / "s.csv", 60, 2)
    warm = api.sweep(path, case="b", warm_start=True).to_frame()
    single = api.sweep(path, case="b", batch=False).to_frame()
    cold = ~warm["warm_start"].to_numpy()
    stopped = (single[[f"p_mw:{t}" for t in PAPER]].to_numpy() == 0.0).any(axis=1)
    assert np.sum(cold & stopped) >= 5 and warm["warm_start"].sum() >= 10  # both kinds met
    cols = [c for c in single.columns if c.startswith(("p_mw:", "q_mvar:", "pcc_", "objective"))]
    a, b = warm.loc[cold, cols].to_numpy(), single.loc[cold, cols].to_numpy()
    assert np.array_equal(a, b), np.max(np.abs(a - b))
    # and they cost the cold iterations plus the Newton steps of the abandoned phase
    assert np.all(warm["iterations"][cold] >= single["iterations"][cold])


def test_warm_rows_the_checks_contradict_count_the_warm_iterations(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A warm point the independent checks contradict is solved again cold; the row's
    iterations are everything the step cost (docs/scale.md), the warm attempt's included."""
    import dataclasses

    from windcli.sweep.engine import StepSolver

    original = StepSolver._warm_ipm
    spent: list[int] = []

    def spoiled(self: Any, problem: Any, prev: Any) -> tuple[Any, bool]:
        outcome, _ = original(self, problem, prev)
        spent.append(outcome.iterations)
        return dataclasses.replace(outcome, x=outcome.x * 1.5), True  # the checks refuse it

    series = write_series(tmp_path / "s.csv", 4)
    single = api.sweep(series, case="b", batch=False).to_frame()
    monkeypatch.setattr(StepSolver, "_warm_ipm", spoiled)
    warm = api.sweep(series, case="b", warm_start=True).to_frame()
    assert len(spent) == 3 and not warm["warm_start"].any()
    want = single["iterations"].to_numpy() + np.array([0, *spent])
    assert warm["iterations"].tolist() == want.tolist()


def test_an_abandoned_active_set_phase_counts_in_the_solve_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Where the warm start's active-set phase is not accepted and the step is solved cold, the
    phase's time is in the outcome's solve_time_s, as its Newton steps are in its iterations."""
    import windcli.optimize.ipm.active_set as active_set
    from windcli.dispatch.problem import Request, Weights
    from windcli.resource.availability import resolve_availability
    from windcli.sweep.engine import StepSolver, SweepSettings

    def slow_refusal(*args: Any, **kwargs: Any) -> active_set.ActiveSetOutcome:
        time.sleep(0.2)  # a phase that took 0.2 s and was not accepted
        return active_set.ActiveSetOutcome(None, 3, "refused for the test")

    park = load_park(None)
    solver = StepSolver(park, Weights.case("b"), SweepSettings(warm_start=True))
    avail = resolve_availability(park)
    first = solver.solve(Request(2.5, 0.5), avail, None)
    monkeypatch.setattr(active_set, "solve_active_set", slow_refusal)
    step = solver.solve(Request(2.4, 0.5), avail, first)
    assert not step.warm and step.outcome.extra["warm_iterations_discarded"] == 3
    assert step.outcome.solve_time_s >= 0.2  # the sleep is in it (not a speed assertion)


def test_frame_csv_reads_back_a_carriage_return() -> None:
    """A message with a carriage return is quoted, so that it reads back as one field (the
    text pandas writes with "\\n" lines leaves it bare, and read_csv splits the row there)."""
    import io

    from windcli.sweep.store import frame_csv

    f = pd.DataFrame({"a": [1, 2], "message": ["x\ry", "z"]})
    assert pd.read_csv(io.StringIO(frame_csv(f))).to_dict("list") == f.to_dict("list")


_FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from(
    [0.0, -0.0, 1e-300, -5e-324, 1.7976931348623157e308, 0.1, 1e16, 123456789012.5]
)
_TEXT = st.text(alphabet=st.sampled_from(list('ab ,"\n;x\t')), max_size=6)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 6).flatmap(
        lambda n: st.tuples(
            st.lists(_FLOATS, min_size=n, max_size=n),
            st.lists(st.integers(-(2**62), 2**62), min_size=n, max_size=n),
            st.lists(st.booleans(), min_size=n, max_size=n),
            st.lists(st.none() | _TEXT, min_size=n, max_size=n),
            st.lists(st.integers(0, 2**32) | st.none(), min_size=n, max_size=n),
        )
    )
)
def test_frame_csv_is_the_pandas_text_on_any_values(cols: tuple[list[Any], ...]) -> None:
    """frame_csv against pandas' to_csv on the column kinds of a sweep frame: floats (NaN,
    infinities, -0, subnormals, the largest), integers, the two boolean columns, messages
    (None, commas, quotes, line breaks) and ISO times (NaT)."""
    from windcli.sweep.store import frame_csv

    floats, ints, bools, texts, secs = cols
    frame = pd.DataFrame(
        {
            "time": pd.to_datetime(
                [None if s is None else s * 10**5 + s % 7 for s in secs], unit="us"
            ).to_numpy(),
            "p_mw:WT 1": np.array(floats, dtype=float),
            "iterations": np.array(ints, dtype=np.int64),
            "warm_start": np.array(bools),
            "request_met": np.array(bools[::-1]),
            "message": texts,
        }
    )
    old = frame.copy()
    for col in ("warm_start", "request_met"):
        old[col] = np.where(old[col].to_numpy(), "true", "false")
    assert frame_csv(frame) == old.to_csv(index=False, float_format="%.10g", lineterminator="\n")


@pytest.mark.xfail(
    strict=True,
    reason=(
        "defect: --warm-start can end at another local optimum than the single dispatch: on "
        "this 2-step series (winds and requests far apart) the active-set phase is accepted "
        "at a KKT point whose objective is above the single dispatch's (0.34 % at stop 25, "
        "3.5e-5 relative at stop 27), Q set-points apart; the checks accept it (a KKT "
        "point), so 'a warm start can cost time, never a result' (StepSolver.solve) does not "
        "hold. No small fix: the phase cannot tell a worse local optimum from the cold one"
    ),
)
def test_warm_start_after_a_large_change_is_the_single_dispatch_optimum(tmp_path: Path) -> None:
    path = tmp_path / "s.csv"
    path.write_text(
        "time,p_request_mw,q_request_mvar,"
        + ",".join(f"wind_ms:{t}" for t in PAPER)
        + "\n0,0.9567,0.3762,21.518,2.504,6.125,9.774,15.300"
        + "\n600,1.2014,-0.2541,11.076,24.066,7.187,16.041,21.445\n"
    )
    warm = api.sweep(path, case="b", warm_start=True).to_frame()
    single = api.sweep(path, case="b", batch=False).to_frame()
    assert warm["warm_start"].tolist() == [False, True]  # the step under test is warm
    rel = abs(warm["objective"][1] - single["objective"][1]) / single["objective"][1]
    assert rel <= 1e-6

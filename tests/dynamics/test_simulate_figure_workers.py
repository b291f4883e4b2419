"""simulate's figures drawn by worker processes (windcli/dynamics/figure_worker.py): the same
files as drawn in the command's own process, the set still written whole, and a worker that
fails replaced by drawing in-process."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from cli_runs import run

from windcli.dynamics.figure_worker import COST, default_workers, share
from windcli.dynamics.figures import STEMS

ARGS = ["simulate", "--case", "b", "--t-end", "6", "--step", "0.05"]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_share_gives_the_overview_one_worker_and_the_singles_the_other() -> None:
    groups = share(STEMS, 2)
    assert groups[0] == ["overview"]
    assert sorted(groups[1]) == sorted(s for s in STEMS if s != "overview")
    assert share(STEMS, 1) == [sorted(STEMS, key=lambda s: -COST.get(s, 1.0))]
    assert share(["p"], 2) == [["p"]]  # no empty job


def test_workers_draw_the_same_files_as_the_command_itself(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sets = {}
    for n in ("2", "0"):
        monkeypatch.setenv("WINDCLI_FIGURE_WORKERS", n)
        assert default_workers() == int(n)
        out = tmp_path / f"w{n}"
        res = run([*ARGS, "--out", str(out)])
        assert res.exit_code == 0, res.output
        sets[n] = _files(out)
    assert sorted(sets["2"]) == sorted(
        ["simulate.csv", "simulate.parquet", *(f"simulate-{s}.png" for s in STEMS)]
    )
    for name, data in sets["0"].items():  # Agg's PNGs are deterministic: byte for byte
        assert sets["2"][name] == data, name


def test_a_failing_worker_is_replaced_by_drawing_in_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WINDCLI_FIGURE_WORKERS", "2")
    monkeypatch.setattr(sys, "executable", "/bin/false")  # the workers exit 1 at once
    out = tmp_path / "out"
    res = run([*ARGS, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert {f"simulate-{s}.png" for s in STEMS} <= set(_files(out))


@pytest.mark.parametrize("workers", ["1", "0"])
def test_figures_overview_draws_the_sheet_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, workers: str
) -> None:
    monkeypatch.setenv("WINDCLI_FIGURE_WORKERS", workers)
    out = tmp_path / "out"
    res = run([*ARGS, "--figures", "overview", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert sorted(_files(out)) == ["simulate-overview.png", "simulate.csv", "simulate.parquet"]


def test_no_worker_process_to_be_had_draws_in_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WINDCLI_FIGURE_WORKERS", "2")
    monkeypatch.setattr(sys, "executable", str(tmp_path / "no-such-python"))  # Popen: OSError
    out = tmp_path / "out"
    res = run([*ARGS, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert {f"simulate-{s}.png" for s in STEMS} <= set(_files(out))

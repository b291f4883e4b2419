"""windcli.core.io: inputs read only from regular files, outputs written whole (one file, one
folder as
one set), paths checked before the work; and determinism: the same inputs give the same bytes."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
from cli_runs import run

import windcli.core.io as wio
from windcli.core.errors import InputError, OutputError
from windcli.core.io import OutputDir, check_outputs, read_input_text, write_text_atomic

# ---- inputs --------------------------------------------------------------------------------------


def test_read_input_text_refuses_what_is_not_a_regular_file(tmp_path: Path) -> None:
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a pipe"):
        read_input_text(fifo, "park file")
    with pytest.raises(InputError, match="not a folder"):
        read_input_text(tmp_path, "park file")
    with pytest.raises(InputError, match="an existing park file"):
        read_input_text(tmp_path / "missing", "park file")


def test_read_input_text_size_cap_and_bom(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "p.toml"
    path.write_bytes("\ufeffa = 1\n".encode())
    assert read_input_text(path, "x") == "a = 1\n"  # a byte-order mark is not text
    monkeypatch.setattr(wio, "MAX_INPUT_BYTES", 4)
    with pytest.raises(InputError, match="at most 4 bytes"):
        read_input_text(path, "x")


# ---- output paths -----------------------------------------------------------------------------


def test_hard_link_of_an_input_is_the_input(tmp_path: Path) -> None:
    park = tmp_path / "p.toml"
    park.write_text("x")
    os.link(park, tmp_path / "same.toml")
    with pytest.raises(InputError, match="other than the input --park"):
        check_outputs(files={"--json": tmp_path / "same.toml"}, inputs={"--park": park})


def test_output_folder_equal_to_an_output_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="other than --json"):
        check_outputs(
            files={"--json": tmp_path / "x"}, folders={"--out": (tmp_path / "x", ("*.csv",))}
        )


def test_unwritable_folder_is_refused_before_the_work(tmp_path: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(InputError, match="writable"):
            check_outputs(files={"--json": ro / "x.json"})
    finally:
        ro.chmod(0o700)


# ---- one folder as one set ----------------------------------------------------------------------

OWNED = ("a.csv", "b-*.png")


def _stage(out: OutputDir, files: dict[str, str]) -> None:
    with out.writing() as stage:
        for name, text in files.items():
            (stage / name).write_text(text)


def _contents(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(folder.iterdir())}


def test_output_dir_replaces_the_set_and_keeps_foreign_files(tmp_path: Path) -> None:
    target = tmp_path / "out"
    _stage(OutputDir(target, "--out", OWNED), {"a.csv": "1", "b-1.png": "p1", "b-2.png": "p2"})
    (target / "notes.txt").write_text("mine")
    out = OutputDir(target, "--out", OWNED)
    _stage(out, {"a.csv": "2"})
    assert _contents(target) == {"a.csv": "2", "notes.txt": "mine"}  # no stale b-*.png
    assert out.files == [target / "a.csv"]
    assert sorted(os.listdir(tmp_path)) == ["out"]  # no staging folder left


def test_output_dir_keeps_the_old_set_when_the_work_fails(tmp_path: Path) -> None:
    target = tmp_path / "out"
    _stage(OutputDir(target, "--out", OWNED), {"a.csv": "old"})
    out = OutputDir(target, "--out", OWNED)
    with pytest.raises(KeyboardInterrupt), out.writing() as stage:
        (stage / "a.csv").write_text("half")
        raise KeyboardInterrupt
    assert _contents(target) == {"a.csv": "old"}
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_killed_runs_staging_is_removed_by_the_next_run(tmp_path: Path) -> None:
    """SIGKILL leaves a hidden staging folder; the next run into the target removes it (not
    one of a run still going)."""
    stale = tmp_path / f".out.windcli-{2**22 + 12345}-abcdef"  # a pid no process has
    stale.mkdir()
    (stale / "a.csv").write_text("half")
    alive = tmp_path / f".out.windcli-{os.getppid()}-abcdef"
    alive.mkdir()
    _stage(OutputDir(tmp_path / "out", "--out", OWNED), {"a.csv": "1"})
    assert sorted(os.listdir(tmp_path)) == [alive.name, "out"]


def test_output_dir_without_atomic_exchange(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where renameat2(RENAME_EXCHANGE) is missing, two renames do the swap."""
    monkeypatch.setattr(wio, "_exchange", lambda a, b: False)
    target = tmp_path / "out"
    _stage(OutputDir(target, "--out", OWNED), {"a.csv": "1", "b-1.png": "p"})
    _stage(OutputDir(target, "--out", OWNED), {"a.csv": "2"})
    assert _contents(target) == {"a.csv": "2"}
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_working_folder_is_not_an_output_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path / "sub")
    for path in (".", "..", str(tmp_path)):
        with pytest.raises(InputError, match="working folder"):
            OutputDir(path, "--out", OWNED)


def test_output_dir_follows_a_symlinked_folder(tmp_path: Path) -> None:
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    _stage(OutputDir(link, "--out", OWNED), {"a.csv": "1"})
    assert link.is_symlink() and _contents(real) == {"a.csv": "1"}


def test_write_failure_in_a_folder_is_output_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "out"
    _stage(OutputDir(target, "--out", OWNED), {"a.csv": "old"})
    out = OutputDir(target, "--out", OWNED)
    with pytest.raises(OutputError, match="No space left"), out.writing():
        raise OSError(28, "No space left on device")
    assert _contents(target) == {"a.csv": "old"}


def test_temporary_name_of_a_long_file_name_fits(tmp_path: Path) -> None:
    """A 250-byte name is valid; its temporary sibling must be too."""
    path = tmp_path / ("n" * 250)
    write_text_atomic(path, "x")
    assert path.read_text() == "x"


# ---- determinism: same inputs, same bytes (timing fields aside) ----------------------------------

TIMING = {"build_time_s", "solve_time_s", "wall_time_s", "time_s"}


def _without_timing(data: Any) -> Any:
    if isinstance(data, dict):
        return {k: _without_timing(v) for k, v in data.items() if k not in TIMING}
    if isinstance(data, list):
        return [_without_timing(v) for v in data]
    return data


def _twice(args_for: Any, tmp_path: Path) -> tuple[dict[str, bytes], dict[str, bytes]]:
    snaps = []
    for k in range(2):
        folder = tmp_path / f"run{k}"
        folder.mkdir(parents=True)
        result = run(args_for(folder))
        assert result.exit_code == 0, result.output
        snaps.append(
            {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
        )
    return snaps[0], snaps[1]


def test_dispatch_is_deterministic(tmp_path: Path) -> None:
    a, b = _twice(
        lambda d: [
            "dispatch",
            "--case",
            "b",
            "--json",
            str(d / "o.json"),
            "--csv",
            str(d / "o.csv"),
        ],
        tmp_path,
    )
    assert a["o.csv"] == b["o.csv"]
    ja, jb = (json.loads(x["o.json"]) for x in (a, b))
    assert _without_timing(ja) == _without_timing(jb)
    # and the bytes too, once the timing values are blanked
    assert json.dumps(_without_timing(ja)) == json.dumps(_without_timing(jb))


def test_simulate_study_and_curves_are_deterministic(tmp_path: Path) -> None:
    def args(d: Path) -> list[str]:
        return ["simulate", "--t-end", "6", "--step", "0.05", "--out", str(d / "sim")]

    a, b = _twice(args, tmp_path / "s")
    assert a == b  # CSV, Parquet and every PNG, byte for byte
    a, b = _twice(lambda d: ["study", "table2", "--out", str(d / "t2")], tmp_path / "t")
    assert a == b
    a, b = _twice(lambda d: ["turbine", "curves", "--out", str(d / "c")], tmp_path / "c")
    assert a == b

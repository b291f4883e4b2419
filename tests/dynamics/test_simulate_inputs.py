"""simulate's input files are read as every input is (windcli.core.io.read_input_text): a FIFO or
/dev/stdin given as --wind-file hung the command (it waited for a writer, or read a terminal)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from cli_runs import assert_bad_input, run

WIND = b"t_s,wind_ms\n0,12\n"


class FifoWriter:
    """Writes ``data`` into the FIFO ``path`` whenever a reader opens it, until stopped: the
    test then cannot hang, whether the command reads the FIFO (the old defect: the run goes on
    with the data) or refuses it (nobody ever opens it for reading)."""

    def __init__(self, path: Path, data: bytes) -> None:
        self.path, self.data = path, data
        self.stop = threading.Event()
        self.opened = 0
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self.stop.wait(0.01):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError as exc:  # ENXIO: no reader yet
                if exc.errno != errno.ENXIO:
                    raise
                continue
            self.opened += 1
            try:
                os.write(fd, self.data)
            finally:
                os.close(fd)

    def __enter__(self) -> FifoWriter:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=5)


@pytest.mark.parametrize(
    ("option", "data"),
    [
        ("--wind-file", WIND),
        ("--requests-file", b"t_s,p_mw,q_mvar\n1,2.5,1.0\n"),
        ("--frequency-file", b"t_s,f_hz\n0,50\n"),
    ],
)
def test_a_fifo_input_is_refused_at_once(tmp_path: Path, option: str, data: bytes) -> None:
    fifo = tmp_path / "input.csv"
    os.mkfifo(fifo)
    args = ["simulate", option, str(fifo), "--t-end", "2", "--step", "0.1", "--no-figures"]
    with FifoWriter(fifo, data) as writer:
        res = run([*args, "--out", str(tmp_path / "out")])
    assert_bad_input(res, str(fifo), "not a pipe")
    assert writer.opened == 0  # never opened for reading
    assert not (tmp_path / "out").exists()


def test_dev_stdin_as_wind_file_is_refused_without_waiting(tmp_path: Path) -> None:
    """``--wind-file /dev/stdin`` with a pipe on stdin: refused (exit 2, one line), not read
    and not waited on. The timeout only keeps a regression from hanging the suite."""
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "from windcli.cli import main; main()",
            "simulate",
            "--wind-file",
            "/dev/stdin",
            "--t-end",
            "2",
            "--no-figures",
            "--out",
            str(tmp_path / "out"),
        ],
        input=WIND,
        capture_output=True,
        timeout=120,
        check=False,
    )
    err = proc.stderr.decode(errors="replace")
    assert proc.returncode == 2, err
    assert "not a pipe" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_regular_wind_file_still_reads(tmp_path: Path) -> None:
    wind = tmp_path / "wind.csv"
    wind.write_bytes(b"\xef\xbb\xbf" + WIND)  # with a byte-order mark (read_input_text drops it)
    res = run(
        [
            "simulate",
            "--wind-file",
            str(wind),
            "--t-end",
            "6",
            "--step",
            "0.1",
            "--no-figures",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out" / "simulate.csv").exists()

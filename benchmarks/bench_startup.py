"""Benchmark: `windcli dispatch` as a whole process, start to exit (issue 9, item 7).

Run from the repository root::

    python benchmarks/bench_startup.py [--repeat 10] [--windcli .venv/bin/windcli]

Each repetition starts a fresh process for, in turn:

* ``python -c pass``: the interpreter alone (the floor every command pays);
* ``windcli --help``: the click group, no numerical import;
* ``windcli dispatch``: the paper park, case a, our IPM (imports, park and turbine model load,
  problem build, solve, verification, the tables).

* ``windcli dispatch`` with ``OPENBLAS_NUM_THREADS`` set to the number of cores: what the run
  costs without the CLI's one-BLAS-thread default (windcli/cli/__init__.py), i.e. when a user
  asks for more threads.

and reports the median wall time of each [s], the median CPU time (user + system) of the child
(less sensitive to other processes on a shared machine than the wall time) and the ratio of
``dispatch`` to the interpreter floor measured in the same run (the machine is shared; the
ratio is what compares across runs).

Byte code: windcli's modules are compiled into their ``__pycache__`` before the runs (as pip
does at install time and as the first run of an editable install does), so that the figure is
that of an installed windcli. Where PYTHONDONTWRITEBYTECODE is set (this session's machine sets
it) and nothing compiled them, every run would compile windcli's ~45 modules from source again,
~0.08 s of CPU (docs/notes/startup.md, "Round 2"); ``--no-compile`` measures that case.
A figure, not an assertion: nothing here fails on a slow run.

``--instructions`` also counts the instructions of one run of each command under valgrind
(callgrind), a figure that the other processes on a shared machine do not change (two runs of
one tree agree to 0.05 %, docs/notes/startup.md "Round 3"); each run takes ~30 s under valgrind.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _time(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """(wall, CPU = user + system of the child) [s]."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False, env=env
    )
    elapsed = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {done.returncode}: {done.stderr.decode()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return elapsed, cpu


def _instructions(cmd: list[str], env: dict[str, str] | None = None) -> int:
    """Instructions of one run of ``cmd`` under valgrind's callgrind (its "Collected" line)."""
    done = subprocess.run(
        ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", *cmd],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        check=False,
        env=env,
    )
    found = re.search(r"Collected\s*:\s*(\d+)", done.stderr)
    if done.returncode != 0 or found is None:
        raise SystemExit(f"valgrind {' '.join(cmd)} exited {done.returncode}: {done.stderr}")
    return int(found.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=10)
    default = Path(sys.executable).with_name("windcli")
    parser.add_argument("--windcli", type=Path, default=default)
    parser.add_argument(
        "--no-compile", action="store_true", help="do not compile windcli's byte code first"
    )
    parser.add_argument(
        "--instructions",
        action="store_true",
        help="also count the instructions of one run of each command under valgrind",
    )
    args = parser.parse_args()
    if not args.no_compile:
        import windcli

        package = Path(windcli.__file__).parent
        compile_env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        subprocess.run(
            [sys.executable, "-m", "compileall", "-q", str(package)], check=True, env=compile_env
        )
    cores = str(os.cpu_count() or 1)
    threads_env = {**os.environ, "OPENBLAS_NUM_THREADS": cores}
    commands: dict[str, tuple[list[str], dict[str, str] | None]] = {
        "python -c pass": ([sys.executable, "-c", "pass"], None),
        "windcli --help": ([str(args.windcli), "--help"], None),
        "windcli dispatch": ([str(args.windcli), "dispatch"], None),
        f"dispatch, {cores} BLAS thr.": ([str(args.windcli), "dispatch"], threads_env),
    }
    _time(commands["windcli dispatch"][0])  # warm the file cache (shared libraries)
    runs: dict[str, list[float]] = {k: [] for k in commands}
    cpu: dict[str, list[float]] = {k: [] for k in commands}
    for _ in range(args.repeat):
        for name, (cmd, env) in commands.items():  # interleaved: load changes hit all alike
            wall, used = _time(cmd, env)
            runs[name].append(wall)
            cpu[name].append(used)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {load:.1f}")
    print(f"byte code: {'not compiled first' if args.no_compile else 'compiled first'}")
    floor = statistics.median(runs["python -c pass"])
    for name, times in runs.items():
        med = statistics.median(times)
        print(
            f"{name:22s} median {med:6.3f} s  (min {min(times):.3f}, max {max(times):.3f}, "
            f"n={len(times)}; {med / floor:4.1f}x the interpreter; "
            f"CPU median {statistics.median(cpu[name]):.3f} s)"
        )
    if args.instructions:
        if shutil.which("valgrind") is None:
            raise SystemExit("--instructions needs valgrind on PATH")
        for name, (cmd, env) in commands.items():
            print(f"{name:22s} {_instructions(cmd, env) / 1e6:8.1f} M instructions (valgrind)")


if __name__ == "__main__":
    main()

"""Figure workers: processes that import matplotlib while a command computes, then draw its figures.

A worker (``python -m windcli.core.figure_worker MODULE ...``) is started before the command's
own work, so that its imports (numpy, matplotlib and its fonts: 0.3-0.8 s here, and the
``MODULE``\\ s named, e.g. the module that draws) run while the command imports and solves. It
then reads one job from its stdin (a pickle: a list of calls ``("package.module:function",
args, kwargs)``, each returning the paths it wrote), makes them, writes the paths as JSON on
its stdout and exits 0; on an error it exits 1 with the traceback on its stderr. A worker whose
stdin closes without a job (the run failed, was interrupted, or drew nothing) exits 0 at once.

The callers (``windcli simulate``: :mod:`windcli.dynamics.figure_worker`; ``windcli
capability``: windcli/cli/capability.py) draw in their own process where no worker could be
started or a worker failed, and have their workers write only where the command's output is
written whole (a staging folder, or a figure saved through
:func:`windcli.core.plotting.save_figure`, which writes a file whole), so that the outputs stay
written whole or not at all.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import pickle
import subprocess
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

#: one call of a job: ``("package.module:function", args, kwargs)``; the function returns the
#: paths it wrote (a list of str or Path)
Call = tuple[str, tuple[Any, ...], dict[str, Any]]

#: the workers a command may start at most (``WINDCLI_FIGURE_WORKERS`` is capped here)
MAX_WORKERS = 2


def default_workers() -> int:
    """Workers worth starting here: none on a single CPU (they would only compete with the
    command), else up to :data:`MAX_WORKERS` beside the command itself. The environment
    variable ``WINDCLI_FIGURE_WORKERS`` overrides it (0: draw in the command's own process)."""
    given = os.environ.get("WINDCLI_FIGURE_WORKERS", "").strip()
    if given.isdigit():
        return min(int(given), MAX_WORKERS)
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return 0 if cpus < 2 else min(MAX_WORKERS, cpus - 1)


class FigureWorkers:
    """``n`` figure workers, started at once, each importing matplotlib and ``imports``;
    :meth:`submit` hands each its calls, :meth:`wait` collects what they wrote. Used as a
    context manager: workers still running when the block ends (an error, an interruption) are
    killed. ``procs`` is empty where no process could be started: the caller draws itself.

    >>> with FigureWorkers(1, ["windcli.capability.chart_figure"]) as workers:  # doctest: +SKIP
    ...     chart = solve(...)                      # the worker imports meanwhile
    ...     workers.submit([[("windcli.capability.chart_figure:plot_chart", (chart, p), {})]])
    ...     write_csv(...)                          # the worker draws meanwhile
    ...     paths = workers.wait()
    """

    def __init__(self, n: int, imports: Sequence[str] = ()) -> None:
        self.procs: list[subprocess.Popen[bytes]] = []
        for _ in range(n):
            try:
                self.procs.append(
                    subprocess.Popen(
                        [sys.executable, "-m", "windcli.core.figure_worker", *imports],
                        stdin=subprocess.PIPE,
                        stdout=subprocess.PIPE,
                        stderr=subprocess.PIPE,
                        start_new_session=True,  # a Ctrl-C reaches the command, which ends them
                    )
                )
            except OSError:  # no process to be had (limits, no interpreter): draw in-process
                break
        self._feeders: list[threading.Thread] = []
        self._jobs: list[list[Call]] = []

    def submit(self, jobs: Sequence[Sequence[Call]]) -> None:
        """Send worker i the calls ``jobs[i]`` (workers beyond ``jobs``, or with an empty job,
        get none and exit). Fed from threads: a worker reads its job only once its imports are
        done, and a pipe holds 64 kB."""
        padded = [list(j) for j in jobs] + [[] for _ in range(len(self.procs) - len(jobs))]
        for proc, job in zip(self.procs, padded, strict=False):
            data = pickle.dumps(job) if job else b""
            self._jobs.append(job)
            feeder = threading.Thread(target=_feed, args=(proc, data), daemon=True)
            feeder.start()
            self._feeders.append(feeder)

    def wait(self) -> list[Path]:
        """The paths the workers wrote; a worker that failed raises RuntimeError (its error)."""
        paths: list[Path] = []
        failed: list[str] = []
        for feeder in self._feeders:  # every job is in its worker (which reads it at once)
            feeder.join()
        for proc, job in zip(self.procs, self._jobs, strict=False):
            proc.stdin = None  # closed by its feeder: communicate() must not flush it
            out, err = proc.communicate()
            if proc.returncode != 0:
                tail = err.decode(errors="replace").strip().splitlines()[-1:] or ["no message"]
                names = ", ".join(call[0].rsplit(":", 1)[-1] for call in job) or "no job"
                failed.append(f"{names}: {tail[0]}")
            elif job:
                paths += [Path(p) for p in json.loads(out.decode() or "[]")]
        if failed:
            raise RuntimeError("a figure worker failed: " + "; ".join(failed))
        return paths

    def close(self) -> None:
        """End the workers still running (no job sent, or the command interrupted)."""
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            for stream in (proc.stdin, proc.stdout, proc.stderr):
                if stream is not None:
                    with contextlib.suppress(OSError):
                        stream.close()

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _feed(proc: subprocess.Popen[bytes], data: bytes) -> None:
    """Write ``data`` (empty: no job) to the worker and close its stdin."""
    assert proc.stdin is not None
    try:
        if data:
            proc.stdin.write(data)
    except OSError:  # the worker died (a broken pipe): wait() reports it
        pass
    finally:
        with contextlib.suppress(OSError):  # closes the pipe even when the flush fails
            proc.stdin.close()


def _function(name: str) -> Any:
    """The function ``package.module:function``."""
    module, _, attr = name.partition(":")
    return getattr(importlib.import_module(module), attr)


def _serve(imports: Sequence[str]) -> int:
    """The worker: import, read the job, make its calls, report the paths written."""
    from windcli.core.plotting import pyplot

    pyplot()  # matplotlib, its back-end and fonts, before the job arrives
    for module in imports:
        importlib.import_module(module)
    data = sys.stdin.buffer.read()
    if not data:
        return 0
    job: list[Call] = pickle.loads(data)
    paths: list[str] = []
    for name, args, kwargs in job:
        paths += [str(p) for p in _function(name)(*args, **kwargs) or ()]
    sys.stdout.write(json.dumps(paths))
    return 0


if __name__ == "__main__":
    sys.exit(_serve(sys.argv[1:]))

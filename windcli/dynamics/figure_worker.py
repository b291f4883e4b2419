"""Figure workers: processes that draw ``windcli simulate``'s figures while the command runs.

A worker (``python -m windcli.dynamics.figure_worker``) is started before the simulation, so that
its imports (numpy, matplotlib and its fonts: about a third of a second) run while the simulation
does. It then reads one job from its stdin (a pickle: the result, the folder, the prefix, the
style and the figures to draw), draws them with :func:`windcli.dynamics.figures.write_figures`,
writes the paths as JSON on its stdout and exits 0; on an error it exits 1 with the traceback on
its stderr. A worker whose stdin closes without a job (the run failed, or was interrupted) exits 0
at once. Workers write only into the staging folder of the command's output set
(:class:`windcli.core.io.OutputDir`): the set is swapped in by the command once every worker is
done,
so the outputs stay written whole or not at all.

The figures are shared out by their measured cost (:data:`COST`): the overview sheet costs about
as much as the eight single figures together, so two workers take one each.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import subprocess
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from windcli.dynamics.figures import FigureData, FigureStyle
    from windcli.dynamics.result import SimulationResult

#: the workers at most: one for the overview sheet, one for the single figures
MAX_WORKERS = 2

#: the relative cost of each figure (CPU time measured on the paper park, 30 s at 10 ms: the
#: overview 0.64 s, the eight single figures 0.72 s together, drawn on one figure object whose
#: set-up they share; docs/dynamics.md "Speed"): the overview weighs as much as all of them
COST = {"overview": 8.0}


def default_workers() -> int:
    """Workers worth starting here: none on a single CPU (they would only compete with the
    simulation), else up to :data:`MAX_WORKERS` beside the command itself. The environment
    variable ``WINDCLI_FIGURE_WORKERS`` overrides it (0: draw in the command's own process)."""
    given = os.environ.get("WINDCLI_FIGURE_WORKERS", "").strip()
    if given.isdigit():
        return min(int(given), MAX_WORKERS)
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return 0 if cpus < 2 else min(MAX_WORKERS, cpus - 1)


def share(stems: Sequence[str], n: int) -> list[list[str]]:
    """``stems`` in ``n`` groups of about equal cost (the longest first onto the least loaded)."""
    groups: list[list[str]] = [[] for _ in range(n)]
    load = [0.0] * n
    for stem in sorted(stems, key=lambda s: -COST.get(s, 1.0)):
        k = load.index(min(load))
        groups[k].append(stem)
        load[k] += COST.get(stem, 1.0)
    return [g for g in groups if g]


class FigureWorkers:
    """``n`` figure workers, started at once; :meth:`draw` hands them a result, :meth:`wait`
    collects what they wrote. Used as a context manager: workers still running when the block
    ends (an error, an interruption) are killed.

    >>> with FigureWorkers(2) as workers:                               # doctest: +SKIP
    ...     result = simulate(...)                  # the workers import meanwhile
    ...     workers.draw(result, stage, "simulate", style, STEMS)
    ...     write_csv(...)                          # the workers draw meanwhile
    ...     paths = workers.wait()
    """

    def __init__(self, n: int) -> None:
        self.procs: list[subprocess.Popen[bytes]] = []
        for _ in range(n):
            try:
                self.procs.append(
                    subprocess.Popen(
                        [sys.executable, "-m", "windcli.dynamics.figure_worker"],
                        stdin=subprocess.PIPE,
                        stdout=subprocess.PIPE,
                        stderr=subprocess.PIPE,
                        start_new_session=True,  # a Ctrl-C reaches the command, which ends them
                    )
                )
            except OSError:  # no process to be had (limits, no interpreter): draw in-process
                break
        self._feeders: list[threading.Thread] = []
        self._jobs: list[list[str]] = []

    def draw(
        self,
        result: SimulationResult | FigureData,
        out_dir: Path,
        prefix: str,
        style: FigureStyle,
        stems: Sequence[str],
    ) -> None:
        """Send the job; each worker gets its share of ``stems`` (fed from threads: a worker
        reads its job only once its imports are done, the pipe holds 64 kB)."""
        from windcli.dynamics.figures import FigureData

        fd = FigureData.of(result)  # the figures' part only: no simulation import in the worker
        groups = share(stems, len(self.procs))
        for proc, group in zip(self.procs, groups + [[]] * len(self.procs), strict=False):
            data = pickle.dumps((fd, out_dir, prefix, style, group)) if group else b""
            self._jobs.append(group)
            feeder = threading.Thread(target=_feed, args=(proc, data), daemon=True)
            feeder.start()
            self._feeders.append(feeder)

    def wait(self) -> list[Path]:
        """The paths the workers wrote; a worker that failed raises RuntimeError (its error)."""
        paths: list[Path] = []
        failed: list[str] = []
        for feeder in self._feeders:  # every job is in its worker (which reads it at once)
            feeder.join()
        for proc, group in zip(self.procs, self._jobs, strict=False):
            proc.stdin = None  # closed by its feeder: communicate() must not flush it
            out, err = proc.communicate()
            if proc.returncode != 0:
                tail = err.decode(errors="replace").strip().splitlines()[-1:] or ["no message"]
                failed.append(f"figures {', '.join(group)}: {tail[0]}")
            elif group:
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


def _serve() -> int:
    """The worker: import, read the job, draw, report."""
    from windcli.core.plotting import pyplot
    from windcli.dynamics import figures

    pyplot()  # matplotlib, its back-end and fonts, before the job arrives
    data = sys.stdin.buffer.read()
    if not data:
        return 0
    job: tuple[Any, Path, str, Any, list[str]] = pickle.loads(data)
    result, out_dir, prefix, style, stems = job
    paths = figures.write_figures(result, out_dir, prefix=prefix, style=style, stems=stems)
    sys.stdout.write(json.dumps([str(p) for p in paths]))
    return 0


if __name__ == "__main__":
    sys.exit(_serve())

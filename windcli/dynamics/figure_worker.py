"""Figure workers for ``windcli simulate``: its figures drawn by worker processes while the command
writes its series (the workers themselves: :mod:`windcli.core.figure_worker`).

Each worker is started before the simulation with :mod:`windcli.dynamics.figures` among its
imports, so that they run while the simulation does; it then draws its share of the figures with
:func:`windcli.dynamics.figures.write_figures` into the staging folder of the command's output
set (:class:`windcli.core.io.OutputDir`): the set is swapped in by the command once every worker
is done, so the outputs stay written whole or not at all.

The figures are shared out by their measured cost (:data:`COST`): the overview sheet costs about
as much as the eight single figures together, so two workers take one each.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from windcli.core import figure_worker as workers
from windcli.core.figure_worker import MAX_WORKERS, default_workers

if TYPE_CHECKING:
    from windcli.dynamics.figures import FigureData, FigureStyle
    from windcli.dynamics.result import SimulationResult

__all__ = ["COST", "MAX_WORKERS", "FigureWorkers", "default_workers", "share"]

#: the relative cost of each figure (CPU time measured on the paper park, 30 s at 10 ms: the
#: overview 0.64 s, the eight single figures 0.72 s together, drawn on one figure object whose
#: set-up they share; docs/dynamics.md "Speed"): the overview weighs as much as all of them
COST = {"overview": 8.0}


def share(stems: Sequence[str], n: int) -> list[list[str]]:
    """``stems`` in ``n`` groups of about equal cost (the longest first onto the least loaded)."""
    groups: list[list[str]] = [[] for _ in range(n)]
    load = [0.0] * n
    for stem in sorted(stems, key=lambda s: -COST.get(s, 1.0)):
        k = load.index(min(load))
        groups[k].append(stem)
        load[k] += COST.get(stem, 1.0)
    return [g for g in groups if g]


class FigureWorkers(workers.FigureWorkers):
    """``n`` workers for simulate's figures (:class:`windcli.core.figure_worker.FigureWorkers`
    importing :mod:`windcli.dynamics.figures` ahead); :meth:`draw` shares the figures out.

    >>> with FigureWorkers(2) as workers:                               # doctest: +SKIP
    ...     result = simulate(...)                  # the workers import meanwhile
    ...     workers.draw(result, stage, "simulate", style, STEMS)
    ...     write_csv(...)                          # the workers draw meanwhile
    ...     paths = workers.wait()
    """

    def __init__(self, n: int) -> None:
        super().__init__(n, imports=("windcli.dynamics.figures",))

    def draw(
        self,
        result: SimulationResult | FigureData,
        out_dir: Path,
        prefix: str,
        style: FigureStyle,
        stems: Sequence[str],
    ) -> None:
        """Send each worker its share of ``stems``."""
        from windcli.dynamics.figures import FigureData

        fd = FigureData.of(result)  # the figures' part only: no simulation import in the worker
        call = "windcli.dynamics.figures:write_figures"
        self.submit(
            [
                [(call, (fd, out_dir), {"prefix": prefix, "style": style, "stems": group})]
                for group in share(stems, len(self.procs))
            ]
        )

"""The chart's batched calls on two cores: the blocks dealt between this process and a forked one.

A block of a batched call is the serial solve of its end from its start; its result does not
depend on the call's other blocks beyond round-off (docs/ipm.md, "Rounding"; measured on the
ROWP's chart: every end within 1.0e-10 MVAr with each call split in two, docs/capability.md
"Two processes"). So a call's blocks can be solved in two processes and put back in their
order: the same chart, each call in about half its wall time where the second core is free
(measured: the ROWP's chart in process 10.12 -> 7.61 s; its CPU time the same or more).

The second process is forked (it inherits the problem as it stands in memory: nothing is
pickled on the way in; its results come back pickled through a pipe). Only where forking is
safe and can help: the platform forks, the process may use two or more CPUs and a second one
is likely idle (a short sample of /proc/stat), it is not a daemonic worker (which may not have
children), and every other thread is a daemon (rich's refresh thread is one: a spinner on a
terminal); else the call stays in this process. A child that fails or dies has its part
solved here, so the outcome is the same either way.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: the processes a batched call may use: None decides (:func:`workers_available`), 1 keeps
#: every call in this process (tests set it)
WORKERS: int | None = None

#: a call of less work than this (blocks x variables a block) stays in one process: the
#: batched method's cost per iteration is then mostly its fixed part, which a split pays twice,
#: besides the fork. Measured: the paper park's chart at 1.0 pu, 50 points (its ends' call 192
#: blocks x 39 variables, 7,488) took 0.63 s of CPU and 1.52 s of wall time split against
#: 0.44 s and 1.01 s whole (medians of six alternated, load 3.5-4); the ROWP's calls are
#: 119,016 (the ends' first), 81,168 and 23,562 (the ends solved again with rows), its range
#: call 6,264 (12 blocks, whose time is one failing block's 130 iterations: no split shortens it)
MIN_WORK = 20_000

#: the seed of the shuffle that deals the blocks (fixed: a chart is dealt the same each run)
DEAL_SEED = 2212


def workers_available() -> int:
    """2 where a batched call may fork a second process (above), else 1; :data:`WORKERS`
    where it is set."""
    if WORKERS is not None:
        return max(1, int(WORKERS))
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if multiprocessing.current_process().daemon:
        return 1
    main = threading.main_thread()
    if threading.current_thread() is not main:
        return 1
    if any(t is not main and not t.daemon for t in threading.enumerate()):
        return 1
    try:
        n_cpu = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        n_cpu = os.cpu_count() or 1
    return 2 if n_cpu >= 2 and _idle_core(n_cpu) else 1


def _idle_core(n_cpu: int) -> bool:
    """Whether a second core is likely idle: 1.5 cores or more idle in a 50 ms sample of
    /proc/stat taken while this process sleeps (its own core counts: so at most half a core
    is taken by others), else, where there is no /proc/stat, the 1-minute load average (this
    process counts about 1) below ``n_cpu - 0.5``. Not the load average first: a command run
    again and again raises it by its own split (two processes), and would then stop
    splitting. Where the cores are taken a split costs: on the 2-core machine at load 3-5
    the ROWP's command split took 16.1-29.2 s wall and 12.0-12.7 s CPU against 15.2-21.9 s
    and 9.1-10.2 s whole (three alternated pairs); with the cores free the chart in process
    took 7.61 s against 10.12 s."""
    idle = _idle_cores()
    if idle is not None:
        return idle >= 1.5
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # not known: assume it is
        return True
    return load < n_cpu - 0.5


def _cpu_times() -> tuple[float, float] | None:
    """(idle, total) CPU time of the machine so far [ticks, summed over its CPUs], from
    /proc/stat (None where there is none); idle includes iowait."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            fields = f.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu" or len(fields) < 6:
        return None
    ticks = [float(v) for v in fields[1:9]]
    return ticks[3] + ticks[4], sum(ticks)


def _idle_cores(interval_s: float = 0.05) -> float | None:
    """How many cores were idle over ``interval_s`` (this process sleeping meanwhile)."""
    first = _cpu_times()
    if first is None:
        return None
    time.sleep(interval_s)
    second = _cpu_times()
    if second is None or second[1] <= first[1]:
        return None
    try:
        n_all = os.cpu_count() or 1
    except NotImplementedError:
        n_all = 1
    return n_all * (second[0] - first[0]) / (second[1] - first[1])


def split_solve(
    solve: Callable[[list[T]], list[R]],
    items: Sequence[T],
    workers: int | None = None,
    size: int = 1,
) -> list[R]:
    """``solve(items)``, one result per item in their order, with the items dealt to
    ``workers`` processes (default :func:`workers_available`): the first part solved here, the
    others in forked children at the same time. Dealt in a fixed shuffled order, not in turn:
    the chart's blocks come as (end, start) pairs, so dealing in turn would give one process
    every heuristic start and the other every cold one, whose iterations differ (on the ROWP
    20.96 against 18.19 a block in the first call, 35.2 against 32.2 in the second); a part
    is a batched call, as long as its slowest block. ``size``: an item's work (a block's
    variables); less than :data:`MIN_WORK` in all stays here."""
    if len(items) * size < MIN_WORK:
        return solve(list(items))
    n_proc = workers_available() if workers is None else max(1, workers)
    if n_proc <= 1:
        return solve(list(items))
    import multiprocessing

    import numpy as np

    order = np.random.default_rng(DEAL_SEED).permutation(len(items))
    parts = [sorted(int(i) for i in order[w::n_proc]) for w in range(n_proc)]
    ctx = multiprocessing.get_context("fork")
    children: list[tuple[list[int], Any, Any]] = []
    out: list[Any] = [None] * len(items)
    try:
        for idx in parts[1:]:
            recv, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(solve, [items[i] for i in idx], send))
            proc.daemon = True
            proc.start()
            send.close()
            children.append((idx, proc, recv))
        for i, r in zip(parts[0], solve([items[i] for i in parts[0]]), strict=True):
            out[i] = r
        while children:
            idx, proc, recv = children.pop(0)
            got = _receive(recv)
            proc.join()
            if got is None:  # the child failed: its part here
                got = solve([items[i] for i in idx])
            for i, r in zip(idx, got, strict=True):
                out[i] = r
    finally:
        for _, proc, recv in children:  # interrupted: no child outlives the call
            proc.terminate()
            proc.join()
            recv.close()
    return out


def _receive(recv: Any) -> list[Any] | None:
    """The child's results, or None where it failed or died."""
    try:
        ok, got = recv.recv()
    except (EOFError, OSError):
        ok, got = False, None
    finally:
        recv.close()
    return list(got) if ok else None


def _child(solve: Callable[[list[Any]], list[Any]], items: list[Any], send: Any) -> None:
    """A forked child's work: its part solved and sent back, (False, None) where it raised
    or its results do not pickle (the parent then solves the part itself)."""
    try:
        payload: tuple[bool, Any] = (True, solve(items))
    except BaseException:
        payload = (False, None)
    try:
        send.send(payload)
    except Exception:
        send.send((False, None))
    finally:
        send.close()

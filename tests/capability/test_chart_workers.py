"""A batched chart call's blocks dealt between this process and a forked one
(windcli/capability/chart_workers.py): the same results in the same order, whoever solves them."""

from __future__ import annotations

import os

import pytest

import windcli.capability.chart_workers as cw
from windcli.capability.chart import capability_chart
from windcli.network.park import load_park
from windcli.resource.availability import resolve_availability

needs_fork = pytest.mark.skipif(
    not hasattr(os, "fork"), reason="the second process is forked (POSIX only)"
)


def _tagged(items: list[int]) -> list[tuple[int, int]]:
    return [(i * i, os.getpid()) for i in items]


@needs_fork
def test_split_keeps_the_order_and_uses_a_second_process() -> None:
    items = list(range(40))
    got = cw.split_solve(_tagged, items, workers=2, size=cw.MIN_WORK)
    assert [g[0] for g in got] == [i * i for i in items]
    pids = {g[1] for g in got}
    assert os.getpid() in pids
    assert len(pids) == 2  # the other half was solved in the child


def test_little_work_or_one_worker_stays_here() -> None:
    little = cw.split_solve(_tagged, list(range(40)), 2, size=cw.MIN_WORK // 40 - 1)
    assert {p for _, p in little} == {os.getpid()}
    one = cw.split_solve(_tagged, list(range(40)), 1, size=cw.MIN_WORK)
    assert {p for _, p in one} == {os.getpid()}


@needs_fork
def test_a_failing_child_has_its_part_solved_here() -> None:
    parent = os.getpid()

    def only_here(items: list[int]) -> list[tuple[int, int]]:
        if os.getpid() != parent:
            raise RuntimeError("the child fails")
        return _tagged(items)

    got = cw.split_solve(only_here, list(range(40)), workers=2, size=cw.MIN_WORK)
    assert got == [(i * i, parent) for i in range(40)]


def test_workers_setting_overrides(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cw, "WORKERS", 1)
    assert cw.workers_available() == 1
    monkeypatch.setattr(cw, "WORKERS", 3)
    assert cw.workers_available() == 3


@needs_fork
def test_the_chart_is_the_same_in_one_or_two_processes(monkeypatch: pytest.MonkeyPatch) -> None:
    """The paper park's chart at three voltages (its first ends' call, 108 blocks, split in two
    with the work threshold lifted: a chart this small stays in one process by default): every
    point as in one process. Bit for bit where measured; 1e-9 MVAr allows the round-off by which
    a block may depend on its batch (docs/ipm.md, "Rounding")."""
    park = load_park()
    avail = resolve_availability(park)
    monkeypatch.setattr(cw, "MIN_WORK", 0)
    charts = []
    for w in (1, 2):
        monkeypatch.setattr(cw, "WORKERS", w)
        charts.append(capability_chart(park, avail, (0.95, 1.0, 1.05), n_points=11))
    one, two = charts
    assert [p.delivered for p in one.points] == [p.delivered for p in two.points]
    for a, b in zip(one.points, two.points, strict=True):
        if a.delivered:
            assert b.q_min_mvar == pytest.approx(a.q_min_mvar, abs=1e-9)
            assert b.q_max_mvar == pytest.approx(a.q_max_mvar, abs=1e-9)


def test_no_split_where_the_cores_are_taken(monkeypatch: pytest.MonkeyPatch) -> None:
    """The idle cores decide (this process's own, sleeping in the sample, counts): 1.8 idle
    leaves a second core, 1.2 does not; without /proc/stat the load average (this process
    counts about 1): on 2 CPUs 1.2 leaves a core, 3.0 does not."""
    monkeypatch.setattr(cw, "_idle_cores", lambda: 1.8)
    assert cw._idle_core(2)
    monkeypatch.setattr(cw, "_idle_cores", lambda: 1.2)
    assert not cw._idle_core(2)
    monkeypatch.setattr(cw, "_idle_cores", lambda: None)
    monkeypatch.setattr(os, "getloadavg", lambda: (1.2, 1.0, 1.0))
    assert cw._idle_core(2)
    monkeypatch.setattr(os, "getloadavg", lambda: (3.0, 1.0, 1.0))
    assert not cw._idle_core(2)
    assert not cw._idle_core(1)


def test_the_idle_sample_is_a_share_of_the_cores() -> None:
    idle = cw._idle_cores(0.02)
    if idle is None:
        pytest.skip("no /proc/stat here")
    assert 0.0 <= idle <= (os.cpu_count() or 1) + 1e-9

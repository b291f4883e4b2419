"""Who runs the chunks: this process, N worker processes, or a Dask distributed cluster.

A job is a chunk with the key of its :class:`~windcli.sweep.engine.SweepSpec`: one key for a
park's sweep, one per park for a fleet's (:func:`windcli.sweep.run.run_fleet`), whose chunks
share the workers. The same function (:func:`~windcli.sweep.engine.run_chunk`) on the same
chunks, so the rows are the same row for row whoever runs them; only the order in which chunks
finish differs (each is written under its own index). Dask is imported only when a scheduler
is asked for (``pip install 'windcli[dask]'``).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from windcli.core.errors import InputError
from windcli.sweep.engine import Chunk, ChunkRows, SweepSpec, run_chunk

#: the specs of this worker process, by key (a fleet's parks; one key for one park's sweep)
_WORKER_SPECS: Mapping[str, SweepSpec] = {}

DASK_HINT = "pip install 'windcli[dask]' (or pip install 'dask[distributed]')"

#: one unit of work: the key of its spec and the chunk
Job = tuple[str, Chunk]
#: called with each finished job's key and rows
OnDone = Callable[[str, ChunkRows], None]


def run_serial(
    specs: Mapping[str, SweepSpec],
    jobs: Sequence[Job],
    on_done: OnDone,
    on_step: Callable[[int], None] | None = None,
) -> None:
    for key, chunk in jobs:
        on_done(key, run_chunk(specs[key], chunk, on_step))


def _init_worker(specs: Mapping[str, SweepSpec]) -> None:
    global _WORKER_SPECS
    _WORKER_SPECS = specs


def _run_in_worker(job: Job) -> tuple[str, ChunkRows]:
    key, chunk = job
    return key, run_chunk(_WORKER_SPECS[key], chunk)


def run_processes(
    specs: Mapping[str, SweepSpec],
    jobs: Sequence[Job],
    on_done: OnDone,
    workers: int,
) -> None:
    """The jobs in ``workers`` processes (spawned: a clean interpreter each, the specs sent
    once to each). At most ``2 * workers`` chunks are queued at a time, so that an interruption
    loses little and results are written as they come."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(dict(specs),)
    ) as pool:
        _drain(lambda job: pool.submit(_run_in_worker, job), jobs, on_done, 2 * workers)


def _drain(
    submit: Callable[[Job], Future[tuple[str, ChunkRows]]],
    jobs: Sequence[Job],
    on_done: OnDone,
    window: int,
) -> None:
    todo = list(jobs)[::-1]
    running: set[Future[tuple[str, ChunkRows]]] = set()
    try:
        while todo or running:
            while todo and len(running) < window:
                running.add(submit(todo.pop()))
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for fut in sorted(finished, key=lambda f: (f.result()[0], f.result()[1].index)):
                on_done(*fut.result())
    except BaseException:
        for fut in running:
            fut.cancel()
        raise


def _run_keyed(spec: SweepSpec, key: str, chunk: Chunk) -> tuple[str, ChunkRows]:
    """A Dask task: the job's key with its rows (the spec scattered once per worker)."""
    return key, run_chunk(spec, chunk)


def run_dask(
    specs: Mapping[str, SweepSpec],
    jobs: Sequence[Job],
    on_done: OnDone,
    scheduler: str,
    workers: int,
) -> dict[str, Any]:
    """The jobs on a Dask cluster: ``scheduler`` is a scheduler address (tcp://host:8786) or
    ``local`` (a LocalCluster of ``workers`` single-threaded worker processes, started and
    stopped here). Each spec is scattered once to every worker; each chunk is one task."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError(
            "scheduler", "value", scheduler, f"Dask installed for a cluster run ({DASK_HINT})"
        ) from None
    cluster = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                scheduler_port=0,  # any free port: two runs (or test sessions) never collide
                dashboard_address=None,
            )
            client = Client(cluster)
        else:
            try:
                _probe_scheduler(scheduler)
                client = Client(scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError, MemoryError) as exc:
                raise InputError(
                    "scheduler",
                    "address",
                    scheduler,
                    f"the address of a running Dask scheduler, or 'local' ({exc})",
                ) from None
        with client:
            n_workers = len(client.scheduler_info().get("workers", {}))
            scattered = {k: client.scatter(v, broadcast=True) for k, v in specs.items()}
            window = max(2 * max(n_workers, 1), 2)
            todo = list(jobs)[::-1]
            futures = as_completed()

            def submit() -> None:
                key, chunk = todo.pop()
                futures.add(client.submit(_run_keyed, scattered[key], key, chunk, pure=False))

            for _ in range(min(window, len(todo))):
                submit()
            for fut in futures:
                on_done(*fut.result())
                if todo:
                    submit()
            return {"dask_workers": n_workers, "dashboard": str(client.dashboard_link or "")}
    finally:
        if cluster is not None:
            cluster.close()


#: how long the probe of a scheduler address waits to connect and for the first bytes [s]
PROBE_TIMEOUT_S = 5.0
#: the largest first word of a Dask message (the byte count of its frame lengths): a scheduler
#: sends a handshake of ~60 bytes on connecting; anything else answering sends other bytes
_MAX_FIRST_WORD = 1 << 20


def _probe_scheduler(address: str) -> None:
    """Fail within :data:`PROBE_TIMEOUT_S` unless a Dask scheduler answers at the ``tcp://``
    address: a Dask scheduler sends its handshake as soon as a client connects; an HTTP server
    sends nothing (distributed then waits for over 100 s), another service other bytes
    (distributed then reads their first word as a length: an allocation of exabytes). Other
    schemes (tls://, ...) are left to distributed."""
    import socket
    import struct

    text = address.removeprefix("tcp://")
    if "://" in text:
        return
    host, _, port_text = text.rpartition(":")
    if not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError("not HOST:PORT")
    with socket.create_connection((host.strip("[]"), int(port_text)), PROBE_TIMEOUT_S) as sock:
        sock.settimeout(PROBE_TIMEOUT_S)
        data = b""
        try:
            while len(data) < 8:
                got = sock.recv(8 - len(data))
                if not got:
                    break
                data += got
        except TimeoutError:
            raise TimeoutError(f"nothing answered within {PROBE_TIMEOUT_S:g} s") from None
    if len(data) < 8 or not 0 < struct.unpack("<Q", data)[0] <= _MAX_FIRST_WORD:
        raise ValueError("something other than a Dask scheduler answered")

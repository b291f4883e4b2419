"""The C allocator's thresholds for a process that solves many batched steps (glibc only).

A chunk of the batched interior point method works on (steps, n) arrays of a few hundred KiB
(40 turbines, 144 steps: 150-600 KiB each) that are made and freed hundreds of times per
iteration. glibc serves allocations above ``M_MMAP_THRESHOLD`` (128 KiB at first, raised
dynamically as such blocks are freed) with fresh ``mmap`` pages and gives memory at the top of
its heap back to the system beyond ``M_TRIM_THRESHOLD``; each fresh page is then a page fault,
costly on a virtual machine. With both thresholds raised, the process keeps reusing the same
heap pages.

Measured on this project's 2-core VM (benchmarks/bench_sweep.py's 40-turbine series, 1000
steps, one worker, four alternated pairs of processes with and without ``WINDCLI_MALLOC=default``):
82,000-105,000 minor page faults without, 44,000-45,000 with; 127-154 steps/s without (median
145), 130-166 with (median 164); the rows are the same bits.
The paper park's arrays are below the first threshold and do not change.

The process keeps up to ``TRIM_THRESHOLD_BYTES`` of freed heap, which a sweep's process
(the CLI's, a worker's, a Dask worker's) can afford. Nothing is changed when the user has set
glibc's own ``MALLOC_MMAP_THRESHOLD_`` or ``MALLOC_TRIM_THRESHOLD_``, when
``WINDCLI_MALLOC=default``, or off glibc.
"""

from __future__ import annotations

import os
import sys

#: blocks up to this size come from the heap (glibc's largest dynamic threshold on 64 bits)
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
#: freed memory kept at the top of the heap before it is returned to the system
TRIM_THRESHOLD_BYTES = 128 * 1024 * 1024

_M_TRIM_THRESHOLD = -1  # glibc's malloc.h
_M_MMAP_THRESHOLD = -3

_done: bool | None = None


def tune_allocator() -> bool:
    """Raise glibc's mmap and trim thresholds once per process; True if they were set by this
    call or an earlier one."""
    global _done
    if _done is not None:
        return _done
    _done = False
    if (
        not sys.platform.startswith("linux")
        or os.environ.get("WINDCLI_MALLOC", "") == "default"
        or "MALLOC_MMAP_THRESHOLD_" in os.environ
        or "MALLOC_TRIM_THRESHOLD_" in os.environ
    ):
        return False
    import ctypes
    import platform

    if platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    _done = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )
    return _done

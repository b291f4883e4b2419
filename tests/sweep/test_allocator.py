"""windcli/sweep/allocator.py: glibc's thresholds raised once per process, unless the user
says otherwise (each case in its own process: the setting is once per process)."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

CODE = "from windcli.sweep.allocator import tune_allocator as t; print(t(), t())"


def _run(**env: str) -> str:
    base = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "WINDCLI_MALLOC"))}
    out = subprocess.run(
        [sys.executable, "-c", CODE],
        env={**base, **env},
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.strip()


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
    reason="mallopt is glibc's",
)
def test_thresholds_are_set_once_on_glibc() -> None:
    assert _run() == "True True"


@pytest.mark.parametrize(
    "env",
    [
        {"WINDCLI_MALLOC": "default"},
        {"MALLOC_MMAP_THRESHOLD_": "131072"},
        {"MALLOC_TRIM_THRESHOLD_": "131072"},
    ],
)
def test_the_users_setting_is_left_alone(env: dict[str, str]) -> None:
    assert _run(**env) == "False False"


def test_a_sweep_chunk_tunes_its_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """run_chunk asks for the thresholds (serial, worker and Dask chunks all pass there)."""
    import windcli.sweep.engine as engine

    calls: list[int] = []
    monkeypatch.setattr(engine, "tune_allocator", lambda: calls.append(1) or True)
    monkeypatch.setattr(engine, "_run_chunk", lambda spec, chunk, on_step: "rows")
    assert engine.run_chunk(None, None) == "rows"  # type: ignore[arg-type]
    assert calls == [1]

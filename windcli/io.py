"""Output files are written whole or not at all: to a temporary file beside the target, then
renamed over it (os.replace is atomic on POSIX). Output paths are checked before any work."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from windcli.errors import InputError


def check_output_path(path: str | Path | None, option: str) -> None:
    """Fail early (before a solve) when ``path`` cannot be written."""
    if path is None:
        return
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(option, "path", str(path), "a file in an existing directory")
    if path.is_dir():
        raise InputError(option, "path", str(path), "a file path, not a directory")
    if not os.access(parent, os.W_OK):
        raise InputError(option, "path", str(path), "a file in a writable directory")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | Path, text: str) -> Path:
    path = Path(path)
    check_output_path(path, str(path))
    parent = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise InputError(
            str(path), "output file", str(path), f"a writable path ({exc.strerror})"
        ) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise InputError(
            str(path), "output file", str(path), f"a writable path ({exc.strerror})"
        ) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | Path, data: Any) -> Path:
    return write_text_atomic(path, json.dumps(data, indent=2, allow_nan=True) + "\n")

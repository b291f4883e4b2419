"""The sweep's output folder: chunk files while it runs, then the whole table and a summary.

::

    DIR/chunks/manifest.json       what the rows depend on (a digest) and how the series is cut
    DIR/chunks/chunk-000042.parquet  the rows of chunk 42, written whole (temporary name, rename)
    DIR/sweep.parquet, DIR/sweep.csv  every row, in time order (when every chunk is done)
    DIR/summary.json                 energies, counts, timing

An interrupted sweep keeps every chunk file it finished; ``resume`` reads the manifest, checks
that the inputs are the same (the digest), and computes only the chunks without a file. The chunk
files can be read while the sweep runs (``pandas.read_parquet("DIR/chunks")``) and deleted once
``sweep.parquet`` is written.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from windcli.core.errors import InputError
from windcli.core.io import write_json_atomic, write_text_atomic
from windcli.sweep.engine import ChunkRows

CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"
OUTPUTS = ("sweep.parquet", "sweep.csv", "summary.json")


def chunk_frame(
    rows: ChunkRows,
    time: np.ndarray,
    p_request_mw: np.ndarray,
    q_request_mvar: np.ndarray,
    turbine_names: Sequence[str],
    p_limit_mw: np.ndarray | None = None,
) -> Any:
    """The rows of a chunk as a pandas DataFrame, indexed by step; the columns in order: time,
    the request (set-point, Q, the P limit: nan where none), status, iterations, warm start, the
    PCC, losses, objective, whether the request is met and its shortfall, P's and Q's outcome
    (met, short, over), the loss excess, the most loaded rated branch (its loading in % of its
    rating and its name), ``p_mw:NAME`` then ``q_mvar:NAME`` of each turbine, message."""
    import pandas as pd

    sl = slice(rows.start, rows.start + rows.n_step)
    data: dict[str, Any] = {
        "time": time[sl],
        "p_request_mw": p_request_mw[sl],
        "q_request_mvar": q_request_mvar[sl],
        "p_limit_mw": np.full(rows.n_step, np.nan) if p_limit_mw is None else p_limit_mw[sl],
        "status": list(rows.status),
        "iterations": rows.iterations,
        "warm_start": rows.warm_start,
        "pcc_p_mw": rows.pcc_p_mw,
        "pcc_q_mvar": rows.pcc_q_mvar,
        "losses_kw": rows.losses_kw,
        "objective": rows.objective,
        "request_met": rows.request_met,
        "shortfall_p_mw": rows.shortfall_p_mw,
        "shortfall_q_mvar": rows.shortfall_q_mvar,
        "p_outcome": list(rows.p_outcome) or [""] * rows.n_step,
        "q_outcome": list(rows.q_outcome) or [""] * rows.n_step,
        "loss_excess_kw": (
            np.full(rows.n_step, np.nan) if rows.loss_excess_kw is None else rows.loss_excess_kw
        ),
        "max_loading_pct": (
            np.full(rows.n_step, np.nan) if rows.max_loading_pct is None else rows.max_loading_pct
        ),
        "max_loading_branch": list(rows.max_loading_branch) or [""] * rows.n_step,
    }
    for j, n in enumerate(turbine_names):
        data[f"p_mw:{n}"] = rows.p_mw[:, j]
    for j, n in enumerate(turbine_names):
        data[f"q_mvar:{n}"] = rows.q_mvar[:, j]
    data["message"] = list(rows.message)
    frame = pd.DataFrame(data)
    frame.index = pd.RangeIndex(rows.start, rows.start + rows.n_step)
    return frame


#: the Parquet key-value metadata of a chunk file: the sweep's token and the chunk's index, so
#: that --resume takes only this sweep's chunks (a file copied from another sweep is refused)
_TOKEN_KEY = b"windcli.token"
_INDEX_KEY = b"windcli.chunk"


def _write_parquet_atomic(
    path: Path, frame: Any, metadata: dict[bytes, bytes] | None = None
) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        if metadata:
            import pyarrow as pa
            import pyarrow.parquet as pq

            table = pa.Table.from_pandas(frame, preserve_index=False)
            table = table.replace_schema_metadata({**(table.schema.metadata or {}), **metadata})
            pq.write_table(table, tmp)
        else:
            frame.to_parquet(tmp, index=False)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise InputError(str(path), "output file", str(path), f"a writable path ({exc})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


class SweepStore:
    """The chunk files and outputs of one sweep in ``out_dir``."""

    def __init__(self, out_dir: str | Path, parameter: str = "out") -> None:
        self.out_dir = Path(out_dir)
        self.parameter = parameter
        self.chunk_dir = self.out_dir / CHUNK_DIR
        self.token = ""  #: the sweep's token (open), written into each chunk file

    def chunk_path(self, index: int) -> Path:
        return self.chunk_dir / f"chunk-{index:06d}.parquet"

    def open(self, manifest: dict[str, Any], resume: bool) -> set[int]:
        """Make the folder ready; the indices of the chunks already done (``resume``).

        Without ``resume`` a previous sweep's chunk files and outputs in the folder are removed
        (an output folder holds one sweep). With ``resume`` the manifest must match: same
        inputs, same chunking.
        """
        out = self.out_dir
        if out.exists() and not out.is_dir():
            raise InputError(self.parameter, "path", str(out), "a folder, not a file")
        try:
            self.chunk_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(
                self.parameter, "path", str(out), f"a folder that can be created ({exc.strerror})"
            ) from None
        if not os.access(self.chunk_dir, os.W_OK):
            raise InputError(self.parameter, "path", str(out), "a writable folder")
        mpath = self.chunk_dir / MANIFEST
        done: set[int] = set()
        if resume:
            try:
                old = json.loads(mpath.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                raise InputError(
                    "resume",
                    "folder",
                    str(out),
                    "a folder holding an interrupted sweep (no readable chunks/manifest.json)",
                ) from None
            if old.get("token") != manifest["token"]:
                raise InputError(
                    "resume",
                    "inputs",
                    str(out),
                    "the park, series, weights, solver options and chunk size of the sweep "
                    "in that folder (they differ; run without resume to start again)",
                )
            done = {i for i in range(manifest["n_chunks"]) if self.chunk_path(i).is_file()}
            for i in sorted(done):
                steps = manifest["chunk_steps"]
                self._check_chunk(i, manifest["token"], min(steps, manifest["n_step"] - i * steps))
        else:
            for p in self.chunk_dir.glob("chunk-*.parquet"):
                p.unlink()
            for name in OUTPUTS:
                (out / name).unlink(missing_ok=True)
        for p in self.chunk_dir.glob(".chunk-*.tmp"):  # an interrupted write
            p.unlink(missing_ok=True)
        write_json_atomic(mpath, manifest)
        self.token = str(manifest["token"])
        return done

    def _check_chunk(self, index: int, token: str, n_rows: int) -> None:
        """The chunk file ``index`` is this sweep's (its token and index in its metadata) and
        whole (``n_rows`` rows, readable): --resume never takes a damaged or foreign chunk."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = self.chunk_path(index)
        fix = "delete it and resume again to recompute it"
        try:
            meta = pq.read_metadata(path)
        except (OSError, pa.ArrowException) as exc:
            raise InputError(
                "resume",
                f"chunk file {path.name}",
                str(path),
                f"a whole Parquet chunk file ({exc}); {fix}",
            ) from None
        kv = meta.metadata or {}
        if kv.get(_TOKEN_KEY) != token.encode() or kv.get(_INDEX_KEY) != str(index).encode():
            raise InputError(
                "resume",
                f"chunk file {path.name}",
                str(path),
                f"a chunk written by this sweep (it was written by another sweep, or before "
                f"chunks carried their sweep's token); {fix}",
            )
        if meta.num_rows != n_rows:
            raise InputError(
                "resume",
                f"chunk file {path.name}",
                str(path),
                f"{n_rows} rows (it has {meta.num_rows}); {fix}",
            )

    def write_chunk(self, index: int, frame: Any) -> Path:
        meta = {_TOKEN_KEY: self.token.encode(), _INDEX_KEY: str(index).encode()}
        return _write_parquet_atomic(self.chunk_path(index), frame, meta)

    def read_chunks(self, n_chunks: int, written: dict[int, Any] | None = None) -> Any:
        """The rows of every chunk, in order: ``written[i]`` where this process wrote chunk i
        (the frame it wrote: a Parquet file reads back as the same frame, tests/sweep), the
        chunk file otherwise (a resumed chunk; a file changed under the running sweep is an
        input error)."""
        import pandas as pd
        import pyarrow as pa

        written = written or {}
        frames = []
        for i in range(n_chunks):
            if i in written:
                frames.append(written[i].reset_index(drop=True))
                continue
            try:
                frames.append(pd.read_parquet(self.chunk_path(i)))
            except (OSError, pa.ArrowException) as exc:  # changed under the running sweep
                raise InputError(
                    self.parameter,
                    "chunk file",
                    str(self.chunk_path(i)),
                    f"a readable chunk file ({exc})",
                ) from None
        return pd.concat(frames, ignore_index=True)

    def finish(self, frame: Any, summary: dict[str, Any]) -> list[Path]:
        """Write sweep.parquet, sweep.csv and summary.json (each whole or not at all)."""
        paths = [
            _write_parquet_atomic(self.out_dir / "sweep.parquet", frame),
            write_text_atomic(self.out_dir / "sweep.csv", frame_csv(frame)),
            write_json_atomic(self.out_dir / "summary.json", summary),
        ]
        return paths


def _csv_field(text: str) -> str:
    """RFC 4180 minimal quoting (as the csv module's QUOTE_MINIMAL)."""
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def frame_csv(frame: Any) -> str:
    """The rows as CSV text: floats to 10 significant digits, empty where there is no value,
    booleans as true/false, RFC 4180 quoting.

    The text of ``frame.to_csv(index=False, float_format="%.10g", lineterminator="\\n")``
    (the booleans as true/false), written column by column: pandas formats each float
    through a Python call of its own, 0.25 s of a 2000-step 40-turbine sweep (~13 s), this
    0.08 s (tests/sweep/test_sweep.py compares the two). One difference, kept: a text with a
    carriage return is quoted here (RFC 4180), where pandas writing "\\n" lines leaves it bare."""
    cols: list[list[str]] = []
    for name in frame.columns:
        v = frame[name].to_numpy()
        if name in ("warm_start", "request_met"):
            cols.append(np.where(v, "true", "false").tolist())
        elif v.dtype == np.float64:
            cols.append(["" if x != x else f"{x:.10g}" for x in v.tolist()])
        elif v.dtype.kind in "iub":
            cols.append([str(x) for x in v.tolist()])
        elif v.dtype.kind in "fcmM":
            # other floats, date-times (an ISO ``time``) and time deltas as pandas formats them
            # (tolist() of datetime64[ns] gives nanoseconds as integers); their text has no
            # comma, quote or line break, so one line per row
            text = frame[[name]].to_csv(
                index=False, header=False, float_format="%.10g", lineterminator="\n"
            )
            cols.append([t.strip('"') for t in text.split("\n")[:-1]])
        else:
            cols.append(
                [
                    "" if x is None or (isinstance(x, float) and x != x) else _csv_field(str(x))
                    for x in v.tolist()
                ]
            )
    lines = [",".join(_csv_field(str(c)) for c in frame.columns)]
    # a row of one empty field is written "" (as the csv module does), not a blank line
    lines.extend(",".join(row) or '""' for row in zip(*cols, strict=True))
    return "\n".join(lines) + "\n"

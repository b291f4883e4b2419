"""Replays the fuzz corpus (tests/data/fuzz): each file is a case that once found a bug, with its
expectation in its first line (``# expect: EXIT COMMAND [TEXT]``: the exit status of
``windcli park check FILE`` or ``windcli dispatch --park FILE``, and a text the one error line
must hold) and what it found in its second (``# found: ...``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_runs import run

CORPUS = Path(__file__).parents[1] / "data" / "fuzz"
COMMANDS = {"park-check": ["park", "check"], "dispatch": ["dispatch", "--park"]}


def _expectation(path: Path) -> tuple[int, list[str], str | None]:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# expect: "), path
    parts = first.removeprefix("# expect: ").split(" ", 2)
    return int(parts[0]), COMMANDS[parts[1]], (parts[2] if len(parts) > 2 else None)


@pytest.mark.parametrize("path", sorted(CORPUS.glob("*.toml")), ids=lambda p: p.stem)
def test_corpus_case(path: Path, tmp_path: Path) -> None:
    code, command, needle = _expectation(path)
    args = [*command, str(path)]
    if command[0] == "dispatch":
        args += ["--csv", str(tmp_path / "out.csv"), "--json", str(tmp_path / "out.json")]
    result = run(args)
    assert result.exit_code == code, result.output
    if code == 2:
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
        assert needle is None or needle in lines[0], (needle, lines[0])
    if code == 0 and command[0] == "dispatch":
        import csv

        with open(tmp_path / "out.csv", encoding="utf-8", newline="") as fh:
            rows = list(csv.reader(fh))
        assert {len(r) for r in rows} == {len(rows[0])}  # no ragged rows, whatever the names

"""Errors that reach the user as one line, without a traceback.

- :class:`InputError`: bad input (a file, an option, a value): exit status 2.
- :class:`OutputError`: an output could not be written although the request was good (a full
  disk, a folder removed during the run, a quota): exit status 1, the previous output is kept.
"""

from __future__ import annotations

from typing import Any


class InputError(ValueError):
    """Bad input: names where (file or option), which field, what value, what was expected.

    The CLI prints ``str(error)`` on one line to stderr and exits with status 2.
    """

    def __init__(self, source: str, field: str, value: Any, expected: str) -> None:
        self.source = source
        self.field = field
        self.value = value
        self.expected = expected
        super().__init__(
            f"{_printable(source)}: {_printable(field)} = {_show(value)}: "
            f"expected {_printable(expected)}"
        )


class OutputError(Exception):
    """Writing an output failed for a reason that is not the user's input (exit status 1).

    Nothing half-written is left: the previous file or folder, if any, is kept as it was.
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(
            f"could not write {_show(path)}: {reason} (not written; any previous output is kept)"
        )


def _printable(text: str) -> str:
    """``text`` with every character that is not printable (line breaks, escapes, bidi controls
    from a file's keys or names) written as its escape: the message stays one plain line."""
    text = str(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _show(value: Any) -> str:
    text = _printable(repr(value))
    return text if len(text) <= 80 else text[:77] + "..."

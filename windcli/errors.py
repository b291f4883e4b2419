"""Errors that reach the user as one line and exit status 2 (bad input)."""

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
        super().__init__(f"{source}: {field} = {_show(value)}: expected {expected}")


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."

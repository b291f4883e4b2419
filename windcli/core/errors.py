"""Errors that reach the user as one line, without a traceback.

- :class:`InputError`: bad input (a file, an option, a value): exit status 2.
- :class:`ParameterError`: library parameters that do not go together (an :class:`InputError`,
  exit status 2), told in a sentence that names the Python parameters; the command line words it
  with its flags (windcli/cli/params.py).
- :class:`OutputError`: an output could not be written although the request was good (a full
  disk, a folder removed during the run, a quota): exit status 1, the previous output is kept.
"""

from __future__ import annotations

from collections.abc import Mapping
from string import Formatter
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


class ParameterError(InputError):
    """Library parameters that do not go together, or one that needs another: a sentence with a
    ``{name}`` field for each Python parameter it names (``"give {case} or {weights}, not
    both"``); the other fields are filled from ``values``.

    ``str(error)`` names the Python parameters; :meth:`worded` names them otherwise (the command
    line: its flags). ``source`` is the first parameter named, ``parameters`` all of them.
    """

    def __init__(self, template: str, **values: Any) -> None:
        self.template = template
        self.values = values
        fields = (f for _, f, _, _ in Formatter().parse(template) if f)
        self.parameters = tuple(dict.fromkeys(f for f in fields if f not in values))
        text = self.worded({})
        self.source = self.parameters[0] if self.parameters else ""
        self.field = "parameters"
        self.value = self.parameters
        self.expected = text
        ValueError.__init__(self, text)

    def worded(self, names: Mapping[str, str]) -> str:
        """The sentence with each parameter called ``names[parameter]`` (default: its name)."""
        named = {p: names.get(p, p) for p in self.parameters}
        return self.template.format(**named, **self.values)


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

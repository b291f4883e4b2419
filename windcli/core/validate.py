"""Checks shared by every file reader (park, turbine model, studies): one wording of the errors."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from windcli.core.errors import InputError


def checked_number(
    source: str, name: str, value: Any, *, positive: bool = False, nonnegative: bool = False
) -> float:
    """``value`` as a finite float, or an :class:`InputError` naming ``source`` and ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(source, name, value, "a number")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(source, name, value, "a finite number")
    if positive and value <= 0:
        raise InputError(source, name, value, "a positive number")
    if nonnegative and value < 0:
        raise InputError(source, name, value, "a non-negative number")
    return value


def nearest_key(key: str, known: Iterable[str]) -> str:
    """The known key nearest to ``key`` (difflib's similarity ratio, case ignored)."""
    import difflib  # here: only an input error asks (start-up, docs/notes/startup.md)

    lowered = {k.lower(): k for k in sorted(known)}
    best = difflib.get_close_matches(key.lower(), list(lowered), n=1, cutoff=0.0)
    return lowered[best[0]] if best else next(iter(lowered.values()), "")


def check_known_keys(
    source: str, table: Mapping[str, Any], known: Iterable[str], where: str
) -> None:
    """An :class:`InputError` for the first key of ``table`` not in ``known``, naming the nearest
    known key: a misspelt key is an error, never silently ignored. ``where`` is the table's
    name in messages (``branch[3]``; ``""`` for the top level)."""
    known = frozenset(known)
    for key in table:
        if key not in known:
            full = f"{where}.{key}" if where else f"[{key}]"
            raise InputError(
                source,
                full,
                table[key],
                f"a key windcli knows (did you mean {nearest_key(key, known)!r}? "
                f"{where or 'top-level'} keys: {', '.join(sorted(known))})",
            )


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """The TOML document in ``text``, or one :class:`InputError` (duplicated keys, a truncated
    file, nesting too deep for the parser)."""
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, "TOML", str(exc), "valid TOML") from None
    except RecursionError:
        raise InputError(source, "TOML", "nesting", "valid TOML, nested less deeply") from None

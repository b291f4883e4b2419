"""The wake-model options' value type and their conversion to the library's ``WakeSettings``
(the options themselves: :func:`windcli.cli.options.wake_option_list`, the same flags and wording
wherever wake-aware availability is computed; docs/wake.md)."""

from __future__ import annotations

import math
from typing import Any

import click


class Expansion(click.ParamType):
    """A wake expansion: a number k in (0, 1] or ``ti``."""

    name = "K|ti"

    def convert(self, value: Any, param: Any, ctx: Any) -> float | str:
        if isinstance(value, float | str) and str(value).strip().lower() == "ti":
            return "ti"
        try:
            k = float(value)
        except (TypeError, ValueError):
            k = math.nan
        if not (math.isfinite(k) and 0.0 < k <= 1.0):
            self.fail(f"{value!r}: expected a number k in (0, 1] or 'ti'", param, ctx)
        return k


def wake_settings(values: dict[str, Any]) -> Any:
    """The library's ``WakeSettings`` of the options :func:`wake_options` adds (popped from
    ``values``, a command's keyword arguments)."""
    from windcli.resource.wake import WAKE_PARAMETERS, WakeSettings

    v = {k: values.pop(k) for k in WAKE_PARAMETERS}
    return WakeSettings(
        model=v["wake_model"],
        superposition=v["wake_superposition"],
        expansion=v["wake_expansion"],
        direction_sigma_deg=v["direction_sigma_deg"],
        turbulence_intensity=v["turbulence_intensity"],
    )

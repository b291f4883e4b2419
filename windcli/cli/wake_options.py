"""The wake-model options (``--wake-model``, ``--wake-superposition``, ``--wake-expansion``,
``--direction-sigma``, ``--turbulence-intensity``): the same flags and wording wherever wake-aware
availability is computed (``park wake``, ``park wake-sweep``; docs/wake.md)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import click

from windcli.cli.options import Finite, with_options

#: the option names, in the order of the library's WakeSettings fields
WAKE_PARAMETERS = (
    "wake_model",
    "wake_superposition",
    "wake_expansion",
    "direction_sigma_deg",
    "turbulence_intensity",
)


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


def wake_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """The wake-model options (a decorator); :func:`wake_settings` turns them into the library's
    ``WakeSettings``."""
    from windcli.resource.wake import (
        DEFAULT_DIRECTION_SIGMA_DEG,
        DEFAULT_WAKE_MODEL,
        MODEL_SUPERPOSITION,
        SITE_TI,
        SUPERPOSITIONS,
        WAKE_MODELS,
    )

    pairing = ", ".join(f"{m} {s}" for m, s in MODEL_SUPERPOSITION.items())
    opt = click.option
    return with_options(
        f,
        [
            opt(
                "--wake-model",
                type=click.Choice(sorted(WAKE_MODELS)),
                default=DEFAULT_WAKE_MODEL,
                show_default=True,
                help="PyWake's wake deficit model: bastankhah (Gaussian, "
                "BastankhahGaussianDeficit), noj (Jensen's top hat, NOJDeficit), niayifar "
                "(Gaussian, expansion from the turbulence, NiayifarGaussianDeficit) "
                "(docs/wake.md).",
            ),
            opt(
                "--wake-superposition",
                type=click.Choice(sorted(SUPERPOSITIONS)),
                default=None,
                help="How the deficits of several upstream turbines add: linear (PyWake's "
                "LinearSum), squared (SquaredSum, root of the sum of squares) or max (MaxSum). "
                f"Default: the model's ({pairing}).",
            ),
            opt(
                "--wake-expansion",
                type=Expansion(),
                default=None,
                help="The wake expansion of bastankhah and noj: a fixed k, or 'ti' for k = 0.38 "
                "TI + 0.004 from the local turbulence (Niayifar & Porte-Agel 2016). Default: the "
                "model's (bastankhah k = 0.0324555, noj k = 0.1; niayifar's is TI-based).",
            ),
            opt(
                "--direction-sigma",
                "direction_sigma_deg",
                type=Finite(min=0.0, max=30.0),
                default=DEFAULT_DIRECTION_SIGMA_DEG,
                show_default=True,
                metavar="DEG",
                help="Wind-direction uncertainty: Po is averaged over a Gaussian of this standard "
                "deviation about the direction (5 deg: PyWake's Horns Rev validation constant, "
                "Gaumond et al. 2014 fit 4.5-7.4 deg); 0 = the one direction exactly.",
            ),
            opt(
                "--turbulence-intensity",
                type=Finite(min=0.0, max=1.0),
                default=SITE_TI,
                show_default=True,
                help="Ambient turbulence intensity of the site; used by niayifar and "
                "--wake-expansion ti only.",
            ),
        ],
    )


def wake_settings(values: dict[str, Any]) -> Any:
    """The library's ``WakeSettings`` of the options :func:`wake_options` adds (popped from
    ``values``, a command's keyword arguments)."""
    from windcli.resource.wake import WakeSettings

    v = {k: values.pop(k) for k in WAKE_PARAMETERS}
    return WakeSettings(
        model=v["wake_model"],
        superposition=v["wake_superposition"],
        expansion=v["wake_expansion"],
        direction_sigma_deg=v["direction_sigma_deg"],
        turbulence_intensity=v["turbulence_intensity"],
    )

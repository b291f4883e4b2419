"""Measured wind records shipped by a dependency, for the series and the studies: the year of
10-minute mean wind speeds PyWake ships (``windcli series --measured pywake``, a study's
``[series] measured = "pywake"``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray

#: measured winds that can replace the synthetic ones (``measured=``): name -> (where, steps).
#: "pywake": the year of 10-minute mean wind speeds PyWake ships
#: (py_wake/examples/data/time_series.npz, array ``ws``; 52,559 steps; the `wake` extra)
MEASURED = {"pywake": ("py_wake", "examples/data/time_series.npz", 52_559)}


def measured_wind_ms(name: str) -> FloatArray:
    """The measured 10-minute mean wind speeds called ``name`` (:data:`MEASURED`) [m/s].

    The file is found through the installed package's location (``importlib.util.find_spec``
    executes none of the package); a package not installed is bad input naming the extra."""
    import importlib.util

    package, relative, steps = MEASURED[name]
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        raise InputError(
            "measured", "value", name, f"{package} installed (pip install 'windcli[wake]')"
        )
    path = Path(spec.origin).parent / relative
    try:
        with np.load(path) as data:
            ws = np.asarray(data["ws"], dtype=float)
    except (OSError, KeyError, ValueError) as exc:
        raise InputError("measured", "file", str(path), f"a readable wind record ({exc})") from None
    if ws.shape != (steps,) or not np.all(np.isfinite(ws)) or np.any(ws < 0):
        raise InputError("measured", "file", str(path), f"{steps} finite wind speeds >= 0")
    return ws

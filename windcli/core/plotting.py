"""One way into matplotlib for every figure windcli writes (imported only where a figure is made).

* the Agg back-end: files, never a window (a machine without a screen, CI);
* ``text.parse_math = False``: names come from users' files, and a turbine or park named
  ``$x^$`` must be drawn as typed, not parsed as mathtext (which raised in write_figures);
  windcli writes no mathtext of its own.
"""

from __future__ import annotations

from typing import Any


def pyplot() -> Any:
    """``matplotlib.pyplot``, set up for windcli's figures."""
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["text.parse_math"] = False
    import matplotlib.pyplot as plt

    return plt

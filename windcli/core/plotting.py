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


def save_pq_chart(fig: Any, ax: Any, path: str, *, q_label: str, p_label: str, title: str) -> None:
    """Finish a P-Q chart (Q on x, P on y) as every windcli chart is finished and write it as a
    PNG to ``path``: the Q = 0 axis, the labels, a 9-point title, a light grid, an 8-point
    legend (when anything is labelled), 120 dpi; the figure is closed."""
    ax.axvline(0.0, color="0.5", lw=0.6)
    ax.set_xlabel(q_label)
    ax.set_ylabel(p_label)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # nothing to label when no voltage has a chart
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)
    pyplot().close(fig)

"""series.png: the time series of an unsteady run, one panel per quantity, with the averaging
window shaded and the quasi-steady mean ± its standard error drawn as a band.

Plain arrays in (matplotlib, Agg).  No physics here: the caller names the panels.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .save import save

logger = logging.getLogger(__name__)

__all__ = ["series_png"]


def series_png(t: np.ndarray, panels: list[dict], path: Path, *, window: tuple[float, float] | None = None,
               title: str = "", time_label: str = "t  (1/ω)", dpi: int = 90) -> Path:
    """One panel per entry of ``panels`` against ``t``, stacked with a shared time axis.

    Parameters
    ----------
    t : (n,) times.
    panels : each a dict with ``y`` ((n,) values), ``label`` (axis label with units) and
        optionally ``mean`` and ``se`` (the quasi-steady mean and its standard error, drawn over
        the window as a line and a band; ``se`` may be None).
    window : (t0, t1) of the averaging window, shaded in every panel.
    title : figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(t, float)
    n = max(1, len(panels))
    fig, axes = plt.subplots(n, 1, figsize=(6.4, 1.9 + 1.6 * n), sharex=True, squeeze=False)
    for ax, p in zip(axes[:, 0], panels):
        ax.plot(t, np.asarray(p["y"], float), lw=1.0, color="C0", label="per step")
        if window is not None:
            ax.axvspan(window[0], window[1], color="0.85", zorder=0, label="averaging window")
        if p.get("mean") is not None and window is not None:
            m, se = float(p["mean"]), p.get("se")
            ax.hlines(m, *window, color="C3", lw=1.2, label="mean" + (" ± se" if se else ""))
            if se:
                ax.fill_between(window, m - se, m + se, color="C3", alpha=0.3, lw=0)
        ax.set_ylabel(p["label"])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel(time_label)
    if title:
        from textwrap import fill

        fig.suptitle(fill(title, 70), fontsize=9)
    return save(fig, path, dpi)

"""Matplotlib line plots from plain arrays (off-screen, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def convergence_png(h, series: dict, path: Path) -> Path:
    """Observables against the element size and their relative change per level, log-log.

    Parameters
    ----------
    h : element sizes (1/k), coarse to fine.
    series : name -> (values per level, relative change per level (first entry unused)).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = np.asarray(h, dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for name, (values, change) in series.items():
        values = np.asarray(values, dtype=float)
        axes[0].plot(h, values / values[-1], "o-", label=name)
        axes[1].loglog(h[1:], np.asarray(change, dtype=float)[1:], "o-", label=name)
    axes[0].set(xscale="log", xlabel="h_body (1/k)", ylabel="value / finest", title="observables")
    axes[1].set(xlabel="h_body (1/k)", ylabel="relative change per level", title="convergence")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

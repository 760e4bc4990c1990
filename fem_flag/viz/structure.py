"""A structure map: a quantity binned on the cross-section plane (one colour per bin), with axes
in 1/k, a labelled colour bar and the body outline.

Plain arrays in (matplotlib, Agg).  No physics here: the caller gives the bins, the values and
where the body is.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .save import save

logger = logging.getLogger(__name__)

__all__ = ["structure_png"]


def structure_png(edges: np.ndarray, values: np.ndarray, path: Path, *, label: str, title: str = "",
                  body: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None, symmetric: bool = False,
                  axis_labels: tuple[str, str] = ("y' (1/k)", "z' (1/k)"), dpi: int = 90) -> Path:
    """Draw binned ``values`` to ``path``.

    Parameters
    ----------
    edges : (nb + 1,) bin edges (1/k), the same along both axes.
    values : (nb, nb) values per bin indexed [i_horizontal, j_vertical] (as
        :func:`fem_flag.polymer.stress.helical_bins` returns them).
    label : colour-bar label, with units.
    body : (a, b, mask): a grid (a (na,), b (nb,)) and a (nb, na) bool mask, True inside the body,
        whose outline is drawn in black.
    symmetric : a colour scale symmetric about 0 (diverging), for signed quantities.
    """
    import matplotlib

    matplotlib.use("Agg")
    from textwrap import fill

    import matplotlib.pyplot as plt

    edges = np.asarray(edges, float)
    v = np.ma.masked_invalid(np.asarray(values, float).T)  # rows along the vertical axis
    finite = v.compressed()
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    cmap = "viridis"
    if symmetric:
        m = max(abs(lo), abs(hi)) or 1.0
        lo, hi, cmap = -m, m, "RdBu_r"
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    im = ax.pcolormesh(edges, edges, v, cmap=cmap, vmin=lo, vmax=hi if hi > lo else lo + 1e-12)
    if body is not None and np.any(body[2]):
        ax.contour(body[0], body[1], np.asarray(body[2], float), levels=[0.5], colors="k", linewidths=1.5)
    ax.set_aspect("equal")
    ax.set_xlim(edges[0], edges[-1])
    ax.set_ylim(edges[0], edges[-1])
    ax.set_xlabel(axis_labels[0])
    ax.set_ylabel(axis_labels[1])
    fig.colorbar(im, ax=ax, shrink=0.9).set_label(label)
    if title:
        ax.set_title(fill(title, 58), fontsize=9)
    return save(fig, path, dpi)

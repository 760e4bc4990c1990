"""A field on a plane section: colour map or filled contours, labelled colour bar, axes with
coordinates and units, the body outline and, for a velocity, the in-plane flow as streamlines.

Plain arrays in (a regular grid, as :func:`fem_flag.fem.sampling.sample_plane` returns), a PNG
out (matplotlib, Agg: no display needed).  No physics here: the caller names the axes, the
quantity and its units.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .save import save

logger = logging.getLogger(__name__)

__all__ = ["section_png"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def section_png(a: np.ndarray, b: np.ndarray, values: np.ndarray, path: Path, *, label: str,
                title: str = "", axis_labels: tuple[str, str] = ("y (1/k)", "z (1/k)"),
                body: np.ndarray | None = None, flow: tuple[np.ndarray, np.ndarray] | None = None,
                contours: int | None = None, lines: bool = True, symmetric: bool = False, cmap: str = "viridis",
                figsize: tuple[float, float] = (6.4, 5.2), dpi: int = 90) -> Path:
    """Draw ``values`` on the grid (a, b) of a plane to ``path``.

    Parameters
    ----------
    a, b : (na,), (nb,) grid coordinates along the picture's horizontal and vertical axes (1/k).
    values : (nb, na) values (NaN where there is no fluid: drawn blank).
    label : colour-bar label, with units.
    title : figure title (wrapped to the figure width).
    axis_labels : horizontal and vertical axis labels, with units.
    body : (nb, na) bool, True inside the body: outlined in black and hatched grey.
    flow : the in-plane velocity components (each (nb, na)) along a and b: streamlines, their
        width growing with the in-plane speed.
    contours : draw about this many filled contour levels instead of a smooth colour map (smaller
        files: a PNG of flat bands compresses well); ``lines``: with contour lines.
    symmetric : a colour scale symmetric about 0 (for signed quantities such as N1), diverging.
    """
    plt = _pyplot()
    from textwrap import fill

    a, b = np.asarray(a, float), np.asarray(b, float)
    v = np.ma.masked_invalid(np.asarray(values, float))
    aspect = (b[-1] - b[0]) / (a[-1] - a[0])
    if aspect < 0.8:  # a wide view (the sheet's period): a lower figure, so the colour bar fits
        figsize = (figsize[0], 1.6 + (figsize[1] - 1.6) * aspect / 0.8)
    fig, ax = plt.subplots(figsize=figsize)
    finite = v.compressed()
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if symmetric:
        m = max(abs(lo), abs(hi)) or 1.0
        lo, hi, cmap = -m, m, "RdBu_r"
    if hi <= lo:
        hi = lo + (abs(lo) or 1.0) * 1e-6
    if contours:
        from matplotlib.ticker import MaxNLocator

        levels = MaxNLocator(contours, symmetric=symmetric).tick_values(lo, hi)
        im = ax.contourf(a, b, v, levels=levels, cmap=cmap, extend="neither")
        if lines:
            ax.contour(a, b, v, levels=levels, colors="k", linewidths=0.3, alpha=0.5)
    else:
        im = ax.pcolormesh(a, b, v, cmap=cmap, vmin=lo, vmax=hi, shading="gouraud")
    if flow is not None:
        fa, fb = (np.nan_to_num(np.asarray(f, float)) for f in flow)
        speed = np.hypot(fa, fb)
        top = speed.max() or 1.0
        ax.streamplot(a, b, fa, fb, density=1.1, color="white", linewidth=0.4 + 1.4 * speed / top,
                      arrowsize=0.9)
    if body is not None and np.any(body):
        mask = np.asarray(body, float)
        ax.contourf(a, b, mask, levels=[0.5, 1.5], colors=["0.55"])
        ax.contour(a, b, mask, levels=[0.5], colors="k", linewidths=1.5)
    ax.set_aspect("equal")
    ax.set_xlim(a[0], a[-1])
    ax.set_ylim(b[0], b[-1])
    ax.set_xlabel(axis_labels[0])
    ax.set_ylabel(axis_labels[1])
    cb = fig.colorbar(im, ax=ax, shrink=0.9 * min(1.0, 1.25 * aspect))  # as tall as a wide view
    cb.set_label(label)
    if title:
        ax.set_title(fill(title, 58), fontsize=9)
    return save(fig, path, dpi)

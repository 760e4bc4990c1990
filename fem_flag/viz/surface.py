"""A 3-D view: the body's surface coloured by a vertex field (e.g. tr τ_p on the helix over one
pitch), with a labelled colour bar, bounding axes with coordinates in 1/k and a title.

Plain arrays in (a tetrahedral mesh, the body's cells, a vertex field), an off-screen pyvista
screenshot out.  pyvista is imported lazily; without a display VTK renders through EGL
(:func:`_headless`).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["body_surface_png"]


def _headless() -> None:
    """Without a display, render through EGL (VTK otherwise tries X first and warns)."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def body_surface_png(points: np.ndarray, tets: np.ndarray, body_cells: np.ndarray, values: np.ndarray,
                     path: Path, *, label: str, title: str = "", size=(900, 620)) -> Path:
    """The surface of the body cells coloured by ``values``, seen obliquely, to ``path``.

    Parameters
    ----------
    points : (n, 3) vertex coordinates (1/k); tets : (m, 4) vertex indices.
    body_cells : indices of the body's cells (their outer surface is drawn).
    values : (n,) vertex values (NaN drawn grey).
    label : colour-bar title, with units.
    """
    _headless()
    import pyvista as pv

    pv.OFF_SCREEN = True
    grid = pv.UnstructuredGrid({pv.CellType.TETRA: np.asarray(tets, dtype=np.int64)}, np.asarray(points, float))
    grid.point_data[label] = np.asarray(values, float)
    surface = grid.extract_cells(np.asarray(body_cells, dtype=np.int64)).extract_surface(algorithm="dataset_surface").smooth_taubin(
        n_iter=20, pass_band=0.1)  # the faceted tube of the body mesh, smoothed for the eye only
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    plotter.set_background("white")
    plotter.add_mesh(surface, scalars=label, cmap="viridis", nan_color="lightgrey", smooth_shading=True,
                     scalar_bar_args={"title": label, "color": "black", "vertical": True,
                                      "position_x": 0.86, "position_y": 0.15, "height": 0.7, "width": 0.06,
                                      "title_font_size": 14, "label_font_size": 12})
    plotter.show_bounds(xtitle="x (1/k)", ytitle="y (1/k)", ztitle="z (1/k)", color="black", font_size=10,
                        location="outer", grid=False)
    if title:
        plotter.add_text(title, position="upper_left", font_size=9, color="black")
    plotter.view_isometric()
    plotter.camera.zoom(0.9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(path))
    plotter.close()
    return path

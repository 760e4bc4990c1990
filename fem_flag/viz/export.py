"""Off-screen pyvista pictures from plain arrays: a plane section of a tetrahedral field, a 2-D
triangle field, a binned map.  No physics here: the caller says what to draw and how to frame it.

pyvista and VTK are imported lazily so that the numerical core never needs them.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)


def _headless() -> None:
    """Without a display, render through EGL (VTK otherwise tries X first and warns)."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def _save_view(plotter, path: Path, window: float | None = None) -> Path:
    """Parallel projection fitted to the scene (half-height ``window`` if given), screenshot to ``path``."""
    plotter.enable_parallel_projection()
    plotter.reset_camera()
    if window is not None:
        plotter.camera.parallel_scale = window
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(path))
    plotter.close()
    return path


def plane_contour_png(
    points: np.ndarray,
    tets: np.ndarray,
    point_data: dict,
    scalar: str,
    path: Path,
    origin=(0.0, 0.0, 0.0),
    normal=(1.0, 0.0, 0.0),
    body_cells: np.ndarray | None = None,
    title: str = "",
    window: tuple[float, float] | None = None,
    size=(900, 800),
) -> Path:
    """Render ``scalar`` on the plane (origin, normal) of a tetrahedral field to a PNG.

    Parameters
    ----------
    points : (n, 3) vertex coordinates (1/k);  tets : (m, 4) vertex indices.
    point_data : name -> (n,) or (n, 3) arrays; vectors also get "<name> magnitude".
    scalar : the array to colour by.
    body_cells : cells of the body, outlined in black on the section.
    window : half-width of the square view around the origin in the plane, or None for all.
    """
    _headless()
    import pyvista as pv

    pv.OFF_SCREEN = True
    grid = pv.UnstructuredGrid({pv.CellType.TETRA: np.asarray(tets, dtype=np.int64)}, np.asarray(points, float))
    for k, v in point_data.items():
        grid.point_data[k] = v
        if np.ndim(v) == 2:
            grid.point_data[f"{k} magnitude"] = np.linalg.norm(v, axis=1)
    section = grid.slice(normal=normal, origin=origin)
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    plotter.add_mesh(section, scalars=scalar, cmap="viridis", scalar_bar_args={"title": scalar})
    if body_cells is not None and len(body_cells):
        body = grid.extract_cells(np.asarray(body_cells)).slice(normal=normal, origin=origin)
        if body.n_points:
            plotter.add_mesh(body.extract_feature_edges(boundary_edges=True), color="black", line_width=3)
    if title:
        plotter.add_text(title, font_size=10)
    n = np.asarray(normal, float)
    plotter.camera_position = [tuple(np.asarray(origin) + 30 * n), tuple(origin), (0, 0, 1) if abs(n[2]) < 0.9 else (0, 1, 0)]
    return _save_view(plotter, path, window)


def triangle_png(points: np.ndarray, triangles: np.ndarray, point_data: dict, scalar: str, path: Path,
                 body_cells: np.ndarray | None = None, title: str = "", label: str | None = None,
                 window: float | None = None, size=(1000, 700)) -> Path:
    """``scalar`` on a 2-D triangle mesh, body outlined; the view spans |y| <= ``window``.

    Parameters
    ----------
    points : (n, 2) vertex coordinates (1/k);  triangles : (m, 3) vertex indices.
    point_data : name -> (n,) or (n, 2) arrays; the ``velocity`` vector also gets its magnitude.
    """
    _headless()
    import pyvista as pv

    pv.OFF_SCREEN = True
    pts = np.column_stack([np.asarray(points), np.zeros(len(points))])
    grid = pv.UnstructuredGrid({pv.CellType.TRIANGLE: np.asarray(triangles, dtype=np.int64)}, pts)
    for k, v in point_data.items():
        v = np.asarray(v)
        if v.ndim == 2 and v.shape[1] == 2:  # 2-D vectors: VTK wants three components
            v = np.column_stack([v, np.zeros(len(v))])
        grid.point_data[k] = v
        if v.ndim == 2 and k == "velocity":
            grid.point_data["velocity magnitude"] = np.linalg.norm(v, axis=1)
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    plotter.add_mesh(grid, scalars=scalar, cmap="viridis", scalar_bar_args={"title": label or scalar})
    if body_cells is not None:
        body = grid.extract_cells(np.asarray(body_cells))
        plotter.add_mesh(body.extract_feature_edges(boundary_edges=True, feature_edges=False, manifold_edges=False,
                                                      non_manifold_edges=False), color="black", line_width=2)
    if title:
        plotter.add_text(title, font_size=10)
    plotter.view_xy()
    return _save_view(plotter, path, window)


def binned_png(edges: np.ndarray, values: np.ndarray, path: Path, title: str = "", label: str = "",
               size=(800, 800)) -> Path:
    """Off-screen pyvista contour of a field binned on the cross-section plane.

    Parameters
    ----------
    edges : (nb + 1,) bin edges (1/k), the same in y and z.
    values : (nb, nb) values per bin, indexed [iy, iz].
    """
    _headless()
    import pyvista as pv

    pv.OFF_SCREEN = True
    edges = np.asarray(edges, float)
    values = np.asarray(values, float)
    h = edges[1] - edges[0]
    grid = pv.ImageData(dimensions=(values.shape[0] + 1, values.shape[1] + 1, 1),
                        spacing=(h, h, 1.0), origin=(edges[0], edges[0], 0.0))
    grid.cell_data[label or "value"] = values.ravel(order="F")  # VTK: x (here y) fastest
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    plotter.add_mesh(grid, scalars=label or "value", cmap="viridis", scalar_bar_args={"title": label})
    if title:
        plotter.add_text(title, font_size=9)
    plotter.view_xy()
    return _save_view(plotter, path)

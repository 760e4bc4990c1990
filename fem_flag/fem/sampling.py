"""Finite-element fields sampled on a regular grid of a plane, for pictures (plain arrays out).

A picture drawn from the mesh itself shows the mesh: its far-field cells are large, and a
section of P2 velocities drawn with linear shading facets visibly.  :func:`sample_plane` instead
locates the nodes of a regular ``n × n`` grid on a plane (:class:`~fem_flag.fem.points.PointEvaluator`)
and evaluates the P2 velocity with its own quadratic shape functions and the P1 vertex fields
linearly, so a picture is as smooth as the finite-element solution is.  The body indicator (the
grid node lies in a cell of the body subdomain) comes with it, for outlines.

Units: coordinates in 1/k as the mesh; values as the fields given.
"""

from __future__ import annotations

import logging

import numpy as np

from .points import PointEvaluator

logger = logging.getLogger(__name__)

__all__ = ["plane_axes", "sample_plane"]


def plane_axes(normal) -> tuple[np.ndarray, np.ndarray]:
    """Two orthonormal in-plane directions (e1, e2) of the plane with ``normal``: for a section
    normal to x these are y and z (so the picture's axes are the coordinates y, z)."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    if abs(n[0]) > 0.9:
        e1 = np.array([0.0, 1.0, 0.0])
    else:
        e1 = np.array([1.0, 0.0, 0.0])
    e1 = e1 - (e1 @ n) * n
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def sample_plane(mesh, *, origin, extent: tuple[tuple[float, float], tuple[float, float]], n: int = 200,
                 normal=(1.0, 0.0, 0.0), period: float | None = None, p2: dict | None = None,
                 p1: dict | None = None, body_cells=None, evaluator: PointEvaluator | None = None) -> dict:
    """Fields on an ``n × n`` grid of a plane through ``origin``.

    Parameters
    ----------
    mesh : skfem.MeshTet (3-D: the plane with ``normal``) or skfem.MeshTri (2-D: the mesh's own plane).
    origin : a point of the plane (1/k).
    extent : ((a0, a1), (b0, b1)): the grid spans origin + a e1 + b e2 for a in [a0, a1], b in
        [b0, b1] (1/k); e1, e2 from :func:`plane_axes` (3-D) or x, y (2-D).
    n : grid nodes per direction.
    period : x-period of a periodic mesh (points are wrapped).
    p2 : name -> (dim, n_P2dofs) or (n_P2dofs,) P2 field (full dof vectors, skfem numbering).
    p1 : name -> (n_vertices,) or (n_vertices, m) vertex field.
    body_cells : cells of the body subdomain (for the ``body`` indicator).
    evaluator : a locator of ``mesh`` to reuse (built otherwise).

    Returns
    -------
    dict
        ``a``, ``b`` (n,) grid coordinates along e1, e2; ``e1``, ``e2``; ``inside`` (n, n) bool
        (the node lies in the mesh); ``body`` (n, n) bool; and per field its values indexed
        [j_b, i_a] (rows along e2, as an image): (n, n) for scalars, (n, n, m) for vectors
        (the P2 vectors in the mesh's coordinates).  Nodes outside the mesh carry NaN.
    """
    dim = mesh.p.shape[0]
    ev = evaluator if evaluator is not None else PointEvaluator(mesh, period=period)
    a = np.linspace(*extent[0], n)
    b = np.linspace(*extent[1], n)
    A, B = np.meshgrid(a, b)  # [j_b, i_a]
    o = np.asarray(origin, float)[:dim]
    if dim == 3:
        e1, e2 = plane_axes(normal)
    else:
        e1, e2 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    pts = o[None, :] + A.reshape(-1, 1) * e1[None, :] + B.reshape(-1, 1) * e2[None, :]
    loc = ev.locate(np.ascontiguousarray(pts))
    inside = loc.inside
    body = np.zeros(pts.shape[0], dtype=bool)
    if body_cells is not None and len(body_cells):
        is_body = np.zeros(mesh.t.shape[1], dtype=bool)
        is_body[np.asarray(body_cells, dtype=np.int64)] = True
        body[inside] = is_body[loc.cells[inside]]
    out = {"a": a, "b": b, "e1": e1, "e2": e2, "inside": inside.reshape(n, n), "body": body.reshape(n, n)}
    for kind, fields in (("P2", p2 or {}), ("P1", p1 or {})):
        for name, f in fields.items():
            f = np.asarray(f, dtype=float)
            if kind == "P1" and f.ndim == 2:  # (n_vertices, m) -> (m, n_vertices)
                f = f.T
            v = ev.evaluate(f, loc, basis_kind=kind)
            v[~inside] = np.nan
            out[name] = v.reshape((n, n) + v.shape[1:])
    logger.debug("sampled %d fields on a %d x %d grid (%d nodes outside the mesh)", len(out) - 6, n, n,
                 int((~inside).sum()))
    return out

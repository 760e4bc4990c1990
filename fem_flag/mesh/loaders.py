"""Reading gmsh ``.msh`` files into scikit-fem meshes, and measures of a loaded mesh.

:func:`load_msh` gives a :class:`skfem.MeshTet`, :func:`load_msh_2d` a
:class:`skfem.MeshTri`; both keep only the nodes used by cells, turn the
physical groups of the highest dimension into ``mesh.subdomains`` (cell
indices) and those one dimension lower into ``mesh.boundaries`` (facet
indices).  The measures: cell and node counts (:func:`mesh_stats`), cell
volumes (:func:`tet_volumes`) and the node pairs of the two x faces of a
periodic mesh (:func:`periodic_node_pairs`).  Lengths are in units of ``1/k``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fem_flag.fem.periodic import match_x_faces

from .base import require_positive


def facet_indices(mesh: Any, triangles: np.ndarray) -> np.ndarray:
    """Indices into ``mesh.facets`` of the given node triples.

    Parameters
    ----------
    mesh : skfem.MeshTet
        The mesh.
    triangles : ndarray, shape (n, 3)
        Node indices (any order within a triple).

    Returns
    -------
    ndarray of int, shape (n,)

    Raises
    ------
    ValueError
        If a triple is not a facet of the mesh.
    """
    tri = np.sort(np.asarray(triangles, dtype=np.int64), axis=1)
    fac = np.sort(mesh.facets.T.astype(np.int64), axis=1)
    n = np.int64(mesh.p.shape[1])
    fkey = (fac[:, 0] * n + fac[:, 1]) * n + fac[:, 2]
    tkey = (tri[:, 0] * n + tri[:, 1]) * n + tri[:, 2]
    order = np.argsort(fkey)
    pos = np.searchsorted(fkey, tkey, sorter=order)
    pos = np.clip(pos, 0, len(order) - 1)
    idx = order[pos]
    bad = fkey[idx] != tkey
    if bad.any():
        raise ValueError(f"{int(bad.sum())} boundary triangles are not facets of the tetrahedral mesh")
    return idx


def read_physical_blocks(path: Path | str, cell_type: str, facet_type: str) -> tuple:
    """Read a gmsh file and sort its element blocks into cells and facets.

    Uses meshio's gmsh reader directly: ``meshio.read()`` tries other ".msh"
    formats first (printing their errors) and calls sys.exit on failure.

    Parameters
    ----------
    path : path
        The ``.msh`` file.
    cell_type, facet_type : str
        meshio element types of the cells and of their facets: ``"tetra"``
        and ``"triangle"`` in 3-D, ``"triangle"`` and ``"line"`` in 2-D.

    Returns
    -------
    tuple
        ``(meshio mesh, {(dim, tag): name}, cell blocks, their physical tags,
        facet blocks, their physical tags)``; node coordinates in the file's
        length units.

    Raises
    ------
    ValueError
        If the file has no physical groups.
    """
    import meshio.gmsh

    m = meshio.gmsh.read(str(path))
    names = {(int(v[1]), int(v[0])): k for k, v in (m.field_data or {}).items()}
    phys = m.cell_data.get("gmsh:physical")
    if phys is None:
        raise ValueError(f"{path}: no physical groups in mesh file")
    cells, cell_tag, facets, facet_tag = [], [], [], []
    for block, tags in zip(m.cells, phys):
        if block.type == cell_type:
            cells.append(block.data)
            cell_tag.append(tags)
        elif block.type == facet_type:
            facets.append(block.data)
            facet_tag.append(tags)
    return m, names, cells, cell_tag, facets, facet_tag


def load_msh(path: Path | str) -> Any:
    """Load a gmsh ``.msh`` file into a :class:`skfem.MeshTet`.

    Tetrahedra and triangles are grouped by their physical groups: volume
    groups become ``mesh.subdomains`` (element indices), surface groups
    ``mesh.boundaries`` (facet indices).  Nodes not used by any tetrahedron
    are dropped.

    Parameters
    ----------
    path : path
        The ``.msh`` file (format 2.2 or 4.1).

    Returns
    -------
    skfem.MeshTet
    """
    from skfem import MeshTet

    m, names, tets, tet_tag, tris, tri_tag = read_physical_blocks(path, "tetra", "triangle")
    if not tets:
        raise ValueError(f"{path}: no tetrahedra")
    t = np.concatenate(tets).astype(np.int64)
    ttag = np.concatenate(tet_tag)
    used, t_new = np.unique(t, return_inverse=True)
    t_new = t_new.reshape(t.shape)
    remap = -np.ones(len(m.points), dtype=np.int64)
    remap[used] = np.arange(len(used))
    p = np.ascontiguousarray(m.points[used].T, dtype=float)
    subdomains = {}
    for tag in np.unique(ttag):
        name = names.get((3, int(tag)), f"volume{int(tag)}")
        subdomains[name] = np.flatnonzero(ttag == tag)
    mesh = MeshTet(p, np.ascontiguousarray(t_new.T))
    boundaries = {}
    if tris:
        tri = remap[np.concatenate(tris).astype(np.int64)]
        tritag = np.concatenate(tri_tag)
        if (tri < 0).any():
            raise ValueError(f"{path}: boundary triangles reference nodes not in any tetrahedron")
        for tag in np.unique(tritag):
            name = names.get((2, int(tag)), f"surface{int(tag)}")
            boundaries[name] = np.unique(facet_indices(mesh, tri[tritag == tag]))
    return mesh.with_subdomains(subdomains).with_boundaries(boundaries)


def load_msh_2d(path: Path | str) -> Any:
    """Load a 2-D gmsh ``.msh`` file into a :class:`skfem.MeshTri`.

    Triangles and lines are grouped by their physical groups: surface groups
    become ``mesh.subdomains`` (element indices), curve groups
    ``mesh.boundaries`` (facet indices).  Nodes not used by any triangle are
    dropped; z is dropped.

    Parameters
    ----------
    path : path
        The ``.msh`` file.

    Returns
    -------
    skfem.MeshTri

    Raises
    ------
    ValueError
        If the file has no triangles, or a boundary line is not a facet of
        the triangulation.
    """
    from skfem import MeshTri

    m, names, tris, ttag, lines, ltag = read_physical_blocks(path, "triangle", "line")
    if not tris:
        raise ValueError(f"{path}: no triangles")
    t = np.concatenate(tris).astype(np.int64)
    tt = np.concatenate(ttag)
    used, tn = np.unique(t, return_inverse=True)
    remap = -np.ones(len(m.points), np.int64)
    remap[used] = np.arange(used.size)
    p = np.ascontiguousarray(m.points[used, :2].T, float)
    mesh = MeshTri(p, np.ascontiguousarray(tn.reshape(t.shape).T))
    # orientation is fixed by skfem; boundaries by facet lookup
    fac = np.sort(mesh.facets.T, axis=1)
    n = np.int64(p.shape[1])
    fkey = fac[:, 0] * n + fac[:, 1]
    order = np.argsort(fkey)
    L = np.sort(remap[np.concatenate(lines).astype(np.int64)], axis=1)
    lk = L[:, 0] * n + L[:, 1]
    pos = order[np.clip(np.searchsorted(fkey, lk, sorter=order), 0, fkey.size - 1)]
    if np.any(fkey[pos] != lk):
        raise ValueError(f"{path}: boundary lines that are not mesh facets")
    lt = np.concatenate(ltag)
    boundaries = {names.get((1, int(g)), f"curve{g}"): np.unique(pos[lt == g]) for g in np.unique(lt)}
    subdomains = {names.get((2, int(g)), f"surface{g}"): np.flatnonzero(tt == g) for g in np.unique(tt)}
    return mesh.with_boundaries(boundaries).with_subdomains(subdomains)


def periodic_node_pairs(mesh: Any, period: float, tol: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """Match the nodes of the two x faces of an x-periodic mesh.

    Parameters
    ----------
    mesh : skfem.MeshTet or ndarray
        Mesh (its ``p``) or node coordinates of shape ``(3, n)``.
    period : float
        The x-period (length units); the faces are ``x = min(x)`` and
        ``x = min(x) + period``.
    tol : float
        Absolute matching tolerance (length units), relative to the period
        (the tolerance used is ``tol * max(1, period)``).  gmsh copies the
        master face mesh by the exact translation, so round-off level
        tolerances suffice.

    Returns
    -------
    (i_min, i_max) : tuple of ndarray of int
        Node indices on ``x = xmin`` and the matching nodes on
        ``x = xmin + period`` (same (y, z) up to ``tol``), sorted by
        ``i_min``.

    Raises
    ------
    ValueError
        If the node sets of the two faces do not match one-to-one
        (``'periodic faces do not match: ...'``), or if the mesh's x-extent
        is not ``period`` (``'period: ...'``).

    Notes
    -----
    The pairing is :func:`fem_flag.fem.periodic.match_x_faces`, the one the
    periodic dof merge uses.
    """
    p = np.asarray(getattr(mesh, "p", mesh), dtype=float)
    if p.ndim != 2 or p.shape[0] != 3:
        raise ValueError("mesh: expected node coordinates of shape (3, n)")
    period = require_positive("period", period)
    atol = tol * max(1.0, period)
    x0 = p[0].min()
    if abs(p[0].max() - (x0 + period)) > atol:
        raise ValueError(f"period: mesh x-extent {p[0].max() - x0:.12g} differs from period {period:.12g}")
    try:
        return match_x_faces(p, period, atol)
    except ValueError as exc:
        raise ValueError(f"periodic faces do not match: {exc}") from None


def mesh_stats(mesh: Any) -> dict:
    """Cell and node counts of a loaded :class:`skfem.MeshTet`.

    Returns
    -------
    dict
        ``{'cells', 'nodes', 'body_cells'}`` (counts; ``body_cells`` is the
        size of the ``'body'`` subdomain, 0 without one).
    """
    return {
        "cells": int(mesh.t.shape[1]),
        "nodes": int(mesh.p.shape[1]),
        "body_cells": len(mesh.subdomains.get("body", ())) if mesh.subdomains else 0,
    }


def tet_volumes(mesh: Any, elements: np.ndarray | None = None) -> np.ndarray:
    """Volumes of (a subset of) the tetrahedra of ``mesh`` (length units cubed)."""
    t = mesh.t if elements is None else mesh.t[:, elements]
    p = mesh.p
    a = p[:, t[1]] - p[:, t[0]]
    b = p[:, t[2]] - p[:, t[0]]
    c = p[:, t[3]] - p[:, t[0]]
    return np.abs(np.einsum("ij,ij->j", a, np.cross(b, c, axis=0))) / 6.0

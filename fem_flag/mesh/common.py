"""Shared machinery for the gmsh-based mesh builders.

This module contains everything the individual builders (:mod:`.helix`,
:mod:`.spheroid`) have in common:

* :func:`gmsh_session` -- a context manager owning a gmsh model;
* :func:`add_distance_threshold` -- the ``Distance`` + ``Threshold`` size field
  ``h(d) = min(h_far, h_body + growth * d)``;
* :func:`cached_build` -- the hash-keyed on-disk cache (``.msh`` + ``.json``);
* :func:`load_msh` -- conversion of a gmsh ``.msh`` file into a
  :class:`skfem.MeshTet` with named subdomains and boundaries;
* :func:`periodic_node_pairs` -- matching of the nodes of the two x faces of a
  periodic mesh;
* :class:`BodyMesh` -- the result object returned by all builders.

All lengths are in units of ``1/k`` (the inverse helix wavenumber), i.e. the
same units as the scene parameters.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .base import BodyMesh, require, require_positive, validate_sizes  # noqa: F401
from .cache import cache_key, cached_build, default_cache_dir  # noqa: F401

logger = logging.getLogger(__name__)

#: Padding (length units) used for bounding-box entity queries.  OCC bounding
#: boxes of planar faces are exact up to ~1e-7; 1e-3 is far below any mesh
#: size we use yet far above the CAD noise.
BBOX_PAD = 1e-3



# --------------------------------------------------------------------------
# gmsh session
# --------------------------------------------------------------------------
@contextlib.contextmanager
def gmsh_session(name: str, threads: int | None = None) -> Iterator[Any]:
    """Context manager giving a fresh gmsh model.

    Initialises gmsh if needed (and finalises it on exit in that case),
    silences the terminal output and forwards gmsh's messages to this
    module's logger at DEBUG level (warnings/errors at INFO).  If gmsh was
    already initialised by the caller, a new model is added and removed on
    exit and gmsh is left initialised.

    Parameters
    ----------
    name : str
        Name of the gmsh model.
    threads : int, optional
        ``General.NumThreads``; default: number of CPUs (at most 4).

    Yields
    ------
    module
        The ``gmsh`` module, with ``name`` as current model.
    """
    import gmsh

    owner = not gmsh.isInitialized()
    if owner:
        # interruptible=False: gmsh must not install a SIGINT handler (we may
        # not be in the main thread, and pytest/Ctrl-C should keep working)
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    if threads is None:
        threads = max(1, min(4, os.cpu_count() or 1))
    gmsh.option.setNumber("General.NumThreads", threads)
    gmsh.logger.start()
    gmsh.model.add(name)
    try:
        yield gmsh
    finally:
        try:
            for msg in gmsh.logger.get():
                if msg.startswith(("Warning", "Error")):
                    logger.info("gmsh: %s", msg)
                else:
                    logger.debug("gmsh: %s", msg)
            gmsh.logger.stop()
        finally:
            gmsh.model.remove()
            if owner:
                gmsh.finalize()


def set_common_mesh_options(gmsh: Any, algorithm3d: int = 10) -> None:
    """Set the meshing options shared by all builders.

    Sizes come only from the background field; linear tets; Frontal-Delaunay
    2D, HXT 3D (parallel, fastest here, and with gmsh's default optimiser its
    minimum quality beats Delaunay + Netgen).

    Parameters
    ----------
    gmsh : module
        The gmsh module (inside :func:`gmsh_session`).
    algorithm3d : int
        ``Mesh.Algorithm3D`` (1 = Delaunay, 10 = HXT).  HXT is not bitwise
        reproducible with several threads; cached meshes are.
    """
    opts = {
        "Mesh.MeshSizeExtendFromBoundary": 0,
        "Mesh.MeshSizeFromPoints": 0,
        "Mesh.MeshSizeFromCurvature": 0,
        "Mesh.Algorithm": 6,  # Frontal-Delaunay 2D
        "Mesh.Algorithm3D": algorithm3d,
        "Mesh.ElementOrder": 1,
        "Mesh.Optimize": 1,
        "Mesh.OptimizeNetgen": 0,  # run explicitly after generate()
        "Mesh.MshFileVersion": 4.1,
        "Mesh.Binary": 1,
        "Mesh.SaveAll": 0,
    }
    for k, v in opts.items():
        gmsh.option.setNumber(k, v)


def add_distance_threshold(
    gmsh: Any,
    *,
    h_body: float,
    h_far: float,
    growth: float,
    surfaces: Sequence[int] = (),
    curves: Sequence[int] = (),
    sampling: int = 100,
    dist_offset: float = 0.0,
    distance_field: int | None = None,
) -> int:
    """Install the background size field ``min(h_far, h_body + growth*d)``.

    ``d`` is the distance to the body surface: either an existing field
    ``distance_field`` (e.g. an analytic ``MathEval``), or a gmsh
    ``Distance`` field to ``surfaces``/``curves`` (``sampling`` points per
    parametric direction), minus ``dist_offset``.  The ``curves`` +
    ``dist_offset`` variant is used for tubes: distance to the centreline
    minus the tube radius is the exact distance to the tube surface, and
    curve distances are cheap (surface distances are slow in gmsh 4.15:
    ~1 s per 1D mesh even at low sampling).  Where ``d <= 0`` (inside the
    body) the size is ``h_body``.

    Parameters
    ----------
    gmsh : module
        The gmsh module (inside :func:`gmsh_session`).
    h_body, h_far : float
        Element size at the body and far away (length units).
    growth : float
        Size increase per unit distance (dimensionless).
    surfaces, curves : sequence of int
        Entity tags the distance is measured to (if no ``distance_field``).
    sampling : int
        ``Distance.Sampling``.
    dist_offset : float
        Distance (length units) at which the growth starts.
    distance_field : int, optional
        Tag of a field giving the distance (length units).

    Returns
    -------
    int
        The tag of the background field.
    """
    f = gmsh.model.mesh.field
    if distance_field is None:
        fd = f.add("Distance")
        if surfaces:
            f.setNumbers(fd, "SurfacesList", list(surfaces))
        if curves:
            f.setNumbers(fd, "CurvesList", list(curves))
        f.setNumber(fd, "Sampling", int(sampling))
    else:
        fd = distance_field
    ft = f.add("Threshold")
    f.setNumber(ft, "InField", fd)
    f.setNumber(ft, "SizeMin", h_body)
    f.setNumber(ft, "SizeMax", h_far)
    f.setNumber(ft, "DistMin", dist_offset)
    f.setNumber(ft, "DistMax", dist_offset + (h_far - h_body) / growth)
    f.setNumber(ft, "Sigmoid", 0)  # linear ramp
    f.setAsBackgroundMesh(ft)
    return ft


def surfaces_on_plane(gmsh: Any, axis: int, value: float, bounds: Sequence[Sequence[float]]) -> list[int]:
    """Tags of the surfaces lying in the plane ``x[axis] == value``.

    Parameters
    ----------
    gmsh : module
        The gmsh module (synchronised OCC model).
    axis : int
        0, 1 or 2 for x, y, z.
    value : float
        Plane position (length units).
    bounds : sequence
        ``((xmin, xmax), (ymin, ymax), (zmin, zmax))`` of the domain.

    Returns
    -------
    list of int
    """
    lo = [b[0] - BBOX_PAD for b in bounds]
    hi = [b[1] + BBOX_PAD for b in bounds]
    lo[axis] = value - BBOX_PAD
    hi[axis] = value + BBOX_PAD
    ents = gmsh.model.getEntitiesInBoundingBox(*lo, *hi, 2)
    return sorted(t for _, t in ents)


def match_periodic_surfaces(
    gmsh: Any, masters: Sequence[int], slaves: Sequence[int], shift: Sequence[float], tol: float = 1e-4
) -> list[tuple[int, int]]:
    """Pair slave surfaces with master surfaces translated by ``shift``.

    Surfaces are paired by area and centre of mass (OCC bounding boxes of
    curved faces are too loose for this).

    Parameters
    ----------
    gmsh : module
        The gmsh module (synchronised OCC model).
    masters, slaves : sequence of int
        Surface tags.
    shift : sequence of float
        Translation vector master -> slave (length units).
    tol : float
        Absolute tolerance (length units) on area, centre of mass and
        boundary-vertex positions.  The swept helical tube is periodic only
        up to OCC's sweep approximation (~1e-5), hence the loose value.

    Returns
    -------
    list of (slave, master)

    Raises
    ------
    RuntimeError
        If a slave has no matching master.
    """
    occ = gmsh.model.occ

    def signature(tag: int) -> np.ndarray:
        return np.array([*occ.getCenterOfMass(2, tag), occ.getMass(2, tag)])

    msig = {m: signature(m) for m in masters}
    pairs = []
    shift4 = np.array([*shift, 0.0])
    for s in slaves:
        ss = signature(s) - shift4
        best = min(msig, key=lambda m: np.abs(msig[m] - ss).max())
        err = np.abs(msig[best] - ss).max()
        if err > tol:
            raise RuntimeError(f"periodic faces do not match: surface {s} has no translated twin (error {err:.3g})")
        pairs.append((s, best))
    if len({m for _, m in pairs}) != len(pairs) or len(pairs) != len(masters):
        raise RuntimeError("periodic faces do not match one-to-one")

    # gmsh pairs the boundary vertices of slave and master within
    # Geometry.Tolerance * (model size).  OCC approximates swept surfaces
    # (addPipe) to ~1e-5, so measure the actual mismatch and widen the
    # tolerance for the setPeriodic calls only.
    def vertices(tags: Sequence[int]) -> np.ndarray:
        pts = [
            gmsh.model.getValue(0, v, [])
            for t in tags
            for _, v in gmsh.model.getBoundary([(2, t)], combined=False, recursive=True)
        ]
        return np.asarray(pts, dtype=float).reshape(-1, 3)

    vm = vertices(masters) + np.asarray(shift, dtype=float)
    vs = vertices(slaves)
    mismatch = float(np.linalg.norm(vs[:, None] - vm[None], axis=2).min(axis=1).max()) if len(vs) else 0.0
    if mismatch > tol:
        raise RuntimeError(f"periodic faces do not match: boundary vertices differ by {mismatch:.3g} > {tol:.3g}")
    xmin, ymin, zmin, xmax, ymax, zmax = gmsh.model.getBoundingBox(-1, -1)
    size = float(np.linalg.norm([xmax - xmin, ymax - ymin, zmax - zmin]))
    old_tol = gmsh.option.getNumber("Geometry.Tolerance")
    gmsh.option.setNumber("Geometry.Tolerance", max(old_tol, 10.0 * mismatch / size))
    logger.debug("periodic vertex mismatch %.3g, Geometry.Tolerance %.3g", mismatch, 10.0 * mismatch / size)
    try:
        affine = [1, 0, 0, shift[0], 0, 1, 0, shift[1], 0, 0, 1, shift[2], 0, 0, 0, 1]
        for s, m in pairs:
            gmsh.model.mesh.setPeriodic(2, [s], [m], affine)
    finally:
        gmsh.option.setNumber("Geometry.Tolerance", old_tol)
    return pairs


def generate_and_optimize(gmsh: Any, methods: Sequence[str] = ("Relocate3D",)) -> None:
    """Generate the 3D mesh and run extra optimisation passes.

    gmsh's default tet optimiser (``Mesh.Optimize``) runs inside
    ``generate``; ``methods`` are then applied in order with
    ``gmsh.model.mesh.optimize``.

    Parameters
    ----------
    gmsh : module
        The gmsh module with a fully set-up model.
    methods : sequence of str
        Extra optimisers, e.g. ``"Relocate3D"`` (cheap node smoothing) or
        ``"Netgen"`` (better mean quality, but ~2x the meshing time and, on
        HXT meshes, slightly worse minimum quality).
    """
    t0 = time.perf_counter()
    gmsh.model.mesh.generate(3)
    times = [f"generate {time.perf_counter() - t0:.2f}s"]
    for m in methods:
        t1 = time.perf_counter()
        gmsh.model.mesh.optimize(m)
        times.append(f"{m} {time.perf_counter() - t1:.2f}s")
    logger.debug("gmsh %s", ", ".join(times))


def snap_periodic_nodes(gmsh: Any) -> float:
    """Move every periodic slave node exactly onto its transformed master.

    gmsh copies the master mesh onto the slave entities but then re-projects
    the nodes onto the slave CAD entities; for only nearly periodic CAD (the
    swept helical tube) this leaves ~1e-6 mismatches.  Snapping makes the
    periodicity exact (to round-off) so that DOFs can be merged by position.

    Parameters
    ----------
    gmsh : module
        The gmsh module with a generated mesh.

    Returns
    -------
    float
        The largest node displacement applied (length units).
    """
    tags, coords, _ = gmsh.model.mesh.getNodes()
    xyz = dict(zip(tags.tolist(), coords.reshape(-1, 3)))
    moved = 0.0
    done = set()
    for dim in (0, 1, 2):
        for _, tag in gmsh.model.getEntities(dim):
            master, slaves, masters, affine = gmsh.model.mesh.getPeriodicNodes(dim, tag)
            if master == tag or len(slaves) == 0:
                continue
            A = np.asarray(affine, dtype=float).reshape(4, 4)
            for sn, mn in zip(slaves.tolist(), masters.tolist()):
                if sn in done:
                    continue
                target = A[:3, :3] @ xyz[mn] + A[:3, 3]
                moved = max(moved, float(np.abs(target - xyz[sn]).max()))
                gmsh.model.mesh.setNode(sn, target.tolist(), [])
                done.add(sn)
    logger.debug("snapped %d periodic nodes, max displacement %.3g", len(done), moved)
    return moved


def tet_quality(gmsh: Any) -> tuple[float, float]:
    """Minimum and mean ``minSICN`` quality of all tetrahedra of the model.

    Returns
    -------
    tuple of float
        ``(min_sicn, mean_sicn)``; SICN is 1 for a regular tet, <= 0 for
        inverted ones.
    """
    qs = []
    for dim, tag in gmsh.model.getEntities(3):
        types, tags, _ = gmsh.model.mesh.getElements(dim, tag)
        for et, tg in zip(types, tags):
            if len(tg):
                qs.append(np.asarray(gmsh.model.mesh.getElementQualities(tg, "minSICN")))
    q = np.concatenate(qs) if qs else np.zeros(1)
    return float(q.min()), float(q.mean())


# --------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------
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


def read_physical_blocks(path, cell_type: str, facet_type: str):
    """Read a gmsh file and sort its element blocks: returns (meshio mesh, {(dim, tag): name},
    cell blocks, their physical tags, facet blocks, their physical tags) for meshio element types
    ``cell_type`` ("tetra", "triangle") and ``facet_type`` ("triangle", "line").

    Uses meshio's gmsh reader directly: ``meshio.read()`` tries other ".msh" formats first
    (printing their errors) and calls sys.exit on failure.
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


# --------------------------------------------------------------------------
# periodicity
# --------------------------------------------------------------------------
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
        If the node sets of the two faces do not match one-to-one.
    """
    from scipy.spatial import cKDTree

    p = np.asarray(getattr(mesh, "p", mesh), dtype=float)
    if p.ndim != 2 or p.shape[0] != 3:
        raise ValueError("mesh: expected node coordinates of shape (3, n)")
    period = require_positive("period", period)
    atol = tol * max(1.0, period)
    x0 = p[0].min()
    x1 = x0 + period
    if abs(p[0].max() - x1) > atol:
        raise ValueError(f"period: mesh x-extent {p[0].max() - x0:.12g} differs from period {period:.12g}")
    i_min = np.flatnonzero(np.abs(p[0] - x0) <= atol)
    i_max = np.flatnonzero(np.abs(p[0] - x1) <= atol)
    if len(i_min) != len(i_max):
        raise ValueError(
            f"periodic faces do not match: {len(i_min)} nodes on x={x0:.6g}, {len(i_max)} on x={x1:.6g}"
        )
    if len(i_min) == 0:
        raise ValueError("periodic faces do not match: no nodes on the x faces")
    tree = cKDTree(p[1:, i_max].T)
    dist, j = tree.query(p[1:, i_min].T)
    if dist.max() > atol or len(np.unique(j)) != len(j):
        n_bad = int((dist > atol).sum())
        raise ValueError(
            f"periodic faces do not match: {n_bad} of {len(i_min)} nodes have no twin "
            f"(max (y,z) mismatch {dist.max():.3g} > tol {atol:.3g})"
        )
    return i_min, i_max[j]


def mesh_stats(mesh: Any) -> dict:
    """Cell/node counts of a loaded :class:`skfem.MeshTet`."""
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

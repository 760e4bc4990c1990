"""The gmsh steps the 3-D builders (:mod:`.helix`, :mod:`.spheroid`) share.

* :func:`gmsh_session` -- a context manager owning a gmsh model;
* :func:`set_common_mesh_options` -- the meshing options of all builders;
* :func:`add_distance_threshold` -- the ``Distance`` + ``Threshold`` size field
  ``h(d) = min(h_far, h_body + growth * d)``;
* :func:`surfaces_on_plane`, :func:`match_periodic_surfaces` -- finding the
  faces of the box and pairing the two x faces for a periodic mesh;
* :func:`generate_and_optimize`, :func:`snap_periodic_nodes`,
  :func:`tet_quality` -- meshing, exact periodicity of the nodes, quality.

All lengths are in units of ``1/k`` (the inverse helix wavenumber), i.e. the
same units as the scene parameters.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from ..errors import MeshError

logger = logging.getLogger(__name__)

#: Padding (length units) used for bounding-box entity queries.  OCC bounding
#: boxes of planar faces are exact up to ~1e-7; 1e-3 is far below any mesh
#: size we use yet far above the CAD noise.
BBOX_PAD = 1e-3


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
    interior_growth: float = 0.0,
    interior_depth: float = 0.0,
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
    body) the size is ``h_body``, or with ``interior_growth`` = g_in > 0 it grows inwards,
    ``h_body + g_in·|d|`` down to the depth ``interior_depth`` (the body's half-thickness): the
    penalty needs only the rigid motion inside, which P2 holds exactly on any cell size, so the
    interior cells are unknowns that buy nothing (half the unknowns of the default helix).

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
    interior_growth : float
        Size increase per unit depth inside the body (dimensionless; 0: ``h_body`` throughout).
    interior_depth : float
        Largest depth of the body below its surface (length units), where the growth stops.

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
    if interior_growth > 0 and interior_depth > 0:
        # inside: h_body at the surface (d = dist_offset) rising to h_body + g_in·depth at the
        # deepest point; outside this ramp is h_body, below the exterior one, so the max is right
        fi = f.add("Threshold")
        f.setNumber(fi, "InField", fd)
        f.setNumber(fi, "SizeMin", min(h_far, h_body + interior_growth * interior_depth))
        f.setNumber(fi, "SizeMax", h_body)
        f.setNumber(fi, "DistMin", dist_offset - interior_depth)
        f.setNumber(fi, "DistMax", dist_offset)
        f.setNumber(fi, "Sigmoid", 0)
        fm = f.add("Max")
        f.setNumbers(fm, "FieldsList", [ft, fi])
        ft = fm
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
    try:
        gmsh.model.mesh.generate(3)
    except Exception as err:  # noqa: BLE001  (gmsh raises a bare Exception with its last error)
        if gmsh.option.getNumber("Mesh.Algorithm3D") != 10:
            raise MeshError(f"gmsh could not mesh the volume ({err})") from None
        # HXT fails on some thin bodies (measured: the spheroid [1, 0.05] at h_body 0.025, "HXT 3D
        # mesh failed"); gmsh's Delaunay meshes the same surface mesh
        logger.warning("HXT 3-D meshing failed (%s); retrying with gmsh's Delaunay", err)
        gmsh.model.mesh.clear()
        gmsh.option.setNumber("Mesh.Algorithm3D", 1)
        try:
            gmsh.model.mesh.generate(3)
        except Exception as err2:  # noqa: BLE001
            raise MeshError(f"gmsh could not mesh the volume (HXT: {err}; Delaunay: {err2})") from None
        if not len(gmsh.model.mesh.getElementTypes(3)):
            raise MeshError(f"gmsh could not mesh the volume (HXT: {err}; Delaunay: no tetrahedra)")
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

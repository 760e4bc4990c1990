"""Mesh of a spheroidal cell body in a box or a coaxial tube.

Geometry (lengths in units of ``1/k``): the spheroid
``(x/b)^2 + (y/a)^2 + (z/a)^2 <= 1`` centred at the origin (``b`` along x,
``a`` in y and z), inside either

* ``outer="box"``: ``[-Lx/2, Lx/2] x [-Ly/2, Ly/2] x [-Lz/2, Lz/2]`` with
  surfaces ``'xmin','xmax','ymin','ymax','zmin','zmax'``, or
* ``outer="tube"``: the cylinder of radius ``Ly/2`` (``Lz`` must equal
  ``Ly``) along x, ``x in [-Lx/2, Lx/2]``, with surfaces ``'xmin','xmax',
  'wall'``.

With ``periodic=True`` (rotation scenes) the mesh of ``x = Lx/2`` is the
translated copy of the mesh of ``x = -Lx/2``; with ``periodic=False``
(translation scenes) the x ends are independent open boundaries.

Construction (OpenCASCADE): the half ellipse ``(x/b)^2 + (y/a)^2 = 1``,
``y >= 0``, closed by the x axis, revolved about x (an exact surface of
revolution with its poles on the x axis), fragmented with the outer solid.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from pathlib import Path

from .base import BodyMesh, require, require_positive, validate_sizes
from .cache import cached_build
from .gmsh_tools import (
    add_distance_threshold,
    generate_and_optimize,
    gmsh_session,
    match_periodic_surfaces,
    set_common_mesh_options,
    snap_periodic_nodes,
    surfaces_on_plane,
    tet_quality,
)
from .loaders import load_msh, mesh_stats

logger = logging.getLogger(__name__)

#: Bump when the generated mesh changes for the same parameters.
BUILDER_VERSION = 1

_OUTERS = ("box", "tube")


def _semi_axes(semi_axes: Sequence[float]) -> tuple[float, float]:
    try:
        b, a = semi_axes
    except (TypeError, ValueError):
        raise ValueError(f"semi_axes: expected [b, a] (b along x, a in y and z), got {semi_axes!r}") from None
    return require_positive("semi_axes[0] (b)", b), require_positive("semi_axes[1] (a)", a)


def spheroid_volume(semi_axes: Sequence[float]) -> float:
    """Exact spheroid volume.

    Parameters
    ----------
    semi_axes : (b, a)
        Semi-axis along x and the equatorial semi-axis (length units).

    Returns
    -------
    float
        ``4/3 pi a^2 b`` (length units cubed).
    """
    b, a = _semi_axes(semi_axes)
    return 4.0 / 3.0 * math.pi * a * a * b


def _validate(semi_axes, box, outer, periodic, h_body, h_far, growth):
    b, a = _semi_axes(semi_axes)
    try:
        lx, ly, lz = box
    except (TypeError, ValueError):
        raise ValueError(f"box: expected [Lx, Ly, Lz], got {box!r}") from None
    lx = require_positive("box[0] (Lx)", lx)
    ly = require_positive("box[1] (Ly)", ly)
    lz = require_positive("box[2] (Lz)", lz)
    require(outer in _OUTERS, "outer", f"must be one of {_OUTERS}, got {outer!r}")
    require(isinstance(periodic, bool), "periodic", f"must be a bool, got {periodic!r}")
    h_body, h_far, growth = validate_sizes(h_body, h_far, growth)
    require(
        h_body <= min(a, b), "h_body", f"must be <= the smaller semi-axis ({min(a, b)}) to resolve the body, got {h_body}"
    )
    require(lx / 2 >= b + h_body, "box[0] (Lx)", f"need Lx/2 >= b + h_body = {b + h_body:.6g}, got {lx / 2:.6g}")
    if outer == "tube":
        require(abs(ly - lz) <= 1e-12 * ly, "box", f"outer='tube' needs Ly == Lz (tube diameter), got {ly}, {lz}")
    require(ly / 2 >= a + h_body, "box[1] (Ly)", f"need Ly/2 >= a + h_body = {a + h_body:.6g}, got {ly / 2:.6g}")
    require(lz / 2 >= a + h_body, "box[2] (Lz)", f"need Lz/2 >= a + h_body = {a + h_body:.6g}, got {lz / 2:.6g}")
    return b, a, lx, ly, lz, h_body, h_far, growth


def _distance_field(gmsh, b: float, a: float) -> int:
    """Analytic approximation of the distance to the spheroid surface.

    ``max(S, |p| - max(a, b))`` with the first-order (Sampson-type) estimate
    ``S = (r - 1) / |grad r|``, ``r^2 = x^2/b^2 + (y^2 + z^2)/a^2``.  ``S`` is
    exact on the surface (to second order in the distance) and on the
    coordinate axes; elsewhere it underestimates the distance (by up to ~40%
    far away for ``b/a ~ 3``), which only makes the mesh a little finer than
    asked for; ``|p| - max(a, b)`` is a lower bound fixing the far field.
    Negative inside the body.  (gmsh's surface ``Distance`` field is ~10x
    slower here.)

    Returns
    -------
    int
        Field tag.
    """
    f = gmsh.model.mesh.field
    q = f"(x*x/{b * b!r} + (y*y + z*z)/{a * a!r})"
    g = f"(x*x/{b**4!r} + (y*y + z*z)/{a**4!r})"
    fs = f.add("MathEval")
    f.setString(fs, "F", f"(Sqrt({q}) - 1)*Sqrt({q})/Sqrt({g} + 1e-30)")
    fp = f.add("MathEval")
    f.setString(fp, "F", f"Sqrt(x*x + y*y + z*z) - {max(a, b)!r}")
    fm = f.add("Max")
    f.setNumbers(fm, "FieldsList", [fs, fp])
    return fm


def _bounds(lx: float, ly: float, lz: float, outer: str) -> tuple:
    if outer == "tube":
        return ((-lx / 2, lx / 2), (-ly / 2, ly / 2), (-ly / 2, ly / 2))
    return ((-lx / 2, lx / 2), (-ly / 2, ly / 2), (-lz / 2, lz / 2))


def _build(tmp: Path, b, a, lx, ly, lz, outer, periodic, h_body, h_far, growth, interior_growth=0.0) -> dict:
    t0 = time.perf_counter()
    bounds = _bounds(lx, ly, lz, outer)
    with gmsh_session("spheroid") as gmsh:
        occ = gmsh.model.occ
        # exact surface of revolution about x (poles on the x axis): a
        # dilated OCC sphere becomes a BSpline surface whose Frontal-Delaunay
        # surface mesh fails in gmsh 4.15
        arc = occ.addEllipse(0.0, 0.0, 0.0, b, a, angle1=0.0, angle2=math.pi) if b >= a else None
        if arc is None:  # oblate: OCC ellipses need major >= minor radius
            arc = occ.addEllipse(0.0, 0.0, 0.0, a, b, angle1=-math.pi / 2, angle2=math.pi / 2)
            occ.rotate([(1, arc)], 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, math.pi / 2)
        occ.synchronize()
        _, ends = gmsh.model.getAdjacencies(1, arc)
        axis_line = occ.addLine(ends[1], ends[0])
        section = occ.addPlaneSurface([occ.addCurveLoop([arc, axis_line])])
        rev = occ.revolve([(2, section)], 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0 * math.pi)
        sph = next(t for d, t in rev if d == 3)
        if outer == "box":
            out = occ.addBox(-lx / 2, -ly / 2, -lz / 2, lx, ly, lz)
        else:
            out = occ.addCylinder(-lx / 2, 0.0, 0.0, lx, 0.0, 0.0, ly / 2)
        occ.fragment([(3, out)], [(3, sph)])
        occ.synchronize()

        vols = [t for _, t in gmsh.model.getEntities(3)]
        if len(vols) != 2:
            raise RuntimeError(f"spheroid geometry: expected 2 volumes after fragment, got {len(vols)}")
        exact = 4.0 / 3.0 * math.pi * a * a * b
        body = min(vols, key=lambda v: abs(occ.getMass(3, v) - exact))
        fluid = next(v for v in vols if v != body)
        vb = occ.getMass(3, body)
        if abs(vb - exact) > 1e-6 * exact:
            raise RuntimeError(f"spheroid geometry: CAD body volume {vb:.10g} differs from exact {exact:.10g}")

        groups = {}
        groups["interface"] = sorted(t for _, t in gmsh.model.getBoundary([(3, body)], oriented=False))
        groups["xmin"] = surfaces_on_plane(gmsh, 0, bounds[0][0], bounds)
        groups["xmax"] = surfaces_on_plane(gmsh, 0, bounds[0][1], bounds)
        if outer == "box":
            for axis, ax in ((1, "y"), (2, "z")):
                groups[f"{ax}min"] = surfaces_on_plane(gmsh, axis, bounds[axis][0], bounds)
                groups[f"{ax}max"] = surfaces_on_plane(gmsh, axis, bounds[axis][1], bounds)
        else:
            taken = {t for v in groups.values() for t in v}
            groups["wall"] = sorted(
                t for _, t in gmsh.model.getBoundary([(3, fluid)], oriented=False) if t not in taken
            )
        if any(len(v) == 0 for v in groups.values()) or len(groups["xmin"]) != 1 or len(groups["xmax"]) != 1:
            raise RuntimeError(f"spheroid geometry: unexpected face classification {groups}")
        if periodic:
            match_periodic_surfaces(gmsh, groups["xmin"], groups["xmax"], (lx, 0.0, 0.0))

        gmsh.model.addPhysicalGroup(3, [fluid], name="fluid")
        gmsh.model.addPhysicalGroup(3, [body], name="body")
        for name, tags in groups.items():
            gmsh.model.addPhysicalGroup(2, tags, name=name)

        set_common_mesh_options(gmsh)
        add_distance_threshold(
            gmsh, h_body=h_body, h_far=h_far, growth=growth, distance_field=_distance_field(gmsh, b, a),
            interior_growth=interior_growth, interior_depth=min(a, b),
        )
        generate_and_optimize(gmsh)
        if periodic:
            moved = snap_periodic_nodes(gmsh)
            if moved > 1e-2 * h_body:
                raise RuntimeError(f"spheroid mesh: periodic faces mismatch by {moved:.3g}")
        min_q, mean_q = tet_quality(gmsh)
        gmsh.write(str(tmp))
    return {"min_sicn": min_q, "mean_sicn": mean_q, "mesh_seconds": time.perf_counter() - t0}


def spheroid_mesh(
    semi_axes: Sequence[float],
    box: Sequence[float],
    outer: str,
    periodic: bool,
    h_body: float,
    h_far: float,
    growth: float = 0.5,
    cache_dir: Path | None = None,
    refresh: bool = False,
    interior_growth: float = 0.0,
) -> BodyMesh:
    """Tetrahedral mesh of a spheroid in a box or coaxial tube.

    Parameters
    ----------
    semi_axes : (b, a)
        Semi-axis along x and equatorial semi-axis (length units).
    box : (Lx, Ly, Lz)
        Domain size (length units), centred at the origin; for
        ``outer="tube"`` the tube radius is ``Ly/2`` and ``Lz == Ly``.
        Needs ``Lx/2 >= b + h_body`` and ``Ly/2, Lz/2 >= a + h_body``.
    outer : {"box", "tube"}
        Shape of the outer boundary.
    periodic : bool
        Make the x faces periodic (``period = Lx``).
    h_body : float
        Element size on and inside the body (length units),
        ``0 < h_body <= min(a, b)``.
    h_far : float
        Maximum element size (length units), ``>= h_body``.
    growth : float
        Size increase per unit distance from the body surface
        (dimensionless): ``h = min(h_far, h_body + growth * d)``.
    cache_dir : path, optional
        Mesh cache directory (see :func:`.cache.default_cache_dir`).
    refresh : bool
        Rebuild even if cached.
    interior_growth : float
        Size increase per unit depth inside the body (dimensionless, ≥ 0; 0: ``h_body``
        throughout; :func:`.gmsh_tools.add_distance_threshold`).

    Returns
    -------
    BodyMesh
        Subdomains ``'fluid'``, ``'body'``; boundaries ``'interface'``,
        ``'xmin'``, ``'xmax'`` and ``'ymin'..'zmax'`` (box) or ``'wall'``
        (tube); ``period = Lx`` if periodic else ``None``.

    Raises
    ------
    ValueError
        On invalid parameters (message starts with the parameter name).
    """
    b, a, lx, ly, lz, hb, hf, g = _validate(semi_axes, box, outer, periodic, h_body, h_far, growth)
    if outer == "tube":
        lz = ly
    params = {
        "semi_axes": [b, a],
        "box": [lx, ly, lz],
        "outer": outer,
        "periodic": periodic,
        "h_body": hb,
        "h_far": hf,
        "growth": g,
    }
    if not interior_growth >= 0:
        raise ValueError(f"interior_growth: must be >= 0, got {interior_growth}")
    if interior_growth:
        params["interior_growth"] = float(interior_growth)  # absent at 0: the cache keys stay
    built = {}

    def build(tmp: Path) -> dict:
        st = _build(tmp, b, a, lx, ly, lz, outer, periodic, hb, hf, g, interior_growth)
        built["mesh"] = load_msh(tmp)
        st.update(mesh_stats(built["mesh"]))
        return st

    path, stats = cached_build("spheroid", BUILDER_VERSION, params, build, cache_dir, refresh)
    mesh = built["mesh"] if "mesh" in built else load_msh(path)
    stats.update(mesh_stats(mesh))
    logger.info(
        "spheroid mesh %s: %d cells (%d body), %d nodes, min SICN %.3f, built in %.1fs%s",
        path.name, stats["cells"], stats["body_cells"], stats["nodes"], stats["min_sicn"],
        stats["mesh_seconds"], " (cached)" if stats["cached"] else "",
    )
    return BodyMesh(
        mesh=mesh,
        period=lx if periodic else None,
        path=path,
        stats=stats,
        bounds=_bounds(lx, ly, lz, outer),
    )

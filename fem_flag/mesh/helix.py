"""Periodic mesh of one pitch of a helical flagellar filament in a box.

Geometry (lengths in units of ``1/k``)::

    centreline  x(s) = (alpha s, R_h cos s, R_h sin s),   s in [0, 2 pi)
    alpha = cos(phi),  R_h = sin(phi),  phi = pitch_angle * pi

The filament is the tube of radius ``r_f`` around the centreline (the
parametrisation is by arclength, ``|dx/ds| = 1``).  The fluid box is
``x in [0, Lx]``, ``y, z in [-L/2, L/2]`` with ``Lx = 2 pi cos(phi)`` and is
periodic in x: the mesh of the face ``x = Lx`` is the translated copy of the
mesh of ``x = 0``.

Construction (OpenCASCADE): a disk of radius ``r_f`` is swept (Frenet frame,
which for a helix is periodic, so the seam of the pipe is helical and meets
both x faces at translated points) along an interpolating spline through
helix points with ``s`` in ``[-delta, 2 pi + delta]``, intersected with the
box and fragmented with it.  OCC approximates the swept surface, so the two
end faces are translates only to ~1e-5 (length units): the periodic face
pairing measures this mismatch and widens ``Geometry.Tolerance`` for the
``setPeriodic`` calls (see :func:`.gmsh_tools.match_periodic_surfaces`), and
after meshing every slave node is snapped exactly onto its translated
master (:func:`.gmsh_tools.snap_periodic_nodes`, moves ~1e-5).
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np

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

#: Spline points per radian of helix parameter (centreline deviation ~1e-8;
#: the end-face mismatch, ~1e-5, is dominated by OCC's pipe approximation
#: and does not improve with more points).
_POINTS_PER_RADIAN = 32


def helix_geometry(pitch_angle: float) -> tuple[float, float, float]:
    """Helix constants for a pitch angle.

    Parameters
    ----------
    pitch_angle : float
        ``phi / pi`` (dimensionless), in (0, 0.5).

    Returns
    -------
    (alpha, R_h, Lx) : tuple of float
        Axial speed ``cos(phi)``, helix radius ``sin(phi)`` and x-length of
        one pitch ``2 pi cos(phi)`` (length units).
    """
    pa = float(pitch_angle)
    require(math.isfinite(pa) and 0.0 < pa < 0.5, "pitch_angle", f"must be in (0, 0.5) (phi/pi), got {pitch_angle!r}")
    phi = pa * math.pi
    return math.cos(phi), math.sin(phi), 2.0 * math.pi * math.cos(phi)


def turn_separation(pitch_angle: float) -> float:
    """Closest distance between the centreline and its next turn.

    Minimum over ``Delta in [pi, 3 pi]`` of ``|x(s + Delta) - x(s)|``
    (length units).  The tube does not touch itself iff
    ``2 r_f < turn_separation``.

    Parameters
    ----------
    pitch_angle : float
        ``phi / pi``.

    Returns
    -------
    float
    """
    alpha, rh, _ = helix_geometry(pitch_angle)
    d = np.linspace(math.pi, 3.0 * math.pi, 20001)
    f = alpha**2 * d**2 + 2.0 * rh**2 * (1.0 - np.cos(d))
    return float(np.sqrt(f.min()))


def helix_volume(pitch_angle: float, filament_radius: float) -> float:
    """Exact volume of one pitch of the filament tube.

    Parameters
    ----------
    pitch_angle : float
        ``phi / pi`` (dimensionless).
    filament_radius : float
        Tube radius ``r_f`` (length units).

    Returns
    -------
    float
        ``pi r_f^2 * 2 pi`` (length units cubed): the arclength of one pitch
        is ``2 pi`` because ``|dx/ds| = 1`` (Pappus/tube formula, valid for
        ``r_f`` below the radius of curvature ``1/R_h``).
    """
    helix_geometry(pitch_angle)
    rf = require_positive("filament_radius", filament_radius)
    return math.pi * rf**2 * 2.0 * math.pi


def _validate(pitch_angle, filament_radius, lateral_size, h_body, h_far, growth):
    alpha, rh, lx = helix_geometry(pitch_angle)
    rf = require_positive("filament_radius", filament_radius)
    L = require_positive("lateral_size", lateral_size)
    h_body, h_far, growth = validate_sizes(h_body, h_far, growth)
    require(rf < rh, "filament_radius", f"must be < helix radius R_h = sin(phi) = {rh:.6g}, got {rf}")
    sep = turn_separation(pitch_angle)
    require(
        2.0 * rf + h_body <= sep,
        "filament_radius",
        f"tube touches its neighbouring turn: need 2 r_f + h_body <= {sep:.6g}, got {2 * rf + h_body:.6g}",
    )
    require(
        h_body <= rf,
        "h_body",
        f"must be <= filament_radius ({rf}) to resolve the cross-section, got {h_body}",
    )
    require(
        L / 2.0 >= rh + rf + h_body,
        "lateral_size",
        f"box too small: need lateral_size/2 >= R_h + r_f + h_body = {rh + rf + h_body:.6g}, got {L / 2.0:.6g}",
    )
    return alpha, rh, lx, rf, L, h_body, h_far, growth


def _build(tmp: Path, alpha, rh, lx, rf, L, h_body, h_far, growth, phase=0.0, interior_growth=0.0) -> dict:
    t0 = time.perf_counter()
    with gmsh_session("helix") as gmsh:
        occ = gmsh.model.occ
        # extension past the x faces: the end disk (perpendicular to the
        # tangent, x-extent +- r_f R_h) must lie entirely outside the box
        delta = rf * (rh + 1.0) / alpha
        n = max(160, math.ceil(_POINTS_PER_RADIAN * (2 * math.pi + 2 * delta)))
        s = np.linspace(-delta, 2 * math.pi + delta, n)
        pts = [occ.addPoint(alpha * si, rh * math.cos(si + phase), rh * math.sin(si + phase)) for si in s]
        spline = occ.addSpline(pts)
        wire = occ.addWire([spline])
        s0 = s[0]
        centre = (alpha * s0, rh * math.cos(s0 + phase), rh * math.sin(s0 + phase))
        tangent = [alpha, -rh * math.sin(s0 + phase), rh * math.cos(s0 + phase)]
        disk = occ.addDisk(*centre, rf, rf, zAxis=tangent)
        pipe = occ.addPipe([(2, disk)], wire, "Frenet")
        box = occ.addBox(0.0, -L / 2, -L / 2, lx, L, L)
        tube, _ = occ.intersect(pipe, [(3, box)], removeObject=True, removeTool=False)
        occ.fragment([(3, box)], tube)
        occ.remove([(1, spline)] + [(0, p) for p in pts], recursive=False)
        occ.remove([(2, disk)], recursive=True)
        # centreline for the size field, extended so that the distance is
        # also right near the x faces (it is the distance to the periodic
        # images of the filament there)
        dist_max = (h_far - h_body) / growth + rf
        ext = (dist_max + h_far) / alpha
        ns = max(200, math.ceil(8 * (2 * math.pi + 2 * ext)))
        sc = np.linspace(-ext, 2 * math.pi + ext, ns)
        cpts = [occ.addPoint(alpha * si, rh * math.cos(si + phase), rh * math.sin(si + phase)) for si in sc]
        centreline = occ.addSpline(cpts)
        occ.synchronize()
        occ.remove([(0, p) for p in cpts[1:-1]], recursive=False)
        occ.synchronize()

        vols = [t for _, t in gmsh.model.getEntities(3)]
        if len(vols) != 2:
            raise RuntimeError(f"helix geometry: expected 2 volumes after fragment, got {len(vols)}")
        exact = math.pi * rf**2 * 2 * math.pi
        body = min(vols, key=lambda v: abs(occ.getMass(3, v) - exact))
        fluid = next(v for v in vols if v != body)
        vb = occ.getMass(3, body)
        if abs(vb - exact) > 1e-3 * exact:
            raise RuntimeError(f"helix geometry: CAD body volume {vb:.8g} differs from exact {exact:.8g}")

        bounds = ((0.0, lx), (-L / 2, L / 2), (-L / 2, L / 2))
        groups = {}
        for axis, ax in enumerate("xyz"):
            groups[f"{ax}min"] = surfaces_on_plane(gmsh, axis, bounds[axis][0], bounds)
            groups[f"{ax}max"] = surfaces_on_plane(gmsh, axis, bounds[axis][1], bounds)
        on_box = {t for v in groups.values() for t in v}
        body_faces = [t for _, t in gmsh.model.getBoundary([(3, body)], oriented=False)]
        groups["interface"] = sorted(t for t in body_faces if t not in on_box)
        if len(groups["xmin"]) != 2 or len(groups["xmax"]) != 2 or not groups["interface"]:
            raise RuntimeError(f"helix geometry: unexpected face classification {groups}")
        match_periodic_surfaces(gmsh, groups["xmin"], groups["xmax"], (lx, 0.0, 0.0))

        gmsh.model.addPhysicalGroup(3, [fluid], name="fluid")
        gmsh.model.addPhysicalGroup(3, [body], name="body")
        for name, tags in groups.items():
            gmsh.model.addPhysicalGroup(2, tags, name=name)

        set_common_mesh_options(gmsh)
        arclength = 2 * math.pi + 2 * ext
        add_distance_threshold(
            gmsh,
            h_body=h_body,
            h_far=h_far,
            growth=growth,
            curves=[centreline],
            sampling=max(200, math.ceil(4 * arclength / h_body)),
            dist_offset=rf,
            interior_growth=interior_growth,
            interior_depth=rf,
        )
        generate_and_optimize(gmsh)
        moved = snap_periodic_nodes(gmsh)
        if moved > 1e-2 * h_body:
            raise RuntimeError(f"helix mesh: periodic faces mismatch by {moved:.3g} (CAD not periodic?)")
        min_q, mean_q = tet_quality(gmsh)
        gmsh.write(str(tmp))
    return {"min_sicn": min_q, "mean_sicn": mean_q, "mesh_seconds": time.perf_counter() - t0}


def helix_mesh(
    pitch_angle: float,
    filament_radius: float,
    lateral_size: float,
    h_body: float,
    h_far: float,
    growth: float = 0.5,
    cache_dir: Path | None = None,
    refresh: bool = False,
    shift: float = 0.0,
    interior_growth: float = 0.0,
) -> BodyMesh:
    """Periodic tetrahedral mesh of one pitch of a helical filament in a box.

    Parameters
    ----------
    pitch_angle : float
        ``phi / pi`` (dimensionless), in (0, 0.5); e.g. 0.27.
    filament_radius : float
        Tube radius ``r_f`` (length units, ``1/k``); ``0 < r_f < R_h`` and
        the tube must clear its neighbouring turn by ``h_body``.
    lateral_size : float
        Box edge ``L`` in y and z (length units); the box is
        ``[0, Lx] x [-L/2, L/2]^2`` with ``Lx = 2 pi cos(phi)``; needs
        ``L/2 >= R_h + r_f + h_body``.
    h_body : float
        Element size on and inside the filament (length units),
        ``0 < h_body <= r_f``.
    h_far : float
        Maximum element size (length units), ``>= h_body``.
    growth : float
        Size increase per unit distance from the filament surface
        (dimensionless): ``h = min(h_far, h_body + growth * d)``.
    cache_dir : path, optional
        Mesh cache directory (see :func:`.cache.default_cache_dir`).
    refresh : bool
        Rebuild even if cached.
    shift : float
        Translation of the helix along +x as a fraction of the pitch
        (dimensionless, [0, 1)); the box stays fixed.  By helical symmetry this
        equals a rotation by −2π·shift about x; physics must not change.
    interior_growth : float
        Size increase per unit depth inside the filament (dimensionless, ≥ 0; 0: ``h_body``
        throughout; :func:`.gmsh_tools.add_distance_threshold`).

    Returns
    -------
    BodyMesh
        Subdomains ``'fluid'``, ``'body'``; boundaries ``'xmin'``, ``'xmax'``
        (both include the filament's end faces), ``'ymin'``, ``'ymax'``,
        ``'zmin'``, ``'zmax'``, ``'interface'`` (the tube's lateral
        surface); ``period = Lx``.

    Raises
    ------
    ValueError
        On invalid parameters (message starts with the parameter name).
    """
    alpha, rh, lx, rf, L, hb, hf, g = _validate(pitch_angle, filament_radius, lateral_size, h_body, h_far, growth)
    params = {
        "pitch_angle": float(pitch_angle),
        "filament_radius": rf,
        "lateral_size": L,
        "h_body": hb,
        "h_far": hf,
        "growth": g,
    }
    if not 0.0 <= shift < 1.0:
        raise ValueError(f"shift: must be in [0, 1) (fraction of a pitch), got {shift}")
    if shift:
        params["shift"] = float(shift)
    if not interior_growth >= 0:
        raise ValueError(f"interior_growth: must be >= 0, got {interior_growth}")
    if interior_growth:
        params["interior_growth"] = float(interior_growth)  # absent at 0: the cache keys stay

    built = {}

    def build(tmp: Path) -> dict:
        st = _build(tmp, alpha, rh, lx, rf, L, hb, hf, g, phase=-2 * math.pi * shift, interior_growth=interior_growth)
        built["mesh"] = load_msh(tmp)
        st.update(mesh_stats(built["mesh"]))
        return st

    path, stats = cached_build("helix", BUILDER_VERSION, params, build, cache_dir, refresh)
    mesh = built["mesh"] if "mesh" in built else load_msh(path)
    stats.update(mesh_stats(mesh))
    logger.info(
        "helix mesh %s: %d cells (%d body), %d nodes, min SICN %.3f, built in %.1fs%s",
        path.name, stats["cells"], stats["body_cells"], stats["nodes"], stats["min_sicn"],
        stats["mesh_seconds"], " (cached)" if stats["cached"] else "",
    )
    return BodyMesh(
        mesh=mesh,
        period=lx,
        path=path,
        stats=stats,
        bounds=((0.0, lx), (-L / 2, L / 2), (-L / 2, L / 2)),
    )

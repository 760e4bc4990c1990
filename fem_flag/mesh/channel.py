"""2-D channel with a confined cylinder (the Oldroyd-B benchmark flow), gmsh triangles.

Geometry (lengths in units of the cylinder radius R unless R is given):
the channel x ∈ [−L_up, L_down], y ∈ [−H, H] with H = 2R (blockage R/H = 0.5)
minus the disk of radius R at the origin.  Named boundaries: ``'inlet'``
(x = −L_up), ``'outlet'`` (x = L_down), ``'walls'`` (y = ±H), ``'cylinder'``;
subdomain ``'fluid'`` (and ``'body'``, the disk, with ``fill=True``).

Mesh size: ``h(d) = min(h_far, h_cyl + growth·d)`` with d the distance to the
cylinder, and optionally ``h_wake`` in the wake strip R < x < R + wake_length,
|y| < R (where the Oldroyd-B stress boundary layer leaves the cylinder).
Meshes are cached by a hash of the parameters (:func:`.cache.cached_build`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path


from .base import require, require_positive
from .cache import cached_build
from .gmsh_tools import gmsh_session
from .loaders import load_msh_2d

logger = logging.getLogger(__name__)

BUILDER_VERSION = 1


@dataclass(frozen=True)
class ChannelMesh:
    """Result of :func:`cylinder_channel_mesh`.

    Attributes
    ----------
    mesh : skfem.MeshTri
        With ``mesh.boundaries`` {'inlet', 'outlet', 'walls', 'cylinder'} and
        ``mesh.subdomains`` {'fluid'}.
    radius, half_width, x_range : float, float, (float, float)
    path : Path
        Cached ``.msh`` file.
    stats : dict
    """

    mesh: object
    radius: float
    half_width: float
    x_range: tuple
    path: Path
    stats: dict = field(default_factory=dict)


def _build(tmp: Path, p: dict) -> dict:
    import time

    t0 = time.perf_counter()
    R, H, x0, x1 = p["radius"], p["half_width"], -p["upstream"], p["downstream"]
    with gmsh_session("channel", threads=1) as gmsh:
        occ = gmsh.model.occ
        rect = occ.addRectangle(x0, -H, 0.0, x1 - x0, 2 * H)
        disk = occ.addDisk(0.0, 0.0, 0.0, R, R)
        if p["fill"]:
            out, _ = occ.fragment([(2, rect)], [(2, disk)])
        else:
            out, _ = occ.cut([(2, rect)], [(2, disk)])
        occ.synchronize()
        surf, body = [], []
        for d, t in out:
            if d != 2:
                continue
            xa, ya, _, xb, yb, _ = gmsh.model.getBoundingBox(2, t)
            (body if (xb - xa) < 2.5 * R else surf).append(t)
        curves = gmsh.model.getBoundary([(2, s) for s in surf], oriented=False)
        groups = {"inlet": [], "outlet": [], "walls": [], "cylinder": []}
        eps = 1e-6 * R
        for _, c in curves:
            xa, ya, _, xb, yb, _ = gmsh.model.getBoundingBox(1, abs(c))
            if abs(xa - x0) < eps and abs(xb - x0) < eps:
                groups["inlet"].append(abs(c))
            elif abs(xa - x1) < eps and abs(xb - x1) < eps:
                groups["outlet"].append(abs(c))
            elif abs(abs(ya) - H) < eps and abs(abs(yb) - H) < eps:
                groups["walls"].append(abs(c))
            else:
                groups["cylinder"].append(abs(c))
        for k, v in groups.items():
            if not v:
                raise RuntimeError(f"channel mesh: no curve found for {k}")
            gmsh.model.addPhysicalGroup(1, sorted(set(v)), name=k)
        gmsh.model.addPhysicalGroup(2, surf, name="fluid")
        if body:
            gmsh.model.addPhysicalGroup(2, body, name="body")

        f = gmsh.model.mesh.field
        dist = f.add("Distance")
        f.setNumbers(dist, "CurvesList", groups["cylinder"])
        f.setNumber(dist, "Sampling", 400)
        thr = f.add("MathEval")
        f.setString(thr, "F", f"Min({p['h_far']}, {p['h_cyl']} + {p['growth']}*F{dist})")
        fields = [thr]
        if p["h_wake"] is not None:
            box = f.add("Box")
            f.setNumber(box, "VIn", p["h_wake"])
            f.setNumber(box, "VOut", p["h_far"])
            f.setNumber(box, "XMin", R * 0.9)
            f.setNumber(box, "XMax", R + p["wake_length"])
            f.setNumber(box, "YMin", -R)
            f.setNumber(box, "YMax", R)
            f.setNumber(box, "Thickness", 2 * R)
            fields.append(box)
        mn = f.add("Min")
        f.setNumbers(mn, "FieldsList", fields)
        f.setAsBackgroundMesh(mn)
        for k, v in {
            "Mesh.MeshSizeExtendFromBoundary": 0,
            "Mesh.MeshSizeFromPoints": 0,
            "Mesh.MeshSizeFromCurvature": 0,
            "Mesh.Algorithm": 6,
            "Mesh.ElementOrder": 1,
            "Mesh.MshFileVersion": 4.1,
            "Mesh.Binary": 1,
            "Mesh.SaveAll": 0,
        }.items():
            gmsh.option.setNumber(k, v)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(tmp))
        n_el = sum(len(t) for t in gmsh.model.mesh.getElements(2)[1])
    return {"cells": int(n_el), "mesh_seconds": time.perf_counter() - t0}


def cylinder_channel_mesh(
    *,
    radius: float = 1.0,
    half_width: float | None = None,
    upstream: float = 20.0,
    downstream: float = 30.0,
    h_cyl: float = 0.1,
    h_far: float = 0.5,
    growth: float = 0.3,
    h_wake: float | None = None,
    wake_length: float = 6.0,
    fill: bool = False,
    cache_dir=None,
    refresh: bool = False,
) -> ChannelMesh:
    """Triangulate the confined-cylinder channel (lengths are multiples of ``radius`` for
    ``upstream``, ``downstream``, ``wake_length``; sizes ``h_*`` are multiples of ``radius`` too).

    Parameters
    ----------
    radius : float
        Cylinder radius R.
    half_width : float, optional
        Channel half-width H (default 2R: the benchmark's blockage ratio 0.5).
    upstream, downstream : float
        Channel length before/after the cylinder centre, in units of R.
    h_cyl, h_far, growth : float
        Size at the cylinder, far size and growth per unit distance (units of R).
    h_wake : float, optional
        Size in the wake strip (units of R); default: no wake refinement.
    wake_length : float
        Length of the wake strip behind the cylinder (units of R).
    fill : bool
        Mesh the disk as well (subdomain ``'body'``, conforming; ``'cylinder'``
        is then an interior curve): for the penalty-body formulation.
    """
    R = require_positive("radius", radius)
    H = 2 * R if half_width is None else require_positive("half_width", half_width)
    require(H > R, "half_width", f"must exceed the radius {R}, got {H}")
    for name, v in (("upstream", upstream), ("downstream", downstream)):
        require(float(v) > 1.0, name, f"must be > 1 (units of R), got {v}")
    params = {
        "radius": R,
        "half_width": H,
        "upstream": upstream * R,
        "downstream": downstream * R,
        "h_cyl": require_positive("h_cyl", h_cyl) * R,
        "h_far": require_positive("h_far", h_far) * R,
        "growth": require_positive("growth", growth),
        "h_wake": None if h_wake is None else require_positive("h_wake", h_wake) * R,
        "wake_length": wake_length * R,
        "fill": bool(fill),
    }
    path, stats = cached_build("channel", BUILDER_VERSION, params, lambda tmp: _build(tmp, params), cache_dir, refresh)
    mesh = load_msh_2d(path)
    return ChannelMesh(mesh, R, H, (-params["upstream"], params["downstream"]), path, stats)

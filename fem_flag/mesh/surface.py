"""The body as a boundary: the fluid-only mesh and its curved (isoparametric P2) body surface.

The default method represents the rigid body by penalty forcing on its own cells
(:mod:`fem_flag.fem.stokes`): the body is a polyhedron inscribed in the true surface, so
quantities converge from below at second order in h_body.  Newtonian scenes can instead
(``flow.body = "surface"``) drop the body cells and impose u = u_B on the body surface
(:func:`fluid_only`); and (``mesh.curved = true``) move the mid-edge nodes of every body-surface
edge onto the exact surface (:func:`curve_interface`), so the surface is a piecewise quadratic
one (skfem's ``MeshTet2``; the P2 basis becomes isoparametric), third-order close to the exact
one instead of second-order.  Neither is for particles: the point locator of the dumbbell
engine assumes straight cells, and beads must be able to enter the body to be bounced back.

The exact surfaces (:func:`spheroid_projection`, :func:`helix_projection`) map points near the
surface onto it.  Lengths in units of ``1/k``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from typing import Callable

import numpy as np
from skfem import MeshTet2

from .base import BodyMesh

logger = logging.getLogger(__name__)

__all__ = ["curve_interface", "fluid_only", "helix_closest", "helix_projection", "spheroid_projection"]


def fluid_only(bm: BodyMesh) -> BodyMesh:
    """The mesh of the fluid subdomain alone; the body surface is its boundary ``'interface'``.

    Raises
    ------
    ValueError
        When the mesh has no ``'fluid'`` subdomain or no ``'interface'`` boundary.
    """
    m = bm.mesh
    if "fluid" not in (m.subdomains or {}) or "interface" not in (m.boundaries or {}):
        raise ValueError("flow.body = 'surface': the mesh needs a 'fluid' subdomain and an 'interface' boundary")
    fluid = m.restrict(m.subdomains["fluid"], skip_subdomains=True)
    stats = dict(bm.stats, cells=int(fluid.t.shape[1]), nodes=int(fluid.p.shape[1]), body_cells=0)
    return replace(bm, mesh=fluid, stats=stats)


def curve_interface(bm: BodyMesh, project: Callable[[np.ndarray], np.ndarray], sweeps: int = 60) -> BodyMesh:
    """Quadratic (``MeshTet2``) mesh whose body-surface mid-edge nodes lie on the exact surface.

    A body that crosses the periodic x faces (the helix) has surface edges in those planes; their
    nodes must stay in the plane (or the faces no longer match): they go onto the curve where the
    surface meets the plane by alternating projections (onto the surface, back into the plane;
    ``sweeps`` of them, which converge linearly for the transversal intersections here).

    Parameters
    ----------
    bm : BodyMesh
        A linear mesh with the boundary ``'interface'`` (the body surface).
    project : callable
        ``project(x)`` with x (3, n) points near the surface returns the (3, n) surface points.
    sweeps : int
        Alternating projections for nodes in a periodic x face.

    Returns
    -------
    BodyMesh
        The same cells, subdomains and boundaries; ``stats['curved_max_move']`` is the largest
        distance a mid-edge node moved (1/k).
    """
    m = bm.mesh
    quad = MeshTet2.from_mesh(m)
    nv = m.p.shape[1]
    edges = np.unique(m.f2e[:, m.boundaries["interface"]])
    x = quad.doflocs.copy()
    mid = x[:, nv + edges]
    on = project(mid)
    if bm.period is not None:
        x0 = float(m.p[0].min())
        for plane in (x0, x0 + bm.period):
            k = np.flatnonzero(np.abs(mid[0] - plane) < 1e-9 * bm.period)
            for _ in range(sweeps if k.size else 0):
                on[0, k] = plane
                on[:, k] = project(on[:, k])
            on[0, k] = plane
    moved = float(np.max(np.linalg.norm(on - mid, axis=0))) if edges.size else 0.0
    x[:, nv + edges] = on
    curved = MeshTet2(x, quad.t, _boundaries=m.boundaries, _subdomains=m.subdomains)
    logger.info("curved body surface: %d mid-edge nodes moved, by at most %.3g", edges.size, moved)
    return replace(bm, mesh=curved, stats=dict(bm.stats, curved_max_move=moved))


def spheroid_projection(b: float, a: float) -> Callable[[np.ndarray], np.ndarray]:
    """Points onto the spheroid (x/b)² + (y² + z²)/a² = 1 along the ray from its centre.

    The ray (not the normal) keeps a node of a fine edge within O(h²) of the edge's middle; the
    surface the quadratic cells interpolate is equally third-order close either way.
    """

    def project(x: np.ndarray) -> np.ndarray:
        q = np.sqrt(x[0] ** 2 / b**2 + (x[1] ** 2 + x[2] ** 2) / a**2)
        return x / q

    return project


def helix_closest(x: np.ndarray, alpha: float, R: float, phase: float = 0.0) -> np.ndarray:
    """Closest points C(s*) on the centreline C(s) = (α s, R cos(s + phase), R sin(s + phase)) of points x (3, n).

    s* solves (x − C(s))·C'(s) = 0: Newton from the point's own angle, unwrapped to the nearest turn
    of x/α (steps capped at 0.5, which keeps far points on their branch).

    Raises
    ------
    RuntimeError
        When the iteration does not converge.
    """
    th = np.arctan2(x[2], x[1]) - phase
    s = th + 2 * math.pi * np.round((x[0] / alpha - th) / (2 * math.pi))
    for _ in range(60):
        c, sn = np.cos(s + phase), np.sin(s + phase)
        d = np.vstack([x[0] - alpha * s, x[1] - R * c, x[2] - R * sn])
        g = -alpha * d[0] + R * sn * d[1] - R * c * d[2]  # −(x − C)·C'
        dg = alpha**2 + R**2 + R * c * d[1] + R * sn * d[2]  # its derivative in s
        step = np.clip(g / dg, -0.5, 0.5)
        s = s - step
        if np.max(np.abs(step), initial=0.0) < 1e-14:
            break
    else:
        raise RuntimeError("helix_closest: closest-point iteration did not converge")
    return np.vstack([alpha * s, R * np.cos(s + phase), R * np.sin(s + phase)])


def helix_projection(alpha: float, R: float, r_f: float, phase: float = 0.0) -> Callable[[np.ndarray], np.ndarray]:
    """Points onto the tube of radius r_f around C(s) = (α s, R cos(s + phase), R sin(s + phase)).

    Each point moves along x − C(s*) to distance r_f, C(s*) its closest centreline point
    (:func:`helix_closest`).
    """

    def project(x: np.ndarray) -> np.ndarray:
        centre = helix_closest(x, alpha, R, phase)
        d = x - centre
        return centre + r_f * d / np.linalg.norm(d, axis=0)

    return project

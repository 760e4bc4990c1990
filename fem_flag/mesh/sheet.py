"""One wavelength of a swimming sheet of finite thickness between two flat walls (2-D triangles).

Geometry, units 1/k (wavelength 2π), in the frame moving with the wave, where
the sheet's shape is steady::

    sheet (subdomain 'body'):  |y − b sin x| < d/2,      0 ≤ x < 2π (periodic)
    walls (boundary 'walls'):  y = ±H

The mesh is a mapped structured grid rather than a gmsh triangulation: in the
computational coordinates (x, η) the grid is a tensor product, and the map
y = η + b sin x · w(η) with w = 1 for |η| ≤ d/2 (smoothly to 0 at |η| = H)
makes the sheet's two surfaces mesh lines (the body is exactly conforming),
keeps the walls flat, and makes the x = 0 and x = 2π columns identical, so the
periodic dof merge is exact.  A thin sheet (the reference study's d k = 0.02π)
needs a fine spacing across it and only a moderate one along it, which a
tensor grid gives without the huge isotropic element counts an unstructured
mesher would need.

Spacing: ``h_body`` along x and, at most d/3, across the sheet; away from the
sheet the y spacing is min(h_far, h_in + growth·distance), the 3-D builders' rule.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from .base import require, require_positive

logger = logging.getLogger(__name__)

__all__ = ["SheetMesh", "sheet_mesh", "graded_layers", "validate"]


@dataclass(frozen=True)
class SheetMesh:
    """Result of :func:`sheet_mesh`.

    Attributes
    ----------
    mesh : skfem.MeshTri
        Boundaries {'walls', 'top', 'bottom'}, subdomains {'body', 'fluid'}.
    amplitude, thickness, half_height, period : float
        b, d, H and 2π (units 1/k).
    stats : dict
    """

    mesh: object
    amplitude: float
    thickness: float
    half_height: float
    period: float
    stats: dict = field(default_factory=dict)


def graded_layers(h0: float, h_far: float, growth: float, length: float) -> np.ndarray:
    """Cell edges from 0 to ``length`` with size h(s) = min(h_far, h0 + growth·s) at distance s.

    (The 3-D builders' rule: ``growth`` is the size increase per unit distance.)  The last
    cell is merged or stretched so that the edges end exactly at ``length``.
    """
    edges = [0.0]
    while edges[-1] < length:
        edges.append(edges[-1] + min(h_far, h0 + growth * edges[-1]))
    edges = np.asarray(edges)
    if len(edges) > 2 and (edges[-1] - length) > 0.5 * (edges[-1] - edges[-2]):
        edges = edges[:-1]
    edges[-1] = length
    return edges


def _blend(eta: np.ndarray, d: float, H: float) -> np.ndarray:
    """w(η): 1 in the sheet, a C¹ cosine ramp to 0 at the walls."""
    s = np.clip((np.abs(eta) - d / 2) / (H - d / 2), 0.0, 1.0)
    return 0.5 * (1 + np.cos(np.pi * s))


def validate(amplitude, thickness, half_height, h_body, h_far, growth) -> None:
    """The builder's rules, raised as ``ValueError('name: message')`` before any meshing."""
    require(amplitude >= 0, "amplitude", f"must be >= 0, got {amplitude}")
    require_positive("thickness", thickness)
    require_positive("half_height", half_height)
    require(2 * (amplitude + thickness) < half_height, "half_height",
            f"must exceed 2(b + d) = {2 * (amplitude + thickness):.3g}, got {half_height}")
    for name, v in (("h_body", h_body), ("h_far", h_far), ("growth", growth)):
        require_positive(name, v)
    require(h_far >= h_body, "h_far", f"must be >= h_body = {h_body}, got {h_far}")
    require(h_body < thickness, "h_body", f"must be below the sheet thickness {thickness:.4g}, got {h_body}")


def sheet_mesh(
    *,
    amplitude: float = 0.2,
    thickness: float = 0.02 * math.pi,
    half_height: float = 2 * math.pi,
    h_body: float = 0.04,
    h_far: float = 0.4,
    growth: float = 0.3,
) -> SheetMesh:
    """Triangulate one wavelength of the sheet (units 1/k; see the module docstring).

    Parameters
    ----------
    amplitude : float
        b k, in [0, half_height/2).
    thickness : float
        d k > 0.
    half_height : float
        Wall position H k; the disturbance of a sheet decays as e^{−k|y|}.
    h_body, h_far, growth : float
        Spacing along x (and the largest spacing across the sheet), the
        largest y spacing, and the y spacing's increase per unit distance from the sheet.
    """
    validate(amplitude, thickness, half_height, h_body, h_far, growth)
    b, d, H = float(amplitude), float(thickness), float(half_height)
    from skfem import MeshTri

    L = 2 * math.pi
    nx = max(8, int(math.ceil(L / h_body)))
    x = np.linspace(0.0, L, nx + 1)
    n_in = max(3, int(math.ceil(d / min(h_body, d / 3))))
    inside = np.linspace(-d / 2, d / 2, n_in + 1)
    h_in = d / n_in
    out = d / 2 + graded_layers(h_in, h_far, growth, H - d / 2)
    eta = np.concatenate([-out[::-1], inside[1:-1], out])
    m = MeshTri.init_tensor(x, eta)
    X, E = m.p
    Y = E + b * np.sin(X) * _blend(E, d, H)
    mesh = MeshTri(np.vstack([X, Y]), m.t)
    # the map keeps η-ordering, so the body is the cells whose η-centroid is inside the sheet
    eta_c = E[m.t].mean(axis=0)
    body = np.flatnonzero(np.abs(eta_c) < d / 2)
    fluid = np.flatnonzero(np.abs(eta_c) >= d / 2)
    tol = 1e-9 * H
    mesh = mesh.with_boundaries({
        "top": lambda p: p[1] > H - tol,
        "bottom": lambda p: p[1] < -H + tol,
        "walls": lambda p: np.abs(p[1]) > H - tol,
    }).with_subdomains({"body": body, "fluid": fluid})
    jac = np.abs(np.linalg.det(np.stack([mesh.p[:, mesh.t[1]] - mesh.p[:, mesh.t[0]],
                                         mesh.p[:, mesh.t[2]] - mesh.p[:, mesh.t[0]]], axis=-1).transpose(1, 0, 2)))
    require(jac.min() > 0, "amplitude", "the mapped mesh folded: lower the amplitude or refine")
    stats = {"cells": int(mesh.t.shape[1]), "nodes": int(mesh.p.shape[1]), "nx": nx,
             "layers_in_sheet": n_in, "layers": int(eta.size - 1), "body_cells": int(body.size)}
    logger.info("sheet mesh: %d triangles (%d × %d), %d in the sheet", stats["cells"], nx, eta.size - 1, body.size)
    return SheetMesh(mesh, b, d, H, L, stats)

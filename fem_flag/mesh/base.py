"""The result type of the 3-D mesh builders, :class:`BodyMesh`, and the checks of their inputs.

The checks raise ``ValueError('<name>: <message>')`` so that a caller (and a
test) can tell from the first word which parameter was wrong.  Lengths are in
units of ``1/k`` (the inverse helix wavenumber), as in the scene parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class BodyMesh:
    """A tetrahedral mesh of a fluid box containing one rigid body.

    Attributes
    ----------
    mesh : skfem.MeshTet
        Linear tetrahedral mesh.  ``mesh.subdomains`` maps ``'fluid'`` and
        ``'body'`` to element index arrays; ``mesh.boundaries`` maps the
        surface names (``'interface'``, ``'xmin'``, ``'xmax'``, ...) to facet
        index arrays (indices into ``mesh.facets``).  Only nodes used by
        tetrahedra are present.
    period : float or None
        The x-period ``Lx`` (length units) if the mesh is periodic in x,
        otherwise ``None``.
    path : pathlib.Path
        The cached ``.msh`` file the mesh was loaded from.
    stats : dict
        ``{'cells', 'nodes', 'body_cells', 'min_sicn', 'mean_sicn',
        'mesh_seconds', 'cached', 'key'}``; ``mesh_seconds`` is the wall time
        of the original gmsh build (also when loaded from cache), ``cached``
        tells whether this call hit the cache.
    bounds : tuple
        ``((xmin, xmax), (ymin, ymax), (zmin, zmax))`` of the computational
        domain (length units).
    """

    mesh: Any
    period: float | None
    path: Path
    stats: dict = field(default_factory=dict)
    bounds: tuple = ()


def require(cond: bool, name: str, message: str) -> None:
    """Raise ``ValueError('<name>: <message>')`` unless ``cond`` holds.

    Parameters
    ----------
    cond : bool
        The condition that must hold.
    name : str
        The name of the offending parameter (put first in the message).
    message : str
        One-line explanation.
    """
    if not cond:
        raise ValueError(f"{name}: {message}")


def require_positive(name: str, value: float) -> float:
    """Return ``float(value)`` or raise ``ValueError`` if it is not finite and > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number, got {value!r}") from None
    require(math.isfinite(v) and v > 0.0, name, f"must be a finite number > 0, got {value!r}")
    return v


def validate_sizes(h_body: float, h_far: float, growth: float) -> tuple[float, float, float]:
    """Validate the common mesh-size parameters.

    Parameters
    ----------
    h_body : float
        Element size at the body surface (length units), > 0.
    h_far : float
        Maximum element size far from the body (length units), >= h_body.
    growth : float
        Size increase per unit distance from the body (dimensionless), > 0.

    Returns
    -------
    tuple of float
        ``(h_body, h_far, growth)`` as floats.
    """
    h_body = require_positive("h_body", h_body)
    h_far = require_positive("h_far", h_far)
    growth = require_positive("growth", growth)
    require(h_far >= h_body, "h_far", f"must be >= h_body ({h_body}), got {h_far}")
    return h_body, h_far, growth

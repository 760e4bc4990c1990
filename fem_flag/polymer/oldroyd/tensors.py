"""Symmetric tensor fields stored by components (2-D: 3 components, 3-D: 6).

The polymer stress τ (units η_s ω), the conformation c and ψ = log c
(dimensionless) are symmetric; they are stored as (ncomp, n) component arrays
in the order of :func:`stress_components`.
"""

from __future__ import annotations

import logging

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["component_index", "nodal_components", "nodal_tensor", "stress_components"]


def stress_components(dim: int) -> list[tuple[int, int]]:
    """Order of the symmetric stress components: 2-D (xx, xy, yy); 3-D (xx, xy, xz, yy, yz, zz)."""
    return [(i, j) for i in range(dim) for j in range(i, dim)]


def component_index(dim: int) -> dict[tuple[int, int], int]:
    """(i, j) and (j, i) -> position of the component in :func:`stress_components`."""
    index = {}
    for c, (i, j) in enumerate(stress_components(dim)):
        index[(i, j)] = index[(j, i)] = c
    return index


def nodal_tensor(f_r: np.ndarray, dim: int) -> np.ndarray:
    """(ncomp, n) symmetric components -> (n, dim, dim)."""
    T = np.empty((f_r.shape[1], dim, dim))
    for c, (i, j) in enumerate(stress_components(dim)):
        T[:, i, j] = T[:, j, i] = f_r[c]
    return T


def nodal_components(T: np.ndarray) -> np.ndarray:
    """(n, dim, dim) symmetric tensors -> (ncomp, n) components."""
    return np.stack([T[:, i, j] for (i, j) in stress_components(T.shape[-1])])

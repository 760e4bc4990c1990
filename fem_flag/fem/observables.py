"""Force, torque and far-field velocity from a Taylor–Hood solution.

Sign convention (used everywhere in fem_flag): force F and torque N are those
the **body exerts on the fluid**.  With the penalty body force
f_f = (1/ε)(u_B − u) on B (the penalty term of the weak form in
:mod:`fem_flag.fem.stokes`, ε in units 1/ω),

    F = ∫_B f_f dx,    N = ∫_B (x − x_axis) × f_f dx,

so a held rotation at ω > 0 about +x has N_x > 0 (the motor torque), and a body
translated at U > 0 along +x has a drag F_x > 0.  The integrals are exact for
P2 fields: the constant and the coordinate functions are P2 interpolants.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from skfem import FacetBasis

from .forms import one as _one
from .stokes import StokesProblem

logger = logging.getLogger(__name__)


def penalty_force_and_torque(
    M_body: sp.spmatrix,
    penalty: float,
    u: np.ndarray,
    u_body: np.ndarray,
    x: np.ndarray,
    origin: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | float]:
    """Penalty force and torque the body exerts on the fluid, 2-D or 3-D.

    F = Σ_i f_i and N = Σ_i (x_i − origin) × f_i over the P2 dofs, with
    f = (1/ε) M_B (u_B − u) the load vector ∫_B f_f φ_i (exact for P2 fields).

    Parameters
    ----------
    M_body : sparse (n, n)
        Body mass matrix ∫_B φ_i φ_j on the full P2 dofs.
    penalty : float
        ε of the penalty term (1/ω).
    u, u_body : (dim, n) arrays
        Fluid and rigid-body velocity at the P2 dofs (ω/k).
    x : (dim, n) array
        P2 dof coordinates (1/k).
    origin : (dim,) array, optional
        Reference point of the torque (default 0; torques about the x axis in 3-D).

    Returns
    -------
    F : (dim,) array
        Force, units η_s ω/k².
    N : (3,) array (3-D) or float (2-D, the z component)
        Torque, units η_s ω/k³.
    """
    f = (M_body @ (u_body - u).T).T / penalty  # (dim, n): ∫_B f_f φ
    F = f.sum(axis=1)
    a = x if origin is None else x - np.asarray(origin, float).reshape(-1, 1)
    if x.shape[0] == 2:
        return F, float(np.sum(a[0] * f[1] - a[1] * f[0]))
    N = np.array([a[1] @ f[2] - a[2] @ f[1], a[2] @ f[0] - a[0] @ f[2], a[0] @ f[1] - a[1] @ f[0]])
    return F, N


def body_force_and_torque(
    problem: StokesProblem, u: np.ndarray, u_body: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Force (3,) and torque (3,) about the x axis exerted by the body on the fluid.

    Parameters
    ----------
    u, u_body : (3, n_u) arrays
        Fluid velocity and rigid body velocity at the P2 dofs (ω/k).

    Returns
    -------
    F, N : arrays in units η_s ω/k² and η_s ω/k³ (:func:`penalty_force_and_torque`).
    """
    return penalty_force_and_torque(problem.M_body, problem.penalty, u, u_body, problem.ubasis.doflocs)


def boundary_weights(problem: StokesProblem, facets: np.ndarray) -> np.ndarray:
    """Vector a with a·f = area-weighted mean over the facets of a scalar P2 field f (exact)."""
    fb = FacetBasis(problem.mesh, problem.ubasis.elem, facets=np.asarray(facets), intorder=4)
    a = _one.assemble(fb)
    return a / a.sum()


def boundary_mean(problem: StokesProblem, facets: np.ndarray, field: np.ndarray) -> float:
    """Area-weighted mean of a scalar P2 field over boundary facets."""
    return float(boundary_weights(problem, facets) @ field)

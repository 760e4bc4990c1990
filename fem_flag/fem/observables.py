"""Force, torque and far-field velocity from a Taylor–Hood solution.

Sign convention (used everywhere in fem_flag): force F and torque N are those
the **body exerts on the fluid**.  With the penalty body force
f_f = (1/ε)(u_B − u) on B (the penalty term of the weak form in
:mod:`fem_flag.fem.stokes`, ε in units 1/ω),

    F = ∫_B f_f dx,    N = ∫_B (x − x_axis) × f_f dx,

so a held rotation at ω > 0 about +x has N_x > 0 (the motor torque), and a body
translated at U > 0 along +x has a drag F_x > 0.  The integrals are exact for
P2 fields: the constant and the coordinate functions are P2 interpolants.

A body that is a boundary (``flow.body = "surface"``: u = u_B on its surface dofs) has no
penalty force; its force and torque are the consistent reactions (:func:`reaction_force_and_torque`)

    r_c = a(u, φ_c) − b(φ_c, p)  at every body-surface dof c,   F = Σ_c r_c,  N = Σ_c x_c × r_c,

the load each surface dof needs to hold its value, i.e. ∫_S σn·v for the discrete test function v
that is rigid on S and vanishes one element away.  a must be the *symmetric-stress* form
∫ (∇u + ∇uᵀ):∇v (with the grad-div term if present), not the operator's ∇u:∇v: the two give
the same flow (they differ by ∫ (∇u)ᵀ:∇v, which vanishes for divergence-free u and a v that
vanishes on the boundary) but not the same traction: ∇u:∇v's natural traction (∇u)n − pn
misses the (∇u)ᵀn that a rigid interior carries, which is why the penalty force (the body's
interior included) is right and the Laplacian reaction is not (a rotating sphere: 2/3 of the
true torque).
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from skfem import FacetBasis

from skfem import asm

from .bcs import representative_dofs
from .forms import grad_div as _cross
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


def _reaction_rows(problem: StokesProblem) -> tuple:
    """The symmetric-stress rows of the body-surface dofs (cached on the problem): velocity blocks
    [i][j] (n_body, n_reduced), pressure blocks [i] (n_body, n_p reduced), the dofs' x and the
    representatives of the reduced velocity and pressure dofs."""
    if "reaction" not in problem._cache:
        P, body, d, g = problem.Pu, problem.body_dofs, problem.dim, problem.grad_div
        # G[i][j] = ∫ ∂_j u ∂_i v (trial component j, test i) is the grad-div block; the
        # (∇u)ᵀ:∇v block of the same pair, ∫ ∂_i u_j ∂_j v_i, is its transpose, so one assembly
        # per (i, j) serves both
        G = [[(P.T @ asm(_cross(i, j), problem.ubasis) @ P).tocsr() for j in range(d)] for i in range(d)]
        K = (P.T @ problem.K @ P).tocsr()
        rows = [[((G[i][j].T + g * G[i][j] + (K if i == j else 0)).tocsr())[body] for j in range(d)]
                for i in range(d)]
        B = [(problem.Pp.T @ Di @ P).tocsr()[:, body].T.tocsr() for Di in problem.D]
        rep = representative_dofs(P)
        problem._cache["reaction"] = (rows, B, problem.ubasis.doflocs[:, rep[body]], rep,
                                      representative_dofs(problem.Pp))
    return problem._cache["reaction"]


def reaction_force_and_torque(problem: StokesProblem, u: np.ndarray, p: np.ndarray,
                              load: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Force and torque the body exerts on the fluid when the body is a boundary (module doc).

    Parameters
    ----------
    u : (3, n_u) array
        Velocity at the full P2 dofs (ω/k), with the body-surface values set (``expand``).
    p : (n_p,) array
        Pressure at the full P1 dofs.
    load : (3, n_u) array, optional
        The load vector of the solve (subtracted: the reaction is what holds the dofs beyond it).

    Returns
    -------
    F, N : (3,) arrays, units η_s ω/k² and η_s ω/k³; N about the x axis through the origin.
    """
    rows, B, x, rep, prep = _reaction_rows(problem)
    ur, pr = u[:, rep], p[prep]
    r = np.array([sum(rows[i][j] @ ur[j] for j in range(problem.dim)) - B[i] @ pr for i in range(problem.dim)])
    if load is not None:
        r -= (problem.Pu.T @ np.asarray(load).T).T[:, problem.body_dofs]
    F = r.sum(axis=1)
    N = np.array([x[1] @ r[2] - x[2] @ r[1], x[2] @ r[0] - x[0] @ r[2], x[0] @ r[1] - x[1] @ r[0]])
    return F, N


def body_force_and_torque(
    problem: StokesProblem, u: np.ndarray, u_body: np.ndarray, p: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Force (3,) and torque (3,) about the x axis exerted by the body on the fluid.

    Parameters
    ----------
    u, u_body : (3, n_u) arrays
        Fluid velocity and rigid body velocity at the P2 dofs (ω/k).
    p : (n_p,) array, optional
        Pressure; needed when the body is a boundary (:func:`reaction_force_and_torque`).

    Returns
    -------
    F, N : arrays in units η_s ω/k² and η_s ω/k³ (:func:`penalty_force_and_torque`).

    Raises
    ------
    ValueError
        A surface body without the pressure.
    """
    if problem.surface_body:
        if p is None:
            raise ValueError("body_force_and_torque: a surface body's reaction needs the pressure p")
        return reaction_force_and_torque(problem, u, p)
    return penalty_force_and_torque(problem.M_body, problem.penalty, u, u_body, problem.ubasis.doflocs)


def boundary_weights(problem: StokesProblem, facets: np.ndarray) -> np.ndarray:
    """Vector a with a·f = area-weighted mean over the facets of a scalar P2 field f (exact)."""
    fb = FacetBasis(problem.mesh, problem.ubasis.elem, facets=np.asarray(facets), intorder=4)
    a = _one.assemble(fb)
    return a / a.sum()


def boundary_mean(problem: StokesProblem, facets: np.ndarray, field: np.ndarray) -> float:
    """Area-weighted mean of a scalar P2 field over boundary facets."""
    return float(boundary_weights(problem, facets) @ field)

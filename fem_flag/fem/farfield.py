"""Far-field data for the natural (lateral) boundary of an x-periodic box around a rotating body.

With the ∇u:∇v form of :mod:`fem_flag.fem.stokes` the natural condition is a zero
*pseudo*-traction, (∇u)·n − p n = 0.  Testing the weak form with the rigid rotation
v = x̂ × x (in the P2 space, periodic in x) gives, for a body that exerts the torque N_x on the
fluid,

    ∫_Ω ω_x dV = N_x − ∮_Γ (x × (∇u − p I)·n)_x dS,

so with a zero pseudo-traction the fluid must hold a net vorticity N_x, twice what the unbounded
flow holds: far from a body of torque Γ per unit length the flow is the 2-D rotlet
u = Γ/(4π) (0, −z, y)/ρ² (ρ² = y² + z²), whose circulation is Γ/2.  The excess Γ/2 spread over the
box is a spurious co-rotation of the box fluid, roughly Ω ≈ N_x/(4 L_x L²) for a box of side L
(0.7 % of ω for the default helix at L = 10), which slows the helix relative to the fluid: the
zero-gradient box underestimates U and N by ≈ 0.76/L² relatively (measured on the default helix:
0.76 % at L = 10, 0.19 % at L = 20).

:func:`rotlet_traction_load` is the load ∫_Γ t_R·v dS of the pseudo-traction t_R = (∇u_R)·n of
the unit rotlet (Γ = 1; its pressure is zero).  Imposing Γ·t_R with Γ = N_x / L_x (the torque per
unit length the body actually carries, found by superposition with one more back-solve) makes the
natural boundary consistent with the unbounded far field; what is left is the helical modes'
e^{−2π r/L_x} tail.  Units: lengths 1/k, Γ in η_s ω/k².
"""

from __future__ import annotations

import logging
import math

import numpy as np
from skfem import FacetBasis, LinearForm

logger = logging.getLogger(__name__)

__all__ = ["rotlet_pseudo_traction", "rotlet_traction_load"]


def rotlet_pseudo_traction(x: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t_y, t_z) of the unit 2-D rotlet about the x axis, t = (∇u_R)·n at points x with normals n.

    u_R = (0, −z, y)/(4π ρ²); t_x = 0 and the pressure is zero.  Arrays of any matching shape
    with leading axis 3 (x, y, z).
    """
    y, z = x[1], x[2]
    r4 = (y * y + z * z) ** 2
    c = 1.0 / (4.0 * math.pi)
    d_yy, d_yz = c * 2 * y * z / r4, -c * (y * y - z * z) / r4  # ∂u_y/∂y, ∂u_y/∂z
    d_zy, d_zz = c * (z * z - y * y) / r4, -c * 2 * y * z / r4  # ∂u_z/∂y, ∂u_z/∂z
    return d_yy * n[1] + d_yz * n[2], d_zy * n[1] + d_zz * n[2]


def rotlet_traction_load(problem, facets: np.ndarray) -> np.ndarray:
    """Load vector (3, n_u) of ∫_Γ t_R·φ dS over ``facets`` for the unit rotlet (module doc).

    Parameters
    ----------
    problem : StokesProblem
        The operator (its P2 basis is used).
    facets : int array
        The natural lateral facets (none may touch the x axis, where the rotlet is singular).
    """
    fb = FacetBasis(problem.mesh, problem.ubasis.elem, facets=np.asarray(facets), intorder=6)

    @LinearForm
    def t_y(v, w):
        return rotlet_pseudo_traction(w.x, w.n)[0] * v

    @LinearForm
    def t_z(v, w):
        return rotlet_pseudo_traction(w.x, w.n)[1] * v

    f = np.zeros((problem.dim, problem.n_u))
    f[1] = t_y.assemble(fb)
    f[2] = t_z.assemble(fb)
    return f

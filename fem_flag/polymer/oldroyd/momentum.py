"""Momentum and continuity of the Oldroyd-B solver: one factored saddle system.

The operator is the Taylor–Hood saddle matrix of :mod:`fem_flag.fem.stokes`
with the velocity block (η_s + α) K + M_B/ε (units: viscosity η_s = 1, ε in
1/ω), assembled once and factored once with its Dirichlet unknowns (and the
pressure pin) eliminated; a time step only changes the right-hand side

    b_i = f_i − Σ_j E_j τ_ij + α Σ_j E_j G_ij [+ Σ_j F_j (τ_ij − α G_ij)],

with E_j = ∫ s ∂_j v, F_j = ∫_Γ s n_j v on the natural facets (``natural_bc =
'solvent'``) and f the body penalty and body-force load.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp

from fem_flag.fem.solvers import _Factor
from fem_flag.fem.stokes import eliminate, saddle_matrix

logger = logging.getLogger(__name__)

__all__ = ["MomentumSystem", "load_vector", "momentum_load"]


def load_vector(basis, fq: np.ndarray, red: np.ndarray) -> np.ndarray:
    """∫ f φ_i for quadrature values fq (ne, nq), in the reduced numbering ``red`` (full -> reduced)."""
    out = np.zeros(red.max() + 1)
    for i in range(basis.Nbfun):
        vals = np.einsum("eq,eq,eq->e", fq, np.asarray(basis.basis[i][0]), basis.dx)
        np.add.at(out, red[basis.element_dofs[i]], vals)
    return out


def momentum_load(fconst: np.ndarray, Er: list, Fr: list | None, tau_r: np.ndarray, G_r: np.ndarray,
                  alpha: float, comp_index: dict) -> np.ndarray:
    """Velocity right-hand side (dim, nu) of the momentum equations at given τ (ncomp, ns) and G."""
    dim = fconst.shape[0]
    f = fconst.copy()
    for i in range(dim):
        for j in range(dim):
            f[i] -= Er[j] @ tau_r[comp_index[(i, j)]]
            if alpha:
                f[i] += alpha * (Er[j] @ G_r[i, j])
            if Fr is not None:
                f[i] += Fr[j] @ (tau_r[comp_index[(i, j)]] - alpha * G_r[i, j])
    return f


class MomentumSystem:
    """The reduced saddle system, order [u_0 .. u_{d-1}, p], with fixed unknowns eliminated.

    Parameters
    ----------
    A : sparse (nu, nu)
        Scalar velocity block (one per component).
    Dr : list of sparse (np, nu)
        Reduced divergence blocks ∫ q ∂_i φ.
    velocity_fixed : bool array (nu,)
        Dirichlet velocity dofs (all components fixed).
    velocity_values : (dim, nu) array
        Their values (ω/k).
    pin_pressure : bool
        Fix the first pressure unknown to 0.

    Attributes
    ----------
    S : sparse
        Full reduced saddle matrix (fixed unknowns included).
    factor_seconds : float
        Time of the factorization.
    """

    def __init__(self, A: sp.csr_matrix, Dr: list, velocity_fixed: np.ndarray, velocity_values: np.ndarray,
                 pin_pressure: bool):
        import time

        dim, nu, npr = len(Dr), A.shape[0], Dr[0].shape[0]
        self.S = S = saddle_matrix(A, Dr)
        fixed = np.zeros(S.shape[0], bool)
        for i in range(dim):
            fixed[i * nu : (i + 1) * nu] = velocity_fixed
        if pin_pressure:
            fixed[dim * nu] = True
        self.free, self.fixed, Sff, self.Sfc = eliminate(S, fixed)
        self.x_fixed = np.concatenate([velocity_values[i] for i in range(dim)] + [np.zeros(npr)])[self.fixed]
        tf = time.perf_counter()
        self.factor = _Factor(Sff, kind="symmetric")
        self.factor_seconds = time.perf_counter() - tf

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Full solution vector for the full right-hand side ``b`` (fixed unknowns at their values)."""
        rhs = b[self.free] - self.Sfc @ self.x_fixed
        xf = self.factor.solve(rhs)
        x = np.empty(b.size)
        x[self.free] = xf
        x[self.fixed] = self.x_fixed
        return x

    def unit_response(self, x1: np.ndarray) -> np.ndarray:
        """Solution with zero load and the fixed unknowns at ``x1[fixed]`` (a lifting's response)."""
        x1f = x1[self.fixed]
        xs = np.zeros(self.S.shape[0])
        xs[self.free] = self.factor.solve(-(self.Sfc @ x1f))
        xs[self.fixed] = x1f
        return xs

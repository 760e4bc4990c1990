"""The log-conformation form: one split step of ψ = log c (Fattal & Kupferman 2004).

With c = I + λτ/η_p (dimensionless) and time in units 1/ω, one Lie step of size dt is

1. local:     c* = e^{−dt/λ} F cⁿ Fᵀ + (1 − e^{−dt/λ}) F_h F_hᵀ at every quadrature
              point (∇uⁿ of the P2 velocity frozen; F the (1,1) Padé propagator of
              ∇u dt, F_h the one of dt/2; numba kernel ``fem_flag.kernels.conformation``);
2. advection: (ψⁿ⁺¹ − log c*)/dt + u·∇ψⁿ⁺¹ = 0, SUPG, one scalar operator for all
              components (factored once per step, multi-right-hand-side solve);
3. τⁿ⁺¹ = (η_p/λ)(exp ψⁿ⁺¹ − I).

The Strang step (:meth:`LogStep.strang`, second order) is a half local step, a Crank–Nicolson
advection step and a half local step, all with the velocity u* extrapolated to t_{n+1/2}:

1. ψ*   = Π L_{dt/2}(ψⁿ; ∇u*)     (the same kernel with dt/2; Π defined below);
2. (ψ** − ψ*)/dt + u*·∇(ψ** + ψ*)/2 = 0, SUPG-tested;
3. ψⁿ⁺¹ = Π L_{dt/2}(ψ**; ∇u*),   τⁿ⁺¹ from ψⁿ⁺¹.

The local steps act at quadrature points; Π brings their result back to the stress space
by the SUPG-weighted projection M_w⁻¹ ∫ ψ_q (φ + δ u*·∇φ), M_w = ∫ φ_j (φ_i + δ u*·∇φ_i),
which is the identity on the stress space and the same weighting the Lie step's advection
solve applies to log c*: both schemes are consistent with the same semi-discrete equations,
so they converge to the same dt → 0 limit.

The package docstring of :mod:`fem_flag.polymer.oldroyd` discusses the scheme.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .monitor import ViscoelasticBreakdown
from .stress_form import StressLinearSolver, StressSpace
from .tensors import nodal_components, nodal_tensor

logger = logging.getLogger(__name__)

__all__ = ["LOG_EIG_MAX", "SPLITTINGS", "LogStep", "exp_nodal"]

#: Log-conformation: stop when an eigenvalue of ψ = log c exceeds this
#: (c ~ e^{40} ~ 2e17: the stress has diverged, not merely grown).
LOG_EIG_MAX = 40.0

#: Splittings of the log-conformation step: 'lie' (first order, :meth:`LogStep.__call__`) and
#: 'strang' (second order, :meth:`LogStep.strang`).
SPLITTINGS = ("lie", "strang")


def exp_nodal(psi_r: np.ndarray, dim: int) -> tuple[np.ndarray, float]:
    """exp ψ at every stress node, (ns, d, d), and the largest eigenvalue of ψ."""
    from fem_flag.kernels.conformation import exp_sym

    P = np.ascontiguousarray(nodal_tensor(psi_r, dim))
    C, wmax = np.empty_like(P), np.empty(P.shape[0])
    exp_sym(P, C, wmax)
    return C, float(wmax.max())


def assemble_log_advection(space: StressSpace, u_r: np.ndarray, dt: float) -> tuple[sp.csr_matrix, np.ndarray]:
    """Scalar SUPG matrix of ψ/dt + u·∇ψ (the same for every component of ψ) and the weighted test."""
    uq = space.at_quad_u(u_r) + space.advection_drift[:, None, None]
    test, adv = space.supg_test(uq)
    wt = test * space.dx
    blk = np.einsum("ieq,jeq->ije", wt, space.phi / dt + adv)
    vals = np.bincount(space.pat1_inv, weights=blk.ravel(), minlength=space.pat1_nnz)
    A = sp.csr_matrix((vals, space.pat1_indices, space.pat1_indptr), shape=(space.ns, space.ns))
    return A, wt


def assemble_log_operators(space: StressSpace, u_r: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray]:
    """Scalar SUPG mass M_w = ∫ φ_j (φ_i + δ u·∇φ_i), advection K = ∫ u·∇φ_j (φ_i + δ u·∇φ_i) and the weighted test."""
    uq = space.at_quad_u(u_r) + space.advection_drift[:, None, None]
    test, adv = space.supg_test(uq)
    wt = test * space.dx

    def csr(trial):
        blk = np.einsum("ieq,jeq->ije", wt, trial)
        vals = np.bincount(space.pat1_inv, weights=blk.ravel(), minlength=space.pat1_nnz)
        return sp.csr_matrix((vals, space.pat1_indices, space.pat1_indptr), shape=(space.ns, space.ns))

    return csr(space.phi), csr(adv), wt


class LogStep:
    """The stress update of the log-conformation form (steps 1–3 of the module docstring).

    Parameters
    ----------
    space : StressSpace
        Element data of the stress space.
    linear : StressLinearSolver
        The run's stress solver (its LU object is shared with the τ form).
    lam, eta_p : float
        Relaxation time λ (1/ω) and polymer viscosity η_p (units η_s).
    timings : dict
        The solver's timings (seconds), updated in place.
    """

    def __init__(self, space: StressSpace, linear: StressLinearSolver, lam: float, eta_p: float, timings: dict):
        self.space, self.linear, self.lam, self.eta_p, self.timings = space, linear, lam, eta_p, timings

    def local(self, psi_r: np.ndarray, u_r: np.ndarray, dt: float, t_new: float) -> np.ndarray:
        """log c* at the quadrature points, (ncomp, ne, nq): the local step from ψⁿ and ∇uⁿ."""
        from fem_flag.kernels.conformation import local_step

        space = self.space
        d, nc = space.dim, space.ncomp
        psi_q = space.at_quad_s(psi_r)  # (nc, ne, nq)
        shape = psi_q.shape[1:]
        Pq = np.ascontiguousarray(nodal_tensor(psi_q.reshape(nc, -1), d))
        uq = u_r[:, space.edofs_u]  # (dim, nbu, ne)
        Gq = np.ascontiguousarray(np.einsum("bjeq,ibe->eqij", space.dphiu, uq).reshape(-1, d, d))
        out, wmm = np.empty_like(Pq), np.empty((Pq.shape[0], 2))
        local_step(Pq, Gq, float(dt), self.lam, out, wmm)
        if not (np.all(np.isfinite(out)) and wmm[:, 0].min() > 0):
            raise ViscoelasticBreakdown("non-finite", t_new, detail="local conformation step")
        return nodal_components(out).reshape((nc,) + shape)

    def __call__(self, psi_r: np.ndarray, u_r: np.ndarray, dt: float, t_new: float) -> tuple[np.ndarray, np.ndarray]:
        """Lie step: (τⁿ⁺¹, ψⁿ⁺¹), each (ncomp, ns), from ψⁿ and uⁿ; raises :class:`ViscoelasticBreakdown`."""
        space = self.space
        nc, ns = space.ncomp, space.ns
        t0 = time.perf_counter()
        psi_star = self.local(psi_r, u_r, dt, t_new)
        t1 = time.perf_counter()
        self.timings["local_step"] = self.timings.get("local_step", 0.0) + t1 - t0
        A, wt = assemble_log_advection(space, u_r, dt)
        # right-hand side ∫ (ψ*/dt)(φ + δ u·∇φ), every component at once
        rhs = space.load(wt, psi_star / dt).T
        self.timings["assemble_stress"] += time.perf_counter() - t1
        psi_new = self.linear.factor_and_solve(A, rhs).reshape(ns, nc).T.copy()
        return self._finish(psi_new, t_new)

    def strang(self, psi_r: np.ndarray, u_mid_r: np.ndarray, dt: float, t_new: float) -> tuple[np.ndarray, np.ndarray]:
        """Strang step (module docstring): (τⁿ⁺¹, ψⁿ⁺¹) from ψⁿ and the velocity u* at t_{n+1/2}, (dim, nu).

        Costs two local half steps, one LU of the SUPG mass (used for both projections) and one of
        the Crank–Nicolson operator per step.
        """
        space = self.space
        ns, nc = space.ns, space.ncomp
        t0 = time.perf_counter()
        psi_q = self.local(psi_r, u_mid_r, 0.5 * dt, t_new)
        t1 = time.perf_counter()
        Mw, K, wt = assemble_log_operators(space, u_mid_r)
        b1 = space.load(wt, psi_q).T  # (ns, nc)
        t2 = time.perf_counter()
        self.timings["assemble_stress"] += t2 - t1
        lu = spla.splu(Mw.tocsc())
        psi_1 = lu.solve(b1)  # Π ψ*, (ns, nc)
        self.timings["factor_stress"] += time.perf_counter() - t2
        psi_2 = self.linear.factor_and_solve((Mw / dt + 0.5 * K).tocsr(), b1 / dt - 0.5 * (K @ psi_1))
        psi_2 = np.asarray(psi_2).reshape(ns, nc).T.copy()
        if not np.all(np.isfinite(psi_2)):
            raise ViscoelasticBreakdown("non-finite", t_new, detail="log-conformation advection")
        t3 = time.perf_counter()
        psi_q = self.local(psi_2, u_mid_r, 0.5 * dt, t_new)
        t4 = time.perf_counter()
        self.timings["local_step"] = self.timings.get("local_step", 0.0) + (t1 - t0) + (t4 - t3)
        psi_new = lu.solve(space.load(wt, psi_q).T).T.copy()
        self.timings["solve_stress"] += time.perf_counter() - t4
        return self._finish(psi_new, t_new)

    def _finish(self, psi_new: np.ndarray, t_new: float) -> tuple[np.ndarray, np.ndarray]:
        """(τⁿ⁺¹, ψⁿ⁺¹) from ψⁿ⁺¹; raises on a non-finite or diverged ψ."""
        d = self.space.dim
        if not np.all(np.isfinite(psi_new)):
            raise ViscoelasticBreakdown("non-finite", t_new, detail="log-conformation advection")
        Cn, wmax = exp_nodal(psi_new, d)
        if wmax > LOG_EIG_MAX:
            raise ViscoelasticBreakdown(
                "log-conformation diverged", t_new,
                detail=f"max eig(log c) = {wmax:.3g} > {LOG_EIG_MAX:g}",
            )
        tau_new = (self.eta_p / self.lam) * nodal_components(Cn - np.eye(d))
        return tau_new, psi_new

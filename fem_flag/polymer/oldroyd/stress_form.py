"""The stress (τ) form of the constitutive equation: DEVSS-G/SUPG assembly and linear solve.

One step solves, for τⁿ⁺¹ in the continuous stress space (units: τ in η_s ω,
time 1/ω, length 1/k),

    λ (a0 τⁿ⁺¹ − hist)/dt + τⁿ⁺¹ + λ (u*·∇τⁿ⁺¹ − G*·τⁿ⁺¹ − τⁿ⁺¹·G*ᵀ) = η_p (G* + G*ᵀ) + s,

tested with the SUPG function ψ + δ u*·∇ψ, δ = 1/sqrt((2|u|/h)² + (1/λ)²)
(the scheme's coefficients come from :mod:`.schemes`; the formulation is in the
package docstring of :mod:`fem_flag.polymer.oldroyd`).  :class:`StressSpace`
holds the element data and the fixed block sparsity pattern, so the operator
is assembled by a vectorised element loop every step; :class:`StressLinearSolver`
solves it by GMRES preconditioned with a lagged LU, or by LU, reusing an
unchanged operator's factorization.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp

from fem_flag.fem.bcs import evaluate
from fem_flag.fem.solvers import has_pardiso

from .tensors import component_index, stress_components

logger = logging.getLogger(__name__)

__all__ = ["REUSE_RTOL", "StressLinearSolver", "StressSpace"]

#: The stress factorization is reused when the new operator differs from the
#: factored one by less than this (relative, max norm): round-off level, so a
#: steady velocity field reuses it and nothing else does.
REUSE_RTOL = 1e-12


class StressSpace:
    """Element data of the stress space and the sparsity patterns of its operators.

    Parameters
    ----------
    mesh : skfem.Mesh
        The mesh (lengths 1/k).
    ub, sb : skfem.Basis
        Scalar velocity (P2) and stress bases on the same quadrature.
    su, ss : int arrays
        Reduced (periodically merged) index of every full velocity / stress dof.
    lam, eta_p : float
        Relaxation time λ (1/ω) and polymer viscosity η_p (units η_s).
    supg : bool
        SUPG on the constitutive equation.
    advection_drift : (dim,) array
        Uniform velocity (ω/k) added to u in the advection and the SUPG weight.
    stress_source : callable(x) -> (ncomp, ...), optional
        Extra source s of the constitutive equation (manufactured solutions).
    xq : (dim, ne, nq) array
        Quadrature points.
    """

    def __init__(self, mesh, ub, sb, su, ss, *, lam: float, eta_p: float, supg: bool,
                 advection_drift: np.ndarray, stress_source=None, xq: np.ndarray | None = None):
        self.dim = dim = mesh.dim()
        self.comps = stress_components(dim)
        self.ncomp = len(self.comps)
        self.comp_index = component_index(dim)
        self.lam, self.eta_p, self.supg, self.advection_drift = lam, eta_p, supg, advection_drift
        self.ns = int(ss.max()) + 1
        self.phi = np.stack([np.asarray(sb.basis[i][0]) for i in range(sb.Nbfun)])  # (nb, ne, nq)
        self.dphi = np.stack([sb.basis[i][0].grad for i in range(sb.Nbfun)])  # (nb, dim, ne, nq)
        self.phiu = np.stack([np.asarray(ub.basis[i][0]) for i in range(ub.Nbfun)])  # (nbu, ne, nq)
        self.dphiu = np.stack([ub.basis[i][0].grad for i in range(ub.Nbfun)])  # (nbu, dim, ne, nq)
        self.dx = sb.dx
        self.edofs_s = ss[sb.element_dofs]  # (nb, ne) reduced
        self.edofs_u = su[ub.element_dofs]
        self.h = self._diameters(mesh)[:, None]
        self._block_pattern()
        self.sq = None if stress_source is None else evaluate(stress_source, xq, self.ncomp)  # (ncomp, ne, nq)

    @staticmethod
    def _diameters(mesh) -> np.ndarray:
        """Element diameters (longest edge, 1/k)."""
        t = mesh.t
        h = np.zeros(t.shape[1])
        for a in range(t.shape[0]):
            for b in range(a + 1, t.shape[0]):
                h = np.maximum(h, np.linalg.norm(mesh.p[:, t[a]] - mesh.p[:, t[b]], axis=0))
        return h

    def _block_pattern(self) -> None:
        """CSR patterns of the ncomp × ncomp stress operator and of one scalar block."""
        nb, ne = self.edofs_s.shape
        ns = self.ns
        rows = np.broadcast_to(self.edofs_s[:, None, :], (nb, nb, ne))
        cols = np.broadcast_to(self.edofs_s[None, :, :], (nb, nb, ne))
        # coupled component pairs: (r, r) and, through the upper-convected
        # terms, (i,j) with (k,j) and (i,k)
        pairs = {(r, r) for r in range(self.ncomp)}
        if self.lam > 0:
            for r, (i, j) in enumerate(self.comps):
                for k in range(self.dim):
                    pairs.add((r, self.comp_index[(k, j)]))
                    pairs.add((r, self.comp_index[(i, k)]))
        self.pairs = sorted(pairs)
        R, C = [], []
        for a, b in self.pairs:
            R.append(a * ns + rows.ravel())
            C.append(b * ns + cols.ravel())
        R, C = np.concatenate(R), np.concatenate(C)
        N = self.ncomp * ns
        key = R.astype(np.int64) * N + C
        ukey, inv = np.unique(key, return_inverse=True)
        self.pat_inv = inv
        self.pat_shape = (N, N)
        ur, uc = ukey // N, ukey % N
        self.pat_indices = uc.astype(np.int32)
        self.pat_indptr = np.searchsorted(ur, np.arange(N + 1)).astype(np.int32)
        self.pat_nnz = ukey.size
        # one scalar pattern (the log-conformation advection acts on each component alike)
        key1 = rows.ravel().astype(np.int64) * ns + cols.ravel()
        ukey1, self.pat1_inv = np.unique(key1, return_inverse=True)
        self.pat1_indices = (ukey1 % ns).astype(np.int32)
        self.pat1_indptr = np.searchsorted(ukey1 // ns, np.arange(ns + 1)).astype(np.int32)
        self.pat1_nnz = ukey1.size

    # ------------------------------------------------------------ interpolation
    def at_quad_u(self, u_r: np.ndarray) -> np.ndarray:
        """Velocity (dim, ne, nq) at quadrature points from reduced P2 values (dim, nu)."""
        return np.einsum("ieq,die->deq", self.phiu, u_r[:, self.edofs_u])

    def at_quad_s(self, f_r: np.ndarray) -> np.ndarray:
        """Stress-space field(s) (..., ns) -> (..., ne, nq)."""
        return np.einsum("ieq,...ie->...eq", self.phi, f_r[..., self.edofs_s])

    def supg_test(self, uq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Test functions φ + δ u·∇φ (φ without SUPG or at λ = 0) and u·∇φ, each (nb, ne, nq)."""
        adv = np.einsum("deq,ideq->ieq", uq, self.dphi)
        if not self.supg or self.lam == 0:
            return self.phi, adv
        lam = self.lam
        speed = np.sqrt(np.sum(uq**2, axis=0))
        delta = lam * self.h / np.sqrt((2 * lam * speed) ** 2 + self.h**2)
        return self.phi + delta * adv, adv

    def load(self, wt: np.ndarray, src: np.ndarray) -> np.ndarray:
        """∫ src · test for every component: (nc, ne, nq) values -> (nc, ns)."""
        ev = np.einsum("ieq,req->rie", wt, src)  # (nc, nb, ne)
        return np.stack([np.bincount(self.edofs_s.ravel(), weights=ev[r].ravel(), minlength=self.ns)
                         for r in range(src.shape[0])])

    # ----------------------------------------------------------------- operator
    def assemble(self, u_r: np.ndarray, G_r: np.ndarray, a0: float, hist_r: np.ndarray, dt: float):
        """Matrix (ncomp·ns)² and right-hand side (ncomp·ns,) of the linear stress equation.

        ``u_r``, ``G_r``: extrapolated velocity (dim, nu) and gradient (dim, dim, ns);
        ``a0``, ``hist_r``: the scheme's leading coefficient and history (ncomp, ns).
        """
        lam, nc = self.lam, self.ncomp
        uq = self.at_quad_u(u_r) + self.advection_drift[:, None, None]  # advecting velocity (dim, ne, nq)
        Gq = self.at_quad_s(G_r)  # (dim, dim, ne, nq)
        phi, dx = self.phi, self.dx
        test, adv = self.supg_test(uq)  # φ + δ u·∇φ (φ if λ = 0) and u·∇φ
        c0 = 1.0 + (lam * a0 / dt if lam > 0 else 0.0)
        trial = c0 * phi + lam * adv
        wt = test * dx  # (nb, ne, nq)
        base = np.einsum("ieq,jeq->ije", wt, trial)  # (nb, nb, ne)
        blocks = self._convected_blocks(wt, Gq) if lam > 0 else {}
        data = []
        for r, c in self.pairs:
            blk = blocks.get((r, c), 0)
            if r == c:
                blk = blk + base
            data.append(np.broadcast_to(blk, base.shape).ravel())
        vals = np.bincount(self.pat_inv, weights=np.concatenate(data), minlength=self.pat_nnz)
        A = sp.csr_matrix((vals, self.pat_indices, self.pat_indptr), shape=self.pat_shape)
        # right-hand side
        src = np.empty((nc,) + dx.shape)
        for r, (i, j) in enumerate(self.comps):
            src[r] = self.eta_p * (Gq[i, j] + Gq[j, i])
        if lam > 0:
            src += (lam / dt) * self.at_quad_s(hist_r)
        if self.sq is not None:
            src += self.sq
        rhs = np.zeros((nc, self.ns))
        ev = np.einsum("ieq,req->rie", wt, src)  # (nc, nb, ne)
        for r in range(nc):
            rhs[r] = np.bincount(self.edofs_s.ravel(), weights=ev[r].ravel(), minlength=self.ns)
        return A, rhs.ravel()

    def _convected_blocks(self, wt: np.ndarray, Gq: np.ndarray) -> dict:
        """Element blocks of −λ Σ_k (G_ik τ_kj + τ_ik G_jk) for row component (i, j)."""
        lam, phi = self.lam, self.phi
        blocks: dict = {}
        mG: dict = {}

        def coup(a, b):
            if (a, b) not in mG:
                mG[(a, b)] = np.einsum("ieq,jeq,eq->ije", wt, phi, Gq[a, b])
            return mG[(a, b)]

        for r, (i, j) in enumerate(self.comps):
            for k in range(self.dim):
                for cc, g in ((self.comp_index[(k, j)], (i, k)), (self.comp_index[(i, k)], (j, k))):
                    blocks[(r, cc)] = blocks.get((r, cc), 0) - lam * coup(*g)
        return blocks


class _Refactor:
    """A general (LU) sparse factorization that is refactored in place.

    One pypardiso solver object lives for the whole run: creating one costs
    ~0.4 s here (it searches the file system for MKL), far more than factoring
    a 2-D stress matrix.  Falls back to SuperLU where MKL is missing.
    """

    def __init__(self):
        self._ps = None
        if has_pardiso():
            import pypardiso

            self._ps = pypardiso.PyPardisoSolver(mtype=11)
        self.A = None

    def factor(self, A: sp.csr_matrix) -> None:
        self.A = A.tocsr()
        self.A.sort_indices()
        if self._ps is not None:
            self._ps.factorize(self.A)
        else:  # pragma: no cover
            import scipy.sparse.linalg as spla

            self._lu = spla.splu(self.A.tocsc())

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Back-solve on one MKL thread: PARDISO's threaded solve phase differs between calls in
        the last bits, which GMRES turns into run-to-run differences (as in
        :class:`fem_flag.fem.solvers._Factor`); the factorization keeps all threads."""
        if self._ps is not None:
            ps = self._ps
            ps._check_A(self.A)
            ps.set_phase(33)
            previous = ps.libmkl.MKL_Set_Num_Threads_Local(1)
            try:
                return ps._call_pardiso(self.A, np.asfortranarray(b, dtype=float))
            finally:
                ps.libmkl.MKL_Set_Num_Threads_Local(previous)
        return self._lu.solve(b)  # pragma: no cover


class StressLinearSolver:
    """Solves the stress (or log-advection) systems, one LU object for the whole run.

    Parameters
    ----------
    method : 'direct' or 'gmres'
        'direct': LU of every changed operator; 'gmres': GMRES preconditioned by
        the last LU, refactored only when GMRES needs more than ``maxiter``
        iterations to reach ``rtol``.
    rtol : float
        GMRES relative tolerance.
    maxiter : int
        GMRES restart length (one cycle).

    Attributes
    ----------
    factorizations, gmres_iterations : int
        Counts over the run.
    """

    def __init__(self, method: str, rtol: float, maxiter: int, timings: dict):
        self.method, self.rtol, self.maxiter, self.timings = method, rtol, maxiter, timings
        self.factor = None
        self.key = None  # (scheme key, operator values) of the factored operator
        self.factorizations = 0
        self.gmres_iterations = 0

    def _same(self, A: sp.csr_matrix, key) -> bool:
        """True when ``A`` equals the factored operator to :data:`REUSE_RTOL`."""
        return (
            self.factor is not None
            and self.key[0] == key
            and self.key[1].shape == A.data.shape
            and np.max(np.abs(self.key[1] - A.data)) <= REUSE_RTOL * np.max(np.abs(A.data))
        )

    def _gmres(self, A: sp.csr_matrix, rhs: np.ndarray, x0: np.ndarray) -> np.ndarray | None:
        """GMRES preconditioned by the lagged LU; None when it does not converge in one cycle."""
        import scipy.sparse.linalg as spla

        t2 = time.perf_counter()
        M = spla.LinearOperator(A.shape, matvec=self.factor.solve, dtype=float)
        its = [0]

        def count(_):
            its[0] += 1

        sol, info = spla.gmres(A, rhs, x0=x0, M=M, rtol=self.rtol, atol=0.0, restart=self.maxiter,
                               maxiter=1, callback=count, callback_type="pr_norm")
        self.gmres_iterations += its[0]
        self.timings["solve_stress"] += time.perf_counter() - t2
        return sol if info == 0 else None

    def solve(self, A: sp.csr_matrix, rhs: np.ndarray, key, x0: np.ndarray, t_assembled: float) -> np.ndarray:
        """Solution of ``A x = rhs``; ``key`` identifies the scheme (a0, dt), ``x0`` the last state.

        ``t_assembled`` (``time.perf_counter()`` after assembly) starts the factor timing.
        """
        same = self._same(A, key)
        x = None
        if not same and self.method == "gmres" and self.factor is not None:
            # lagged factorization as preconditioner (the operator changes slowly with u)
            x = self._gmres(A, rhs, x0)
        if x is None:
            if not same:
                if self.factor is None:
                    self.factor = _Refactor()
                self.factor.factor(A)
                self.key = (key, A.data.copy())
                self.factorizations += 1
            t2 = time.perf_counter()
            self.timings["factor_stress"] += t2 - t_assembled
            x = self.factor.solve(rhs)
            self.timings["solve_stress"] += time.perf_counter() - t2
        return x

    def state(self) -> dict:
        """What a continued run needs: the counters and the operator of the lagged LU.

        Returns
        -------
        dict
            ``linear_factorizations``, ``linear_gmres_iterations`` (ints) and, once
            :meth:`solve` has factored an operator, ``linear_scheme`` ((a0, dt), dt in
            1/ω) and the factored CSR operator ``linear_A_data``, ``linear_A_indices``,
            ``linear_A_indptr``, ``linear_A_shape``.  The log form refactors every step
            (:meth:`factor_and_solve`) and keeps no operator.
        """
        out = {"linear_factorizations": int(self.factorizations),
               "linear_gmres_iterations": int(self.gmres_iterations)}
        if self.key is not None:
            A = self.factor.A
            out.update(linear_scheme=np.asarray(self.key[0], dtype=float), linear_A_data=A.data.copy(),
                       linear_A_indices=A.indices.copy(), linear_A_indptr=A.indptr.copy(),
                       linear_A_shape=np.asarray(A.shape, dtype=np.int64))
        return out

    def restore(self, state: dict) -> None:
        """Continue from :meth:`state`: the counters, and the lagged LU re-factored from the
        stored operator (so that GMRES is preconditioned exactly as before; not counted)."""
        self.factorizations = int(state["linear_factorizations"])
        self.gmres_iterations = int(state["linear_gmres_iterations"])
        self.key = None
        if "linear_A_data" not in state:
            return
        A = sp.csr_matrix((np.asarray(state["linear_A_data"], dtype=float),
                           np.asarray(state["linear_A_indices"], dtype=np.int32),
                           np.asarray(state["linear_A_indptr"], dtype=np.int32)),
                          shape=tuple(int(n) for n in state["linear_A_shape"]))
        if self.factor is None:
            self.factor = _Refactor()
        t0 = time.perf_counter()
        self.factor.factor(A)
        self.timings["factor_stress"] += time.perf_counter() - t0
        a0, dt = (float(v) for v in state["linear_scheme"])
        self.key = ((a0, dt), self.factor.A.data.copy())

    def factor_and_solve(self, A: sp.csr_matrix, rhs: np.ndarray) -> np.ndarray:
        """Factor ``A`` (always) and solve for one or several right-hand sides."""
        t2 = time.perf_counter()
        if self.factor is None:
            self.factor = _Refactor()
        self.factor.factor(A)
        self.factorizations += 1
        t3 = time.perf_counter()
        self.timings["factor_stress"] += t3 - t2
        x = np.asarray(self.factor.solve(rhs))
        self.timings["solve_stress"] += time.perf_counter() - t3
        return x

"""Linear solvers for the Taylor–Hood saddle-point system.

Three strategies, each factored or set up once per operator and reused for
every later right-hand side (the operator of :mod:`fem_flag.fem.stokes` is
constant in time, so one set-up serves a whole run):

``direct``
    The whole saddle matrix factored by MKL PARDISO (pypardiso) or, where MKL
    is missing, SuperLU (scipy).
``schur-cg``
    The scalar SPD velocity block ``A = K + M_B/ε`` factored once (it serves
    every velocity component); conjugate gradients on the pressure Schur
    complement ``S = Σ_i B_i A⁻¹ B_iᵀ``, preconditioned by
    ``M_p⁻¹ + S_D⁻¹``: the pressure-mass diagonal (S ≈ M_p/η in the fluid) plus
    the factored ``S_D = Σ_i B_i diag(A)⁻¹ B_iᵀ``, which carries the 1/ε scale of
    the body (where A ≈ M_B/ε and S ≈ ε B M⁻¹ Bᵀ).  Measured on a coarse helix:
    the mass diagonal alone needs 51 iterations at ε = 1e-4 but 153 at 1e-6;
    the sum needs 49 and 56.
``minres``
    Preconditioned MINRES on the full system with one pyamg V-cycle per velocity
    component and the pressure-mass diagonal; least memory.

``auto`` picks by size: direct below ``DIRECT_LIMIT`` unknowns, Schur-CG
below ``SCHUR_LIMIT``, MINRES above; the choice is logged and recorded.

Memory guard: the direct solver refuses (:class:`~fem_flag.errors.ResourceError`)
a system whose factorisation would not fit in the available memory, unless
``force``: first by the fitted estimate of :mod:`fem_flag.fem.resources` (before
any work), then by PARDISO's own figure after its analysis phase, which runs
separately from the numerical factorisation at no extra cost.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .resources import check_memory, estimate_factor_memory, pardiso_analysis_memory
from .stokes import StokesProblem

logger = logging.getLogger(__name__)

#: Full-system direct (symmetric-indefinite PARDISO) factorization is the
#: fastest choice up to about this many unknowns on a 24 GB, 2-core machine
#: (measured: 0.17 M unknowns factor in 16 s on the helix meshes).
DIRECT_LIMIT = 1_500_000
#: Schur-CG keeps one scalar factor (a third of the velocity unknowns).
SCHUR_LIMIT = 3_000_000


def has_pardiso() -> bool:
    """True when pypardiso (MKL PARDISO) can be loaded."""
    try:
        import pypardiso  # noqa: F401
    except Exception:  # pragma: no cover - depends on the platform
        return False
    return True


def _upper_with_diagonal(A: sp.csr_matrix) -> sp.csr_matrix:
    """Upper triangle with every diagonal entry stored (PARDISO's symmetric types
    read the upper triangle and need the diagonal present, zeros included)."""
    T = sp.triu(A).tocoo()
    n = A.shape[0]
    i = np.arange(n)
    U = sp.coo_matrix((np.r_[T.data, np.zeros(n)], (np.r_[T.row, i], np.r_[T.col, i])), shape=A.shape).tocsr()
    U.sort_indices()
    return U


def _pardiso_factorize(ps, A: sp.csr_matrix, after_analysis) -> None:
    """``ps.factorize(A)`` as analysis (phase 11), ``after_analysis(iparm)``, factorisation (22).

    Phase 12 is phases 11 and 22 in one call: the same work in the same order, so the
    factors are bit-identical (checked on a helix operator).  ``after_analysis`` may
    raise to stop before the numerical factorisation; PARDISO's memory is freed first.
    """
    ps._check_A(A)
    # as pypardiso's factorize: remember the matrix (or its hash) for ps.solve's reuse test
    ps.factorized_A = ps._hash_csr_matrix(A) if A.nnz > ps.size_limit_storage else A.copy()
    b = np.zeros((A.shape[0], 1))
    ps.set_phase(11)
    ps._call_pardiso(A, b)
    try:
        after_analysis(ps.iparm)
    except BaseException:
        ps.free_memory(everything=True)
        raise
    ps.set_phase(22)
    ps._call_pardiso(A, b)


class _Factor:
    """A sparse factorization with a ``solve(b)`` that never refactors."""

    def __init__(self, A: sp.csr_matrix, kind: str = "general", after_analysis=None):
        """``kind``: 'spd' (Cholesky-like), 'symmetric' (indefinite LDLᵀ) or 'general' (LU).

        ``after_analysis(iparm)``, when given and PARDISO is the backend, is called
        between PARDISO's analysis and its numerical factorisation (it may raise).
        """
        self.A = A.tocsr()
        self.A.sort_indices()
        self.analysis_seconds = None
        self.iparm = None
        if has_pardiso():
            import pypardiso

            self.backend = "pardiso"
            self._ps = pypardiso.PyPardisoSolver(mtype={"spd": 2, "symmetric": -2, "general": 11}[kind])
            if kind != "general":
                self.A = _upper_with_diagonal(self.A)
            if after_analysis is None:
                self._ps.factorize(self.A)
            else:
                _pardiso_factorize(self._ps, self.A, after_analysis)
            self.iparm = self._ps.iparm.copy()
        else:  # pragma: no cover - exercised only where MKL is missing
            self.backend = "superlu"
            self._lu = spla.splu(self.A.tocsc())

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Back-solve with the stored factors.

        PARDISO's multi-threaded solve phase differs between calls in the last
        bits (measured: 1e-11 relative); on one MKL thread it is bit-reproducible
        (needed for bit-identical restarts) and, for the sizes here, no slower.
        The factorization keeps all threads.
        """
        if self.backend == "pardiso":
            ps = self._ps
            ps._check_A(self.A)  # sets the CSR/CSC flag only; cheap
            ps.set_phase(33)
            lib = ps.libmkl
            previous = lib.MKL_Set_Num_Threads_Local(1)
            try:
                return ps._call_pardiso(self.A, np.asfortranarray(b, dtype=float))
            finally:
                lib.MKL_Set_Num_Threads_Local(previous)
        return self._lu.solve(b)

    def free(self) -> None:
        if self.backend == "pardiso":
            self._ps.free_memory(everything=True)


class Solver:
    """Common interface: ``solve(rhs, x0=None) -> x`` with stats in ``info``."""

    name = "base"

    def __init__(self, problem: StokesProblem):
        self.problem = problem
        self.info: dict = {"solver": self.name}

    def solve(self, rhs: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


class DirectSolver(Solver):
    """PARDISO (or SuperLU) factorisation of the whole saddle matrix, with a memory guard.

    Parameters
    ----------
    problem : StokesProblem
        The operator.
    force : bool
        Factor even when the memory estimate exceeds the available memory (the
        excess is logged as a warning).

    Raises
    ------
    fem_flag.errors.ResourceError
        If, without ``force``, the fitted estimate
        (:func:`~fem_flag.fem.resources.estimate_factor_memory`, checked before any
        work) or PARDISO's analysis figure
        (:func:`~fem_flag.fem.resources.pardiso_analysis_memory`, checked before the
        numerical factorisation) exceeds the available memory.

    Notes
    -----
    ``info`` records ``memory_estimate`` (the fit) and, with PARDISO,
    ``memory_analysis`` (bytes, margins included).
    """

    name = "direct"

    def __init__(self, problem: StokesProblem, force: bool = False):
        super().__init__(problem)
        n = problem.n_unknowns
        estimate = estimate_factor_memory(n)
        self.info["memory_estimate"] = estimate
        check_memory(estimate, n, force)
        t0 = time.perf_counter()

        def after_analysis(iparm):
            self.info["memory_analysis"] = needed = pardiso_analysis_memory(iparm)
            logger.info("PARDISO analysis in %.2f s: %.2f GB with margin (fit: %.2f GB)",
                        time.perf_counter() - t0, needed / 1e9, estimate / 1e9)
            check_memory(needed, n, force, what="direct factorisation (PARDISO analysis)")

        # symmetric indefinite LDLᵀ: half the memory and time of LU, same residual
        self._f = _Factor(problem.saddle_matrix(), kind="symmetric", after_analysis=after_analysis)
        self.info.update(backend=self._f.backend, factor_seconds=time.perf_counter() - t0)

    def solve(self, rhs, x0=None):
        return self._f.solve(rhs)

    def solve_many(self, rhs: np.ndarray) -> np.ndarray:
        """(n, k) solutions of k right-hand sides (n, k) in one back-solve with the stored factors
        (PARDISO's ``nrhs = k``: one pass over the factors for all columns)."""
        return self._f.solve(rhs)


class SchurCGSolver(Solver):
    name = "schur-cg"

    def __init__(self, problem: StokesProblem, rtol: float = 1e-10, maxiter: int = 2000):
        super().__init__(problem)
        t0 = time.perf_counter()
        A = problem.velocity_block()
        self._A = _Factor(A, kind="spd")
        self._B = problem.divergence_blocks()
        self._mp = problem.pressure_mass_diagonal()
        dinv = sp.diags(1.0 / A.diagonal())
        self._SD = _Factor(sum(Bi @ dinv @ Bi.T for Bi in self._B).tocsr(), kind="spd")
        self.rtol, self.maxiter = rtol, maxiter
        self.info.update(backend=self._A.backend, factor_seconds=time.perf_counter() - t0)

    def _ainv(self, f: np.ndarray) -> np.ndarray:
        return self._A.solve(f)

    def solve(self, rhs, x0=None):
        nf, npr, d = self.problem.n_free, self.problem.n_pressure, self.problem.dim
        f = rhs[: d * nf].reshape(d, nf).T  # (nf, d): one right-hand side per component at once
        Af = self._ainv(f)
        g = -sum(self._B[i] @ Af[:, i] for i in range(d))

        def S(p):
            w = np.column_stack([self._B[i].T @ p for i in range(d)])
            Aw = self._ainv(w)
            return sum(self._B[i] @ Aw[:, i] for i in range(d))

        op = spla.LinearOperator((npr, npr), matvec=S, dtype=float)
        M = spla.LinearOperator((npr, npr), matvec=lambda r: r / self._mp + self._SD.solve(r), dtype=float)
        p0 = None if x0 is None else x0[d * nf :]
        its = [0]

        def count(_):
            its[0] += 1

        p, status = spla.cg(op, g, x0=p0, rtol=self.rtol, maxiter=self.maxiter, M=M, callback=count)
        if status != 0:
            raise RuntimeError(f"schur-cg did not converge in {self.maxiter} iterations")
        w = np.column_stack([self._B[i].T @ p for i in range(d)])
        u = Af + self._ainv(w)
        self.info["iterations"] = its[0]
        return np.concatenate([u.T.ravel(), p])


class MinresSolver(Solver):
    name = "minres"

    def __init__(self, problem: StokesProblem, rtol: float = 1e-10, maxiter: int = 5000):
        import pyamg

        super().__init__(problem)
        t0 = time.perf_counter()
        self._K = problem.saddle_matrix()
        A = problem.velocity_block()
        self._amg = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric")
        self._mp = problem.pressure_mass_diagonal()
        self.rtol, self.maxiter = rtol, maxiter
        self.info.update(backend="pyamg", factor_seconds=time.perf_counter() - t0)

    def solve(self, rhs, x0=None):
        nf, npr, d = self.problem.n_free, self.problem.n_pressure, self.problem.dim
        amg, mp = self._amg, self._mp

        def prec(r):
            out = np.empty_like(r)
            for i in range(d):
                out[i * nf : (i + 1) * nf] = amg.solve(r[i * nf : (i + 1) * nf], maxiter=1, cycle="V", tol=1e-30)
            out[d * nf :] = r[d * nf :] / mp
            return out

        n = d * nf + npr
        M = spla.LinearOperator((n, n), matvec=prec, dtype=float)
        its = [0]

        def count(_):
            its[0] += 1

        x, status = spla.minres(self._K, rhs, x0=x0, M=M, rtol=self.rtol, maxiter=self.maxiter, callback=count)
        if status != 0:
            raise RuntimeError(f"minres did not converge in {self.maxiter} iterations")
        self.info["iterations"] = its[0]
        return x


SOLVERS = {"direct": DirectSolver, "schur-cg": SchurCGSolver, "minres": MinresSolver}


def solve_many(solver: Solver, rhs: np.ndarray) -> np.ndarray:
    """Solutions (n, k) of the right-hand sides ``rhs`` (n, k): one multi-right-hand-side back-solve
    if the solver has one (direct), else column by column (the iterative solvers)."""
    if rhs.ndim != 2:
        raise ValueError(f"rhs must be (n, k), got shape {rhs.shape}")
    many = getattr(solver, "solve_many", None)
    if many is not None:
        return many(rhs)
    return np.column_stack([solver.solve(rhs[:, j]) for j in range(rhs.shape[1])])


def choose_solver(n_unknowns: int, coupled: bool = False) -> str:
    """The strategy ``auto`` picks for a system of this size (``coupled``: the velocity
    components are coupled by a grad-div term, which Schur-CG's one scalar block cannot take)."""
    if n_unknowns <= DIRECT_LIMIT:
        return "direct"
    if n_unknowns <= SCHUR_LIMIT and not coupled:
        return "schur-cg"
    return "minres"


def make_solver(problem: StokesProblem, kind: str = "auto", force: bool = False) -> Solver:
    """Set up (factor) a solver for ``problem``.

    Parameters
    ----------
    problem : StokesProblem
        The operator.
    kind : str
        As in the scene's ``[flow] solver``: ``auto``, ``direct``, ``schur-cg`` or ``minres``.
    force : bool
        Let the direct solver factor even when its memory estimate exceeds the
        available memory.

    Returns
    -------
    Solver

    Raises
    ------
    ValueError
        For an unknown ``kind``, or ``schur-cg`` with a grad-div term (its one scalar velocity
        block cannot hold the coupling of the components).
    fem_flag.errors.ResourceError
        When the direct factorisation would not fit in memory (:class:`DirectSolver`).
    """
    if kind == "auto":
        kind = choose_solver(problem.n_unknowns, coupled=problem.grad_div > 0)
        logger.info("solver auto: picked %s for %d unknowns", kind, problem.n_unknowns)
    if kind not in SOLVERS:
        raise ValueError(f"unknown solver {kind!r}; allowed: auto, {', '.join(SOLVERS)}")
    if kind == "schur-cg" and problem.grad_div > 0:
        raise ValueError(f"solver schur-cg cannot take grad_div = {problem.grad_div:g} (it couples the velocity "
                         "components); use direct or minres")
    s = SOLVERS[kind](problem, force=force) if kind == "direct" else SOLVERS[kind](problem)
    logger.info("solver %s set up in %.2f s", kind, s.info["factor_seconds"])
    return s

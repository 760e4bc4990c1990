"""Oldroyd-B fluid on triangles (2-D) and tetrahedra (3-D): DEVSS-G / SUPG, decoupled time stepping.

Equations (units of DESIGN §1; ∇u has entries (∇u)_ij = ∂u_i/∂x_j, so for the
shear u = γ̇ y x̂ the only entry is (∇u)_xy = γ̇)::

    −η_s Δu + ∇p = ∇·τ + f,     ∇·u = 0,                         (momentum, no inertia)
    τ + λ (∂τ/∂t + u·∇τ − ∇u·τ − τ·∇uᵀ) = η_p (∇u + ∇uᵀ).           (upper-convected Maxwell part)

Formulation (DEVSS-G)
---------------------
Unknowns: velocity u ∈ P2 (continuous), pressure p ∈ P1 (Taylor–Hood), polymer
stress τ ∈ P1 (default) or P2 (continuous, symmetric: 3 components in 2-D, 6 in
3-D) and the projected velocity gradient G ∈ (same space as τ)^{d×d},
∫ G:H = ∫ ∇u:H.  The momentum weak form, for all (v, q)::

    (η_s + α) ∫ ∇u:∇v − ∫ p ∇·v + (1/ε) ∫_B (u − u_B)·v
        = − ∫ τ:∇v + α ∫ G:∇v + ∫ f·v,          − ∫ q ∇·u = 0.

The α terms (α = η_p by default) cancel in the continuum (G = ∇u) and add an
elliptic velocity term of size α to the discrete problem: this is what lets the
solver go to η_s → 0 and to higher Wi than the plain three-field method.
DEVSS-G rather than EVSS: EVSS substitutes Σ = τ − 2η_p D(u) and then needs the
upper-convected derivative of D(u), i.e. second derivatives of a P2 field;
DEVSS-G only needs G, a continuous L2 projection of ∇u, and keeps τ as the
unknown (so the conformation c = I + λτ/η_p is monitored directly, and the
same stress unknowns serve the log-conformation variant).  ∇u:∇v rather than
2D(u):D(v): the velocity components decouple (one scalar P2 block, as in
:mod:`fem_flag.fem.stokes`), and for divergence-free u both give the same
solution; the natural boundary condition is (η_s+α)∂u/∂n − p n + (τ − αG)·n = 0.

The stress space is continuous P1 by default: with P2 velocity the P1 space
holds ∇u's projection at the accuracy the Taylor–Hood pair has anyway (H¹ error
of u is O(h²)), it is 8× (3-D) fewer unknowns than P2, and P1 DEVSS-G/SUPG is the
classical combination (Guénette & Fortin 1995; Liu, Bornside, Armstrong & Brown
1998).  ``stress_degree=2`` is offered.

The constitutive equation is hyperbolic; it is stabilised by SUPG (Brooks &
Hughes) on the full residual: the test function is ψ + δ u·∇ψ with
δ = 1 / sqrt((2|u|/h)² + (1/λ)²), h the element diameter (δ|u| ≤ h/2; δ is
independent of dt so the steady state does not depend on the time step).

Time stepping (decoupled, semi-implicit)
----------------------------------------
One step n → n+1 (``order=1``: backward Euler, first order; ``order=2``:
BDF2 with second-order extrapolation u*, G* = 2(·)ⁿ − (·)ⁿ⁻¹, first step BDF1)::

    1. stress:    λ (a τⁿ⁺¹ − hist)/dt + τⁿ⁺¹ + λ (u*·∇τⁿ⁺¹ − G*·τⁿ⁺¹ − τⁿ⁺¹·G*ᵀ)
                  = η_p (G* + G*ᵀ) + s           (linear in τⁿ⁺¹, implicit; SUPG)
    2. momentum:  Stokes with −∇·τⁿ⁺¹ and αG* on the right-hand side; the
                  operator is constant: factored once, one back-solve per step
    3. G:         Gⁿ⁺¹ = L2 projection of ∇uⁿ⁺¹ (mass matrix factored once).

The stress operator depends on u* and is assembled every step (vectorised
element loop over a fixed sparsity pattern); it is solved by GMRES
preconditioned with the LU of an earlier step's operator, refactored only when
GMRES needs more than ``stress_maxiter`` iterations (``stress_solver='direct'``:
LU every step).  An unchanged operator reuses its LU directly.  The steady state of the scheme
satisfies the steady discrete equations whatever dt, so :meth:`steady`
pseudo-time-steps with a large dt.

Log-conformation (``log_conformation=True``)
--------------------------------------------
Fattal & Kupferman (2004) carry ψ = log c, c = I + λτ/η_p, so that c = e^ψ
stays positive definite whatever the discretisation does; the loss of
positive definiteness of c in the τ formulation is how advection of steep
exponential stress layers breaks down at high De.  Here one step is a Lie
splitting of the constitutive equation into its local part and advection::

    1. local:     c* advances dc/dt = ∇uⁿ c + c ∇uⁿᵀ + (I − c)/λ over dt from
                  cⁿ = exp ψⁿ at every quadrature point (∇uⁿ of the P2 velocity,
                  frozen): c* = e^{−dt/λ} F c Fᵀ + (1 − e^{−dt/λ}) F_h F_hᵀ with F the
                  (1,1) Padé propagator (I − ∇u dt/2)⁻¹(I + ∇u dt/2) (exact for
                  simple shear) and F_h the one of dt/2 (midpoint rule for the
                  relaxation integral): local error O(dt³), and c* is SPD whenever
                  cⁿ is, at any dt (numba kernel, fem_flag.kernels.conformation)
    2. advection: (ψⁿ⁺¹ − log c*)/dt + u·∇ψⁿ⁺¹ = 0, SUPG, one scalar operator
                  for all components (factored once per step, multi-RHS solve)
    3. τⁿ⁺¹ = (η_p/λ)(exp ψⁿ⁺¹ − I); then momentum and G as above.

The local step in c solves the same ODE as FK's decomposition of ∇u into
rotation, stretch and the c⁻¹-weighted part, but implicitly-congruently rather
than by their explicit update of ψ, so the stiff relaxation term e^{−ψ}/λ of
small eigenvalues sets no step limit.  Doing it at the quadrature points and
letting the advection solve project ψ* back onto P1 avoids a nodal value of the
projected gradient (poor at walls).  The splitting is first order in dt and,
unlike the τ scheme, its steady state carries an O(dt) splitting error:
use a dt that has been shown small enough (time-step study) rather than the
large pseudo-time steps :meth:`steady` takes by default.  A ψ eigenvalue
beyond ``LOG_EIG_MAX`` stops the run ('log-conformation diverged').

Breakdown
---------
At every monitor step the minimum eigenvalue of the conformation
c = I + λ τ/η_p over the stress nodes is recorded; if it drops below
``breakdown_eigenvalue`` (0 by default) or a field is non-finite, the solver
raises :class:`ViscoelasticBreakdown` with the time and the reason, and the
fields keep the last good state.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from skfem import (
    Basis,
    BilinearForm,
    ElementTetP1,
    ElementTetP2,
    ElementTriP1,
    ElementTriP2,
    MeshTet,
    MeshTri,
    asm,
)

from fem_flag.fem.periodic import periodic_projection
from fem_flag.fem.solvers import _Factor
from fem_flag.fem.stokes import laplace, mass  # the same scalar forms serve 2-D and 3-D

logger = logging.getLogger(__name__)

__all__ = ["OldroydBSolver", "ViscoelasticBreakdown", "stress_components"]

#: The stress factorization is reused when the new operator differs from the
#: factored one by less than this (relative, max norm): round-off level, so a
#: steady velocity field reuses it and nothing else does.
REUSE_RTOL = 1e-12

#: Quadrature order: P2×P2 penalty mass needs 4 (stokes.py); SUPG terms with a
#: P2 velocity times P1 gradients are order ≤ 4 for P1 stress as well.
INTORDER = 4

#: Log-conformation: stop when an eigenvalue of ψ = log c exceeds this
#: (c ~ e^{40} ~ 2e17: the stress has diverged, not merely grown).
LOG_EIG_MAX = 40.0


class ViscoelasticBreakdown(RuntimeError):
    """The Oldroyd-B integration cannot continue.

    Attributes
    ----------
    time : float
        Time of the step that failed (the solver keeps the state before it).
    reason : str
        'conformation lost positive definiteness' or 'non-finite'.
    min_eigenvalue : float or None
        Minimum conformation eigenvalue at failure (when known).
    """

    def __init__(self, reason: str, time: float, min_eigenvalue: float | None = None, detail: str = ""):
        self.reason, self.time, self.min_eigenvalue = reason, float(time), min_eigenvalue
        msg = f"viscoelastic breakdown at t = {time:.6g}: {reason}"
        if min_eigenvalue is not None:
            msg += f" (min eig(c) = {min_eigenvalue:.3e})"
        if detail:
            msg += f"; {detail}"
        super().__init__(msg)


def stress_components(dim: int) -> list[tuple[int, int]]:
    """Order of the symmetric stress components: 2-D (xx, xy, yy); 3-D (xx, xy, xz, yy, yz, zz)."""
    return [(i, j) for i in range(dim) for j in range(i, dim)]


def _grad_test(j):
    @BilinearForm
    def f(s, v, w):  # trial s (stress space), test v (velocity): ∫ s ∂_j v
        return s * v.grad[j]

    return f


def _grad_trial(j):
    @BilinearForm
    def f(u, s, w):  # trial u (velocity), test s (stress space): ∫ ∂_j u s
        return u.grad[j] * s

    return f


def _facet_normal(j):
    @BilinearForm
    def f(s, v, w):  # ∫_Γ s n_j v
        return s * v * w.n[j]

    return f


def _div(i):
    @BilinearForm
    def f(u, q, w):
        return u.grad[i] * q

    return f


def _reduced_index(P: sp.csr_matrix) -> np.ndarray:
    """full dof -> reduced dof of a 0/1 merge matrix with one entry per row."""
    P = P.tocsr()
    return P.indices[P.indptr[:-1]].astype(np.int64)


def _values(value, x: np.ndarray, ncomp: int) -> np.ndarray:
    """Evaluate a constant or callable(x) at points x (dim, n) -> (ncomp, n)."""
    if callable(value):
        out = np.asarray(value(x), dtype=float)
    else:
        out = np.asarray(value, dtype=float)
        if out.ndim <= 1:
            out = np.broadcast_to(out.reshape(-1, 1), (out.size, x.shape[1]))
    return np.broadcast_to(out, (ncomp,) + x.shape[1:]).astype(float)


class _Refactor:
    """A general (LU) sparse factorization that is refactored in place.

    One pypardiso solver object lives for the whole run: creating one costs
    ~0.4 s here (it searches the file system for MKL), far more than factoring
    a 2-D stress matrix.  Falls back to SuperLU where MKL is missing.
    """

    def __init__(self):
        from fem_flag.fem.solvers import has_pardiso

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
        if self._ps is not None:
            self._ps._check_A(self.A)
            self._ps.set_phase(33)
            return self._ps._call_pardiso(self.A, np.asfortranarray(b, dtype=float))
        return self._lu.solve(b)  # pragma: no cover


@dataclass
class _Monitor:
    t: list = field(default_factory=list)
    min_eig: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)


class OldroydBSolver:
    """Oldroyd-B flow on a scikit-fem mesh (``MeshTri`` or ``MeshTet``).

    Parameters
    ----------
    mesh : skfem.MeshTri or skfem.MeshTet
        Linear simplex mesh with named ``mesh.boundaries`` (and
        ``mesh.subdomains`` if a body is given by name).
    eta_s, eta_p : float
        Solvent and polymer viscosities (η_s = 1 in the paper's units; η_s may
        be 0 only if alpha > 0).
    lam : float
        Relaxation time λ (1/ω); λ = 0 gives the Newtonian limit τ = η_p(G + Gᵀ).
    dirichlet : dict, optional
        ``{boundary_name: value}`` with value a constant velocity (length dim)
        or ``callable(x) -> (dim, n)`` for x of shape (dim, n).  All velocity
        components are prescribed there.  Unnamed boundaries are natural.
    body_cells : int array or str, optional
        Elements of a rigid body subdomain (or the name of a subdomain).
    body_velocity : constant or callable(x) -> (dim, n), optional
        u_B on the body (default 0).
    penalty : float, optional
        ε of the body term (1/ε)∫_B (u − u_B)·v (required with a body).
    period : float, optional
        x period: the x faces' dofs are merged (``fem.periodic``).
    stress_degree : 1 or 2
        Degree of the continuous stress (and G) space.
    supg : bool
        SUPG on the constitutive equation.
    log_conformation : bool
        Carry ψ = log c instead of τ (Fattal & Kupferman 2004; scheme in the
        module docstring): c = exp ψ is positive definite by construction.
        Needs lam > 0, eta_p > 0 and order = 1.
    alpha : float, optional
        DEVSS-G parameter (default η_p).
    order : 1 or 2
        Time scheme (backward Euler or BDF2 with extrapolated velocity).
    body_force : callable(x) -> (dim, ...) , optional
        f in the momentum equation, evaluated at quadrature points.
    stress_source : callable(x) -> (ncomp, ...), optional
        Extra source s in the constitutive equation (manufactured solutions).
    breakdown_eigenvalue : float
        Raise :class:`ViscoelasticBreakdown` when min eig(c) drops below it.
    torque_origin : array, optional
        Reference point of torques (default 0).
    stress_solver : 'auto', 'direct' or 'gmres'
        'direct': LU of the stress operator every step (reused while the
        operator is unchanged).  'gmres': GMRES preconditioned by the last LU,
        refactored only when GMRES needs more than ``stress_maxiter``
        iterations to reach ``stress_rtol`` (measured: ~3 iterations per step
        at dt = 0.0025, one LU per run; 3-D LU with fill costs 10–20× a 2-D
        one).  'auto' = 'gmres'.
    advection_drift : array (dim,), optional
        Constant velocity added to u in the stress advection u·∇τ (and in the SUPG
        weight) only: the frame velocity when the equations are solved in a frame
        moving with −drift relative to the one u is written in (the helix frame,
        DESIGN §2: the shape is steady there).  ∇u, and so the upper-convected
        terms, are unchanged by a uniform drift.
    force_free_boundaries : sequence of str, optional
        Boundaries (with Dirichlet data) whose velocity gets an extra W e_axis,
        W chosen at every momentum solve so that the body's force along
        ``force_free_axis`` vanishes: a free swimmer, seen from its own frame, with
        the outer walls moving at W relative to it (:attr:`free_velocity`).  The
        momentum problem is linear in W at given τ, so W costs one stored unit
        response (solved once at set-up) and a dot product per step.
    force_free_axis : int
        Axis of the free translation (default 0, x).
    natural_bc : 'solvent' or 'total'
        On boundaries without Dirichlet data: 'solvent' (default) imposes
        (η_s+α)∂u/∂n − p n = 0 (polymer traction passed through: fully
        developed outflow is undisturbed; λ → 0 gives the Newtonian do-nothing
        condition); 'total' imposes (η_s+α)∂u/∂n − p n + (τ − αG)·n = 0.
    """

    def __init__(
        self,
        mesh,
        *,
        eta_s: float,
        eta_p: float,
        lam: float,
        dirichlet: dict | None = None,
        body_cells=None,
        body_velocity=None,
        penalty: float | None = None,
        period: float | None = None,
        stress_degree: int = 1,
        supg: bool = True,
        log_conformation: bool = False,
        alpha: float | None = None,
        order: int = 1,
        body_force=None,
        stress_source=None,
        breakdown_eigenvalue: float = 0.0,
        torque_origin=None,
        natural_bc: str = "solvent",
        stress_solver: str = "auto",
        stress_rtol: float = 1e-10,
        stress_maxiter: int = 20,
        advection_drift=None,
        force_free_boundaries=None,
        force_free_axis: int = 0,
    ):
        if log_conformation and (lam <= 0 or eta_p <= 0):
            raise ValueError("log_conformation needs lam > 0 and eta_p > 0 (the conformation is I otherwise)")
        if log_conformation and order != 1:
            raise ValueError("log_conformation is first order in time (Lie splitting): use order=1")
        if eta_s < 0 or eta_p < 0 or lam < 0:
            raise ValueError(f"eta_s, eta_p, lam must be >= 0, got {eta_s}, {eta_p}, {lam}")
        if order not in (1, 2):
            raise ValueError(f"order must be 1 or 2, got {order}")
        if stress_degree not in (1, 2):
            raise ValueError(f"stress_degree must be 1 or 2, got {stress_degree}")
        t0 = time.perf_counter()
        self.mesh = mesh
        self.dim = dim = mesh.dim()
        if isinstance(mesh, MeshTri):
            eu, ep, es = ElementTriP2(), ElementTriP1(), (ElementTriP1() if stress_degree == 1 else ElementTriP2())
        elif isinstance(mesh, MeshTet):
            eu, ep, es = ElementTetP2(), ElementTetP1(), (ElementTetP1() if stress_degree == 1 else ElementTetP2())
        else:
            raise TypeError(f"mesh must be a linear MeshTri or MeshTet, got {type(mesh).__name__}")
        self.eta_s, self.eta_p, self.lam = float(eta_s), float(eta_p), float(lam)
        self.advection_drift = np.zeros(dim) if advection_drift is None else np.asarray(advection_drift, float)
        if self.advection_drift.shape != (dim,):
            raise ValueError(f"advection_drift must have length {dim}, got {self.advection_drift.shape}")
        self.alpha = float(eta_p if alpha is None else alpha)
        if self.eta_s + self.alpha <= 0:
            raise ValueError("eta_s + alpha must be > 0")
        self.order, self.supg, self.period = order, bool(supg), period
        self.log_conformation = bool(log_conformation)
        self.breakdown_eigenvalue = float(breakdown_eigenvalue)
        self.comps = stress_components(dim)
        self.ncomp = len(self.comps)
        self._comp_index = {}
        for c, (i, j) in enumerate(self.comps):
            self._comp_index[(i, j)] = self._comp_index[(j, i)] = c
        self.torque_origin = np.zeros(dim) if torque_origin is None else np.asarray(torque_origin, float)
        self.timings = {"setup": 0.0, "assemble_stress": 0.0, "factor_stress": 0.0, "solve_stress": 0.0,
                        "stokes_solve": 0.0, "projection": 0.0, "monitor": 0.0}
        self.steps = 0
        self.stress_factorizations = 0
        self.gmres_iterations = 0
        if stress_solver == "auto":
            stress_solver = "gmres"
        if stress_solver not in ("direct", "gmres"):
            raise ValueError(f"stress_solver must be 'auto', 'direct' or 'gmres', got {stress_solver!r}")
        self.stress_solver, self.stress_rtol, self.stress_maxiter = stress_solver, stress_rtol, stress_maxiter

        # --- bases -----------------------------------------------------------
        self.ub = ub = Basis(mesh, eu, intorder=INTORDER)
        self.pb = pb = ub.with_element(ep)
        self.sb = sb = ub.with_element(es)
        self.Pu = periodic_projection(ub.doflocs, period)
        self.Pp = periodic_projection(pb.doflocs, period)
        self.Ps = periodic_projection(sb.doflocs, period)
        self.nu, self.np_, self.ns = self.Pu.shape[1], self.Pp.shape[1], self.Ps.shape[1]
        self._su = _reduced_index(self.Pu)
        self._ss = _reduced_index(self.Ps)

        # --- body ------------------------------------------------------------
        if isinstance(body_cells, str):
            body_cells = mesh.subdomains[body_cells]
        self.body_cells = np.zeros(0, np.int64) if body_cells is None else np.asarray(body_cells, np.int64)
        if self.body_cells.size and (penalty is None or penalty <= 0):
            raise ValueError("a body needs penalty > 0")
        self.penalty = penalty
        K = asm(laplace, ub)
        if self.body_cells.size:
            bb = Basis(mesh, eu, elements=self.body_cells, intorder=INTORDER)
            Mb = asm(mass, bb)
            self._body_basis = bb
        else:
            Mb = sp.csr_matrix(K.shape)
        PuT = self.Pu.T.tocsr()
        self.Kr = (PuT @ K @ self.Pu).tocsr()
        self.Mbr = (PuT @ Mb @ self.Pu).tocsr()
        self.Dr = [(self.Pp.T @ asm(_div(i), ub, pb) @ self.Pu).tocsr() for i in range(dim)]
        # ∫ s ∂_j v: velocity rows, stress columns (reduced)
        self.Er = [(PuT @ asm(_grad_test(j), sb, ub) @ self.Ps).tocsr() for j in range(dim)]
        # ∫ ∂_j u s: stress rows, velocity columns (reduced) and the stress mass
        self.Cr = [(self.Ps.T @ asm(_grad_trial(j), ub, sb) @ self.Pu).tocsr() for j in range(dim)]
        self.Msr = (self.Ps.T @ asm(mass, sb) @ self.Ps).tocsr()
        self._Ms_factor = _Factor(self.Msr, kind="spd")

        # --- Dirichlet data, fixed unknowns ----------------------------------
        self.dirichlet = dict(dirichlet or {})
        bnd = mesh.boundaries or {}
        for name in self.dirichlet:
            if name not in bnd:
                raise KeyError(f"dirichlet: no boundary named {name!r}; mesh has {sorted(bnd)}")
        self._bdofs = {}  # boundary name -> reduced velocity dofs
        for name, facets in bnd.items():
            full = ub.get_dofs(facets=np.asarray(facets)).all()
            self._bdofs[name] = np.unique(self._su[full])
        ufixed_val = np.full((dim, self.nu), np.nan)
        csc = self.Pu.tocsc()
        rep = csc.indices[csc.indptr[:-1]]  # one full dof per reduced dof
        for name, value in self.dirichlet.items():
            d = self._bdofs[name]
            ufixed_val[:, d] = _values(value, ub.doflocs[:, rep[d]], dim)
        self._ufixed_mask = ~np.isnan(ufixed_val[0])
        self._ufixed_val = np.nan_to_num(ufixed_val)
        self._rep_u = rep

        # natural boundary present? else pin one pressure dof
        bfac = mesh.boundary_facets()
        dir_fac = np.unique(np.concatenate([np.asarray(bnd[n]) for n in self.dirichlet] or [np.zeros(0, int)]))
        natural = np.setdiff1d(bfac, dir_fac)
        if period is not None and natural.size:
            xf = mesh.p[0, mesh.facets[:, natural]]
            x0 = mesh.p[0].min()
            on_x = np.all(np.abs(xf - x0) < 1e-6 * period, axis=0) | np.all(
                np.abs(xf - (x0 + period)) < 1e-6 * period, axis=0
            )
            natural = natural[~on_x]
        self.pin_pressure = natural.size == 0
        self.natural_facets = natural
        # natural boundaries: pass the polymer traction through, so that the
        # natural condition is the solvent "do-nothing" (η_s+α)∂u/∂n − p n = 0,
        # which fully developed channel flow satisfies (the bare weak form
        # would impose (τ − αG)·n + … = 0 there and distort an outflow)
        self.Fr = None
        if natural_bc == "solvent" and natural.size and (self.eta_p > 0 or self.alpha > 0):
            from skfem import FacetBasis

            fbu = FacetBasis(mesh, eu, facets=natural, intorder=INTORDER)
            fbs = FacetBasis(mesh, es, facets=natural, intorder=INTORDER)
            self.Fr = [(PuT @ asm(_facet_normal(j), fbs, fbu) @ self.Ps).tocsr() for j in range(dim)]
        elif natural_bc not in ("solvent", "total"):
            raise ValueError(f"natural_bc must be 'solvent' or 'total', got {natural_bc!r}")

        # full reduced saddle matrix, order [u_0 .. u_{d-1}, p]
        A = (self.eta_s + self.alpha) * self.Kr
        if self.body_cells.size:
            A = A + self.Mbr / self.penalty
        self._Au = A.tocsr()
        Z = None
        blocks = [[A if i == j else Z for j in range(dim)] + [-self.Dr[i].T] for i in range(dim)]
        blocks.append([-self.Dr[i] for i in range(dim)] + [None])
        S = sp.bmat(blocks, format="csr")
        n_all = S.shape[0]
        fixed = np.zeros(n_all, bool)
        for i in range(dim):
            fixed[i * self.nu : (i + 1) * self.nu] = self._ufixed_mask
        if self.pin_pressure:
            fixed[dim * self.nu] = True
        self._S = S
        self._fixed = np.flatnonzero(fixed)
        self._free = np.flatnonzero(~fixed)
        self._x_fixed = np.concatenate([self._ufixed_val[i] for i in range(dim)] + [np.zeros(self.np_)])[
            self._fixed
        ]
        Sff = S[self._free][:, self._free].tocsr()
        self._Sfc = S[self._free][:, self._fixed].tocsr()
        tf = time.perf_counter()
        self._stokes = _Factor(Sff, kind="symmetric")
        self.timings["factor_stokes"] = time.perf_counter() - tf

        # body velocity and constant load
        xq = np.asarray(ub.global_coordinates())  # (dim, ne, nq)
        self._fconst = np.zeros((dim, self.nu))
        if self.body_cells.size:
            ubv = np.zeros((dim, ub.N)) if body_velocity is None else _values(body_velocity, ub.doflocs, dim)
            self._uB = ubv
            self._fB = (PuT @ (Mb @ ubv.T)).T  # ∫_B u_B φ (reduced), without the 1/ε
            self._fconst += self._fB / self.penalty
        else:
            self._uB = None
        if body_force is not None:
            fq = _values(body_force, xq, dim)
            for i in range(dim):
                self._fconst[i] += self._load(ub, fq[i], self._su)

        # --- force-free translation: unit response to W = 1 on the given boundaries
        self.free_velocity = None
        self._ff = None
        if force_free_boundaries:
            if not self.body_cells.size:
                raise ValueError("force_free_boundaries needs a body (the force that is made to vanish)")
            if not 0 <= force_free_axis < dim:
                raise ValueError(f"force_free_axis must be in [0, {dim}), got {force_free_axis}")
            for name in force_free_boundaries:
                if name not in self.dirichlet:
                    raise KeyError(f"force_free_boundaries: {name!r} has no Dirichlet data")
            x1 = np.zeros(S.shape[0])
            for name in force_free_boundaries:
                x1[force_free_axis * self.nu + self._bdofs[name]] = 1.0
            x1f = x1[self._fixed]
            xs = np.zeros(S.shape[0])
            xs[self._free] = self._stokes.solve(-(self._Sfc @ x1f))
            xs[self._fixed] = x1f
            u1 = xs[: dim * self.nu].reshape(dim, self.nu)
            self._ff = {"axis": int(force_free_axis), "x1": xs,
                        "F1": float(np.sum(self.Mbr @ u1[force_free_axis])) / self.penalty}
            if abs(self._ff["F1"]) < 1e-300:
                raise ValueError("force_free_boundaries: moving them exerts no force on the body")

        # --- precomputed element data of the stress space -------------------
        self._prepare_stress_assembly(stress_source, xq)

        # --- state (reduced numbering) ---------------------------------------
        self.time = 0.0
        self.tau_r = np.zeros((self.ncomp, self.ns))
        self._tau_prev = None
        self._u_prev = None
        self._G_prev = None
        self._stress_factor = None
        self._stress_u_key = None
        self.psi_r = np.zeros((self.ncomp, self.ns)) if self.log_conformation else None
        self.monitor = _Monitor()
        # initial Stokes state (τ = 0)
        self.G_r = np.zeros((dim, dim, self.ns))
        self._solve_momentum(self.tau_r, self.G_r)
        self.G_r = self._project_gradient(self.u_r)
        self.timings["setup"] = time.perf_counter() - t0
        logger.info(
            "Oldroyd-B (%d-D): %d cells, %d velocity, %d pressure, %d×%d stress unknowns; setup %.2f s",
            dim, mesh.t.shape[1], dim * self.nu, self.np_, self.ncomp, self.ns, self.timings["setup"],
        )

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _load(basis, fq: np.ndarray, red: np.ndarray) -> np.ndarray:
        """∫ f φ_i for quadrature values fq (ne, nq), reduced numbering."""
        out = np.zeros(red.max() + 1)
        for i in range(basis.Nbfun):
            vals = np.einsum("eq,eq,eq->e", fq, np.asarray(basis.basis[i][0]), basis.dx)
            np.add.at(out, red[basis.element_dofs[i]], vals)
        return out

    def _prepare_stress_assembly(self, stress_source, xq):
        sb, ub, mesh = self.sb, self.ub, self.mesh
        self._phi = np.stack([np.asarray(sb.basis[i][0]) for i in range(sb.Nbfun)])  # (nb, ne, nq)
        self._dphi = np.stack([sb.basis[i][0].grad for i in range(sb.Nbfun)])  # (nb, dim, ne, nq)
        self._phiu = np.stack([np.asarray(ub.basis[i][0]) for i in range(ub.Nbfun)])  # (nbu, ne, nq)
        self._dphiu = np.stack([ub.basis[i][0].grad for i in range(ub.Nbfun)])  # (nbu, dim, ne, nq)
        self._dx = sb.dx
        self._edofs_s = self._ss[sb.element_dofs]  # (nb, ne) reduced
        self._edofs_u = self._su[ub.element_dofs]
        # element diameter
        t = mesh.t
        h = np.zeros(t.shape[1])
        for a in range(t.shape[0]):
            for b in range(a + 1, t.shape[0]):
                h = np.maximum(h, np.linalg.norm(mesh.p[:, t[a]] - mesh.p[:, t[b]], axis=0))
        self._h = h[:, None]
        # block sparsity pattern of the ncomp × ncomp stress operator
        nb, ne = self._edofs_s.shape
        rows = np.broadcast_to(self._edofs_s[:, None, :], (nb, nb, ne))
        cols = np.broadcast_to(self._edofs_s[None, :, :], (nb, nb, ne))
        # coupled component pairs: (r, r) and, through the upper-convected
        # terms, (i,j) with (k,j) and (i,k)
        pairs = {(r, r) for r in range(self.ncomp)}
        if self.lam > 0:
            for r, (i, j) in enumerate(self.comps):
                for k in range(self.dim):
                    pairs.add((r, self._comp_index[(k, j)]))
                    pairs.add((r, self._comp_index[(i, k)]))
        self._pairs = sorted(pairs)
        R, C = [], []
        for a, b in self._pairs:
            R.append(a * self.ns + rows.ravel())
            C.append(b * self.ns + cols.ravel())
        R, C = np.concatenate(R), np.concatenate(C)
        N = self.ncomp * self.ns
        key = R.astype(np.int64) * N + C
        ukey, inv = np.unique(key, return_inverse=True)
        self._pat_inv = inv
        self._pat_shape = (N, N)
        ur, uc = ukey // N, ukey % N
        self._pat_indices = uc.astype(np.int32)
        self._pat_indptr = np.searchsorted(ur, np.arange(N + 1)).astype(np.int32)
        self._pat_nnz = ukey.size
        # one scalar pattern (the log-conformation advection acts on each component alike)
        key1 = rows.ravel().astype(np.int64) * self.ns + cols.ravel()
        ukey1, self._pat1_inv = np.unique(key1, return_inverse=True)
        self._pat1_indices = (ukey1 % self.ns).astype(np.int32)
        self._pat1_indptr = np.searchsorted(ukey1 // self.ns, np.arange(self.ns + 1)).astype(np.int32)
        self._pat1_nnz = ukey1.size
        if stress_source is not None:
            self._sq = _values(stress_source, xq, self.ncomp)  # (ncomp, ne, nq)
        else:
            self._sq = None

    def _at_quad_u(self, u_r):
        """Velocity (dim, ne, nq) at quadrature points from reduced P2 values."""
        return np.einsum("ieq,die->deq", self._phiu, u_r[:, self._edofs_u])

    def _at_quad_s(self, f_r):
        """Stress-space field(s) (..., ns) -> (..., ne, nq)."""
        return np.einsum("ieq,...ie->...eq", self._phi, f_r[..., self._edofs_s])

    # ---------------------------------------------------------------- momentum
    def _solve_momentum(self, tau_r, G_r):
        t0 = time.perf_counter()
        dim, nu = self.dim, self.nu
        f = self._fconst.copy()
        for i in range(dim):
            for j in range(dim):
                f[i] -= self.Er[j] @ tau_r[self._comp_index[(i, j)]]
                if self.alpha:
                    f[i] += self.alpha * (self.Er[j] @ G_r[i, j])
                if self.Fr is not None:
                    f[i] += self.Fr[j] @ (tau_r[self._comp_index[(i, j)]] - self.alpha * G_r[i, j])
        b = np.concatenate([f[i] for i in range(dim)] + [np.zeros(self.np_)])
        self._b_full = b
        rhs = b[self._free] - self._Sfc @ self._x_fixed
        xf = self._stokes.solve(rhs)
        x = np.empty(b.size)
        x[self._free] = xf
        x[self._fixed] = self._x_fixed
        if self._ff is not None:  # add W × unit response so that the body's force vanishes
            a = self._ff["axis"]
            ua = x[a * nu : (a + 1) * nu]
            F = (float(np.sum(self.Mbr @ ua)) - float(np.sum(self._fB[a]))) / self.penalty
            W = -F / self._ff["F1"]
            x = x + W * self._ff["x1"]
            self.free_velocity = W
        self._x = x
        self.u_r = x[: dim * nu].reshape(dim, nu)
        self.p_r = x[dim * nu :]
        self.timings["stokes_solve"] += time.perf_counter() - t0

    def _project_gradient(self, u_r):
        t0 = time.perf_counter()
        dim = self.dim
        rhs = np.stack([self.Cr[j] @ u_r[i] for i in range(dim) for j in range(dim)], axis=1)
        G = self._Ms_factor.solve(rhs).T.reshape(dim, dim, self.ns)
        self.timings["projection"] += time.perf_counter() - t0
        return G

    # ------------------------------------------------------------------ stress
    def _assemble_stress(self, u_r, G_r, a0, hist_r, dt):
        """Matrix and right-hand side of the linear stress equation."""
        lam, dim, nc = self.lam, self.dim, self.ncomp
        uq = self._at_quad_u(u_r) + self.advection_drift[:, None, None]  # advecting velocity (dim, ne, nq)
        Gq = self._at_quad_s(G_r)  # (dim, dim, ne, nq)
        phi, dx = self._phi, self._dx
        test, adv = self._supg_test(uq)  # φ + δ u·∇φ (φ if λ = 0) and u·∇φ
        c0 = 1.0 + (lam * a0 / dt if lam > 0 else 0.0)
        trial = c0 * phi + lam * adv
        wt = test * dx  # (nb, ne, nq)
        base = np.einsum("ieq,jeq->ije", wt, trial)  # (nb, nb, ne)
        blocks = {}
        if lam > 0:
            # −λ Σ_k (G_ik τ_kj + τ_ik G_jk) for row component (i, j)
            mG = {}

            def coup(a, b):
                if (a, b) not in mG:
                    mG[(a, b)] = np.einsum("ieq,jeq,eq->ije", wt, phi, Gq[a, b])
                return mG[(a, b)]

            for r, (i, j) in enumerate(self.comps):
                for k in range(dim):
                    for cc, g in ((self._comp_index[(k, j)], (i, k)), (self._comp_index[(i, k)], (j, k))):
                        blocks[(r, cc)] = blocks.get((r, cc), 0) - lam * coup(*g)
        data = []
        for r, c in self._pairs:
            blk = blocks.get((r, c), 0)
            if r == c:
                blk = blk + base
            data.append(np.broadcast_to(blk, base.shape).ravel())
        vals = np.bincount(self._pat_inv, weights=np.concatenate(data), minlength=self._pat_nnz)
        A = sp.csr_matrix((vals, self._pat_indices, self._pat_indptr), shape=self._pat_shape)
        # right-hand side
        src = np.empty((nc,) + dx.shape)
        for r, (i, j) in enumerate(self.comps):
            src[r] = self.eta_p * (Gq[i, j] + Gq[j, i])
        if lam > 0:
            src += (lam / dt) * self._at_quad_s(hist_r)
        if self._sq is not None:
            src += self._sq
        rhs = np.zeros((nc, self.ns))
        ev = np.einsum("ieq,req->rie", wt, src)  # (nc, nb, ne)
        for r in range(nc):
            rhs[r] = np.bincount(self._edofs_s.ravel(), weights=ev[r].ravel(), minlength=self.ns)
        return A, rhs.ravel()

    # -------------------------------------------------------------- stepping
    def step(self, dt: float) -> None:
        """Advance one step of size dt (order of operations in the module docstring).

        Raises :class:`ViscoelasticBreakdown` on non-finite fields (the state
        is left at the last good step).
        """
        if dt <= 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if self.log_conformation:
            return self._step_log(dt)
        bdf2 = self.order == 2 and self._tau_prev is not None
        if bdf2:
            a0, hist = 1.5, 2.0 * self.tau_r - 0.5 * self._tau_prev
            u_s, G_s = 2 * self.u_r - self._u_prev, 2 * self.G_r - self._G_prev
        else:
            a0, hist, u_s, G_s = 1.0, self.tau_r, self.u_r, self.G_r
        t0 = time.perf_counter()
        A, rhs = self._assemble_stress(u_s, G_s, a0, hist, dt)
        t1 = time.perf_counter()
        self.timings["assemble_stress"] += t1 - t0
        # reuse the factorization when the operator did not change
        key = (a0, dt)
        same = (
            self._stress_factor is not None
            and self._stress_u_key[0] == key
            and self._stress_u_key[1].shape == A.data.shape
            and np.max(np.abs(self._stress_u_key[1] - A.data)) <= REUSE_RTOL * np.max(np.abs(A.data))
        )
        tau_new = None
        if not same and self.stress_solver == "gmres" and self._stress_factor is not None:
            # lagged factorization as preconditioner (the operator changes slowly with u)
            import scipy.sparse.linalg as spla

            t2 = time.perf_counter()
            M = spla.LinearOperator(A.shape, matvec=self._stress_factor.solve, dtype=float)
            its = [0]

            def count(_):
                its[0] += 1

            x0 = self.tau_r.ravel()
            sol, info = spla.gmres(A, rhs, x0=x0, M=M, rtol=self.stress_rtol, atol=0.0, restart=self.stress_maxiter,
                                   maxiter=1, callback=count, callback_type="pr_norm")
            self.gmres_iterations += its[0]
            if info == 0:
                tau_new = sol.reshape(self.ncomp, self.ns)
            self.timings["solve_stress"] += time.perf_counter() - t2
        if tau_new is None:
            if not same:
                if self._stress_factor is None:
                    self._stress_factor = _Refactor()
                self._stress_factor.factor(A)
                self._stress_u_key = (key, A.data.copy())
                self.stress_factorizations += 1
            t2 = time.perf_counter()
            self.timings["factor_stress"] += t2 - t1
            tau_new = self._stress_factor.solve(rhs).reshape(self.ncomp, self.ns)
            self.timings["solve_stress"] += time.perf_counter() - t2
        if not np.all(np.isfinite(tau_new)):
            raise ViscoelasticBreakdown("non-finite", self.time + dt, detail="stress solve")
        state = (self.tau_r, self.u_r, self.p_r, self.G_r, self._x)
        self._solve_momentum(tau_new, G_s)
        if not np.all(np.isfinite(self.u_r)):
            self.tau_r, self.u_r, self.p_r, self.G_r, self._x = state
            raise ViscoelasticBreakdown("non-finite", self.time + dt, detail="momentum solve")
        G_new = self._project_gradient(self.u_r)
        self._tau_prev, self._u_prev, self._G_prev = state[0], state[1], state[3]
        self.tau_r, self.G_r = tau_new, G_new
        self.time += dt
        self.steps += 1

    # ------------------------------------------------------- log-conformation
    def _supg_test(self, uq):
        """Test functions φ + δ u·∇φ (SUPG weight as in the stress equation) and u·∇φ."""
        adv = np.einsum("deq,ideq->ieq", uq, self._dphi)
        if not self.supg or self.lam == 0:
            return self._phi, adv
        lam = self.lam
        speed = np.sqrt(np.sum(uq**2, axis=0))
        delta = lam * self._h / np.sqrt((2 * lam * speed) ** 2 + self._h**2)
        return self._phi + delta * adv, adv

    def _assemble_log_advection(self, u_r, dt):
        """Scalar SUPG matrix of ψ/dt + u·∇ψ (the same for every component of ψ)."""
        uq = self._at_quad_u(u_r) + self.advection_drift[:, None, None]
        test, adv = self._supg_test(uq)
        wt = test * self._dx
        blk = np.einsum("ieq,jeq->ije", wt, self._phi / dt + adv)
        vals = np.bincount(self._pat1_inv, weights=blk.ravel(), minlength=self._pat1_nnz)
        A = sp.csr_matrix((vals, self._pat1_indices, self._pat1_indptr), shape=(self.ns, self.ns))
        return A, wt

    def _nodal_tensor(self, f_r):
        """(ncomp, n) symmetric components -> (n, dim, dim)."""
        T = np.empty((f_r.shape[1], self.dim, self.dim))
        for c, (i, j) in enumerate(self.comps):
            T[:, i, j] = T[:, j, i] = f_r[c]
        return T

    def _nodal_components(self, T):
        return np.stack([T[:, i, j] for (i, j) in self.comps])

    def _exp_nodal(self, psi_r):
        """exp ψ at every stress node, (ns, d, d), and the largest eigenvalue of ψ."""
        from fem_flag.kernels.conformation import exp_sym

        P = np.ascontiguousarray(self._nodal_tensor(psi_r))
        C, wmax = np.empty_like(P), np.empty(P.shape[0])
        exp_sym(P, C, wmax)
        return C, float(wmax.max())

    def _step_log(self, dt: float) -> None:
        """One Lie-split log-conformation step (module docstring)."""
        t0 = time.perf_counter()
        d, nc = self.dim, self.ncomp
        # local step at the quadrature points: ψⁿ interpolated, ∇uⁿ of the P2 velocity itself
        # (fem_flag.kernels.conformation.local_step: Padé propagator, midpoint relaxation)
        from fem_flag.kernels.conformation import local_step

        psi_q = self._at_quad_s(self.psi_r)  # (nc, ne, nq)
        shape = psi_q.shape[1:]
        Pq = np.ascontiguousarray(self._nodal_tensor(psi_q.reshape(nc, -1)))
        uq = self.u_r[:, self._edofs_u]  # (dim, nbu, ne)
        Gq = np.ascontiguousarray(np.einsum("bjeq,ibe->eqij", self._dphiu, uq).reshape(-1, d, d))
        out, wmm = np.empty_like(Pq), np.empty((Pq.shape[0], 2))
        local_step(Pq, Gq, float(dt), self.lam, out, wmm)
        if not (np.all(np.isfinite(out)) and wmm[:, 0].min() > 0):
            raise ViscoelasticBreakdown("non-finite", self.time + dt, detail="local conformation step")
        psi_star = self._nodal_components(out).reshape((nc,) + shape)
        t1 = time.perf_counter()
        self.timings["local_step"] = self.timings.get("local_step", 0.0) + t1 - t0
        A, wt = self._assemble_log_advection(self.u_r, dt)
        # right-hand side ∫ (ψ*/dt)(φ + δ u·∇φ), every component at once
        ev = np.einsum("ieq,req->rie", wt, psi_star / dt)
        rhs = np.stack([np.bincount(self._edofs_s.ravel(), weights=ev[r].ravel(), minlength=self.ns)
                        for r in range(nc)], axis=1)
        t2 = time.perf_counter()
        self.timings["assemble_stress"] += t2 - t1
        if self._stress_factor is None:
            self._stress_factor = _Refactor()
        self._stress_factor.factor(A)
        self.stress_factorizations += 1
        t3 = time.perf_counter()
        self.timings["factor_stress"] += t3 - t2
        psi_new = np.asarray(self._stress_factor.solve(rhs)).reshape(self.ns, nc).T.copy()
        self.timings["solve_stress"] += time.perf_counter() - t3
        if not np.all(np.isfinite(psi_new)):
            raise ViscoelasticBreakdown("non-finite", self.time + dt, detail="log-conformation advection")
        Cn, wmax = self._exp_nodal(psi_new)
        if wmax > LOG_EIG_MAX:
            raise ViscoelasticBreakdown(
                "log-conformation diverged", self.time + dt,
                detail=f"max eig(log c) = {wmax:.3g} > {LOG_EIG_MAX:g}",
            )
        tau_new = (self.eta_p / self.lam) * self._nodal_components(Cn - np.eye(d))
        state = (self.tau_r, self.u_r, self.p_r, self.G_r, self._x)
        self._solve_momentum(tau_new, self.G_r)
        if not np.all(np.isfinite(self.u_r)):
            self.tau_r, self.u_r, self.p_r, self.G_r, self._x = state
            raise ViscoelasticBreakdown("non-finite", self.time + dt, detail="momentum solve")
        self.G_r = self._project_gradient(self.u_r)  # (no BDF2 history: the log form is first order)
        self.tau_r, self.psi_r = tau_new, psi_new
        self.time += dt
        self.steps += 1

    def run(self, t_end: float, dt: float, monitor_every: int = 10, callback=None) -> _Monitor:
        """Step until ``t_end`` (the last step is shortened to land on it).

        Every ``monitor_every`` steps (and at the end) the minimum conformation
        eigenvalue is recorded in ``self.monitor`` and checked against
        ``breakdown_eigenvalue``; then ``callback(self)`` is called.
        Returns ``self.monitor``.
        """
        n = 0
        while self.time < t_end - 1e-12 * max(1.0, abs(t_end)):
            h = min(dt, t_end - self.time)
            if h < 1e-9 * dt:
                break
            self.step(h)
            n += 1
            last = self.time >= t_end - 1e-12 * max(1.0, abs(t_end))
            if n % monitor_every == 0 or last:
                self.check()
                if callback is not None:
                    callback(self)
        return self.monitor

    def check(self) -> float:
        """Record and check the minimum conformation eigenvalue; return it."""
        t0 = time.perf_counter()
        if not (np.all(np.isfinite(self.tau_r)) and np.all(np.isfinite(self.u_r))):
            raise ViscoelasticBreakdown("non-finite", self.time)
        m = self.min_conformation_eigenvalue()
        self.monitor.t.append(self.time)
        self.monitor.min_eig.append(m)
        self.timings["monitor"] += time.perf_counter() - t0
        if m < self.breakdown_eigenvalue:
            raise ViscoelasticBreakdown("conformation lost positive definiteness", self.time, m)
        return m

    def steady(self, dt: float | None = None, tol: float = 1e-8, max_steps: int = 2000, monitor_every: int = 10):
        """Pseudo-time-step to the steady state (the steady discrete equations do not depend on dt).

        Stops when the relative change of τ and u per step is below ``tol``.
        Returns the number of steps taken.
        """
        dt = dt if dt is not None else max(self.lam, 1e-3)
        for k in range(1, max_steps + 1):
            tau0, u0 = self.tau_r.copy(), self.u_r.copy()
            self.step(dt)
            dtau = np.abs(self.tau_r - tau0).max() / max(np.abs(self.tau_r).max(), 1e-300)
            du = np.abs(self.u_r - u0).max() / max(np.abs(self.u_r).max(), 1e-300)
            if k % monitor_every == 0:
                self.check()
            if max(dtau if self.eta_p > 0 else 0.0, du) < tol:
                self.check()
                return k
        raise RuntimeError(f"steady: no convergence to {tol} in {max_steps} steps (last change {max(dtau, du):.2e})")

    # ------------------------------------------------------------------ fields
    @property
    def u(self) -> np.ndarray:
        """Velocity (dim, n_P2dofs) in scikit-fem's scalar P2 numbering (full mesh)."""
        return (self.Pu @ self.u_r.T).T

    @property
    def p(self) -> np.ndarray:
        """Pressure at the P1 dofs (full mesh)."""
        return self.Pp @ self.p_r

    @property
    def tau(self) -> np.ndarray:
        """Polymer stress (dim, dim, n_stress_dofs), symmetric, full mesh."""
        full = (self.Ps @ self.tau_r.T).T
        out = np.empty((self.dim, self.dim, full.shape[1]))
        for c, (i, j) in enumerate(self.comps):
            out[i, j] = out[j, i] = full[c]
        return out

    @property
    def grad_u(self) -> np.ndarray:
        """Projected velocity gradient G_ij ≈ ∂u_i/∂x_j at the stress dofs (full mesh)."""
        return (self.Ps @ self.G_r.reshape(-1, self.ns).T).T.reshape(self.dim, self.dim, -1)

    def min_conformation_eigenvalue(self) -> float:
        """min over stress nodes of the smallest eigenvalue of c = I + λ τ/η_p (1 if λ or η_p is 0)."""
        if self.lam == 0 or self.eta_p == 0:
            return 1.0
        if self.log_conformation:  # c = exp ψ: its eigenvalues are exp of ψ's
            return float(np.exp(np.linalg.eigvalsh(self._nodal_tensor(self.psi_r))[:, 0].min()))
        C = np.eye(self.dim) + (self.lam / self.eta_p) * self._nodal_tensor(self.tau_r)
        return float(np.linalg.eigvalsh(C)[:, 0].min())

    # ------------------------------------------------------------ observables
    def _reaction(self) -> np.ndarray:
        """Residual of the discrete momentum equations at every velocity dof, (dim, nu)."""
        r = self._S @ self._x - self._b_full
        return r[: self.dim * self.nu].reshape(self.dim, self.nu)

    def force(self, name: str) -> np.ndarray:
        """Force of the fluid on a named boundary (traction integral) or body.

        Boundary: the reaction of the discrete momentum equations tested with
        v = e_k on that boundary's dofs (equals −∫ σ·n_fluid dS with
        σ = −pI + η_s(∇u + ∇uᵀ) + τ for the exact solution, and converges
        faster than a pointwise traction).  ``'body'`` (or the name of the
        body subdomain): the penalty force (1/ε)∫_B (u − u_B) dx.
        """
        if name in self._bdofs and name not in ("body",):
            r = self._reaction()
            return -r[:, self._bdofs[name]].sum(axis=1)
        if self.body_cells.size:
            return self._penalty_force()
        raise KeyError(f"no boundary or body named {name!r}")

    def _penalty_force(self):
        if not hasattr(self, "_Mb_full"):
            self._Mb_full = asm(mass, self._body_basis)
        return (self._Mb_full @ (self.u - self._uB).T).sum(axis=0) / self.penalty

    def _arm(self, x):
        return x - self.torque_origin.reshape(-1, 1)

    def torque(self, name: str) -> np.ndarray | float:
        """Torque about ``torque_origin`` of the fluid on a boundary or the body (scalar in 2-D)."""
        if name in self._bdofs and name != "body":
            r = -self._reaction()[:, self._bdofs[name]]
            x = self._arm(self.ub.doflocs[:, self._rep_u[self._bdofs[name]]])
            if self.period is not None:
                pass  # merged dofs use their x_min representative: fine for torques about x
        else:
            if not self.body_cells.size:
                raise KeyError(f"no boundary or body named {name!r}")
            if not hasattr(self, "_Mb_full"):
                self._Mb_full = asm(mass, self._body_basis)
            r = (self._Mb_full @ (self.u - self._uB).T).T / self.penalty
            x = self._arm(self.ub.doflocs)
        if self.dim == 2:
            return float(np.sum(x[0] * r[1] - x[1] * r[0]))
        return np.cross(x.T, r.T).sum(axis=0)

    def flow_rate(self, name: str) -> float:
        """∫ u·n over a named boundary (n outward), by Gauss quadrature on its facets."""
        from skfem import FacetBasis

        fb = FacetBasis(self.mesh, self.ub.elem, facets=self.mesh.boundaries[name], intorder=INTORDER)
        u = self.u
        un = sum(np.asarray(fb.interpolate(u[i])) * fb.normals[i] for i in range(self.dim))
        return float(np.sum(un * fb.dx))

"""Taylor–Hood (P2/P1) Stokes operator with the rigid-body penalty (DLM) term, 2-D and 3-D.

Weak form (units: length 1/k, time 1/ω, viscosity η_s = 1), for all test pairs (v, q):

    ∫ ∇u : ∇v − ∫ p ∇·v + (1/ε) ∫_B u·v = (1/ε) ∫_B u_B·v + ⟨f, v⟩,
    − ∫ q ∇·u = 0.

The ∇u:∇v form makes the velocity components decouple: the velocity block is
one scalar P2 matrix ``K + M_B/ε`` used for every component (so the Schur-CG
solver of :mod:`fem_flag.fem.solvers` factors one scalar block), and its
natural boundary condition is the paper's "zero-gradient" lateral condition
∂u/∂n − p n = 0.

Grad-div term (``grad_div = g > 0``, the scene's ``flow.grad_div``): g ∫ (∇·u)(∇·v) is added to
the momentum equation.  It is consistent (the exact solution has ∇·u = 0; the natural condition
gains g (∇·u) n, zero for it) and couples the components, so only the solvers that factor or
iterate on the whole saddle matrix take it (direct, MINRES).  Taylor–Hood velocities are only
weakly divergence-free (orthogonal to P1 pressures): inside an element ∇·u_h is of the size of
the velocity's variation over the element, and a flow forced by point loads (the dumbbells'
spread spring forces) has an O(1)-relative divergence at the element scale that carries
particles out of the elements next to a rotating body (README, Results).  The term penalises
‖∇·u_h‖² directly; large g over-constrains P2 on a general tetrahedral mesh (the discrete
divergence-free subspace is poor: the Newtonian torque rises, "locking"), so g is a measured
trade (README, *The near-surface loss*; ``studies/grad_div.py``).

Velocity unknowns are stored component-blocked, ``[u_x, u_y(, u_z)]``, each a scalar P2 vector in
scikit-fem's numbering.

Periodicity in x merges face dofs (``fem.periodic``); no-slip boundaries are
removed from the unknowns; when no boundary is natural the pressure is fixed
by pinning one pressure unknown to zero (``fem.bcs``).

Body as a boundary (``body_facets``, the scene's ``flow.body = "surface"``, on a fluid-only mesh
from :mod:`fem_flag.mesh.surface`): the body-surface velocity dofs are removed from the unknowns
like a wall's and carry the rigid velocity u_B, lifted into the right-hand side; there is no
penalty term.  The force and torque are then the consistent reactions at those dofs
(:mod:`fem_flag.fem.observables`).  On a curved (``MeshTet2``) mesh the bases are isoparametric.

Layers: :func:`assemble_blocks` builds the bases, the full-mesh blocks
(stiffness, body mass, divergence) and the periodic merges for triangles and
tetrahedra; :func:`saddle_matrix` puts reduced blocks into the saddle matrix
``[[A, −Bᵀ], [−B, 0]]`` and :func:`eliminate` removes fixed unknowns from it.
The Newtonian core (:func:`assemble_stokes`, :class:`StokesProblem`) and the
Oldroyd-B solver (:mod:`fem_flag.polymer.oldroyd`) are both built on them.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from skfem import Basis, ElementTetP1, ElementTetP2, ElementTriP1, ElementTriP2, MeshTet, MeshTri, asm

from .bcs import boundary_dofs, evaluate, natural_facets, representative_dofs
from .forms import divergence, grad_div, laplace, mass
from .periodic import periodic_projection

logger = logging.getLogger(__name__)

__all__ = [
    "PENALTY_INTORDER",
    "StokesProblem",
    "TaylorHoodBlocks",
    "assemble_blocks",
    "assemble_stokes",
    "eliminate",
    "laplace",
    "mass",
    "saddle_matrix",
    "taylor_hood_elements",
]

#: Quadrature order of the penalty mass on the body: a P2×P2 product is order 4
#: (order 2 leaves a visible slip on the body).
PENALTY_INTORDER = 4


def _divergence_form(i: int):
    """∫ ∂_i u q (kept for callers of the former name; :func:`fem_flag.fem.forms.divergence`)."""
    return divergence(i)


def taylor_hood_elements(mesh, stress_degree: int | None = None) -> tuple:
    """Elements (P2 velocity, P1 pressure[, P``stress_degree`` stress]) of a linear simplex mesh.

    Raises
    ------
    TypeError
        When the mesh is neither a ``MeshTri`` nor a ``MeshTet`` (linear, or quadratic ``MeshTet2``
        with isoparametric cells).
    """
    if isinstance(mesh, MeshTri):
        P1, P2 = ElementTriP1, ElementTriP2
    elif isinstance(mesh, MeshTet):
        P1, P2 = ElementTetP1, ElementTetP2
    else:
        raise TypeError(f"mesh must be a linear MeshTri or MeshTet, got {type(mesh).__name__}")
    if stress_degree is None:
        return P2(), P1()
    return P2(), P1(), (P1() if stress_degree == 1 else P2())


@dataclass
class TaylorHoodBlocks:
    """Bases, full-mesh blocks and periodic merges of a Taylor–Hood problem.

    Attributes
    ----------
    ubasis, pbasis : skfem.Basis
        Scalar P2 (velocity component) and P1 (pressure) bases, quadrature
        order :data:`PENALTY_INTORDER`.
    K : sparse (n_u, n_u)
        ∫ ∇φ·∇ψ (full mesh, no viscosity factor).
    M_body : sparse (n_u, n_u)
        ∫_B φ ψ on the body cells (zero without a body).
    body_basis : skfem.Basis or None
        P2 basis restricted to the body cells.
    D : list of sparse (n_p, n_u)
        ∫ q ∂_i φ, i < dim (full mesh).
    Pu, Pp : sparse
        Periodic merge matrices (full -> reduced) of the P2 and P1 dofs.
    body_cells : int array
        Elements of the rigid body.
    """

    mesh: object
    ubasis: Basis
    pbasis: Basis
    K: sp.csr_matrix
    M_body: sp.csr_matrix
    body_basis: Basis | None
    D: list
    Pu: sp.csr_matrix
    Pp: sp.csr_matrix
    body_cells: np.ndarray


def assemble_blocks(
    mesh,
    body_cells: np.ndarray | None = None,
    period: float | None = None,
    intorder: int = PENALTY_INTORDER,
) -> TaylorHoodBlocks:
    """Assemble the Taylor–Hood blocks of a triangle or tetrahedron mesh.

    Parameters
    ----------
    mesh : skfem.MeshTri or skfem.MeshTet
        Linear simplex mesh (lengths 1/k); with ``period`` its x faces must match.
    body_cells : int array, optional
        Elements of the rigid body subdomain (none: ``M_body`` is zero).
    period : float, optional
        x period (1/k) or ``None`` for open x ends.
    intorder : int
        Quadrature order of every block.
    """
    eu, ep = taylor_hood_elements(mesh)
    ubasis = Basis(mesh, eu, intorder=intorder)
    pbasis = ubasis.with_element(ep)
    K = asm(laplace, ubasis).tocsr()
    body_cells = np.zeros(0, np.int64) if body_cells is None else np.asarray(body_cells, dtype=np.int64)
    body_basis = None
    if body_cells.size:
        body_basis = Basis(mesh, eu, elements=body_cells, intorder=intorder)
        M_body = asm(mass, body_basis).tocsr()
    else:  # no body: a plain Stokes problem (used by the manufactured-solution tests)
        M_body = sp.csr_matrix(K.shape)
    D = [asm(divergence(i), ubasis, pbasis).tocsr() for i in range(mesh.dim())]
    Pu = periodic_projection(ubasis.doflocs, period)
    Pp = periodic_projection(pbasis.doflocs, period)
    return TaylorHoodBlocks(mesh=mesh, ubasis=ubasis, pbasis=pbasis, K=K, M_body=M_body, body_basis=body_basis,
                            D=D, Pu=Pu, Pp=Pp, body_cells=body_cells)


def saddle_matrix(A: sp.spmatrix, B: list, coupling: list | None = None) -> sp.csr_matrix:
    """Saddle matrix ``[[A, 0, −B_0ᵀ], [0, A, −B_1ᵀ], [−B_0, −B_1, 0]]`` (one A per component).

    Parameters
    ----------
    A : sparse (n, n)
        Scalar velocity block, the same for every component.
    B : list of sparse (m, n)
        Divergence blocks ∫ q ∂_i φ, one per velocity component.
    coupling : list of lists of sparse (n, n), optional
        ``coupling[i][j]`` added to the velocity block (i, j) (the grad-div term).
    """
    dim = len(B)
    blocks = [[A if i == j else None for j in range(dim)] + [-B[i].T] for i in range(dim)]
    if coupling is not None:
        for i in range(dim):
            for j in range(dim):
                blocks[i][j] = coupling[i][j] if blocks[i][j] is None else blocks[i][j] + coupling[i][j]
    blocks.append([-B[i] for i in range(dim)] + [None])
    return sp.bmat(blocks, format="csr")


def eliminate(S: sp.csr_matrix, fixed_mask: np.ndarray) -> tuple:
    """Remove fixed unknowns from a system matrix.

    Returns
    -------
    free, fixed : int arrays
        Indices of the free and fixed unknowns.
    S_ff, S_fc : sparse csr
        Free-free block (the operator to factor) and free-fixed block (the
        lifting of prescribed values: rhs = b[free] − S_fc x[fixed]).
    """
    fixed = np.flatnonzero(fixed_mask)
    free = np.flatnonzero(~fixed_mask)
    return free, fixed, S[free][:, free].tocsr(), S[free][:, fixed].tocsr()


@dataclass
class StokesProblem:
    """Assembled, reduced Taylor–Hood operator on one mesh.

    Attributes
    ----------
    ubasis, pbasis : skfem.Basis
        Scalar P2 (velocity component) and P1 (pressure) bases.
    K, M_body : sparse (n_u, n_u)
        Full scalar P2 stiffness and body mass matrices (before reduction).
    D : list of sparse (n_p, n_u)
        ∫ q ∂_i φ, i = x, y, z.
    Pu, Pp : sparse
        Periodic merge matrices (full -> reduced) for P2 and P1.
    free : int array
        Reduced velocity dofs that are unknowns (not no-slip).
    pfree : int array
        Reduced pressure dofs that are unknowns.
    penalty : float
        ε of the body term (dimensionless, time 1/ω).
    dim : int
        Space dimension (number of velocity components).
    grad_div : float
        g of the grad-div term g ∫ (∇·u)(∇·v) (module doc; 0: none).
    body_dofs : int array
        Reduced velocity dofs on the body surface when the body is a boundary (module doc);
        empty for the penalty body.  They are among the fixed dofs and carry u_B.
    """

    mesh: object
    ubasis: Basis
    pbasis: Basis
    K: sp.csr_matrix
    M_body: sp.csr_matrix
    D: list
    Pu: sp.csr_matrix
    Pp: sp.csr_matrix
    free: np.ndarray
    pfree: np.ndarray
    penalty: float
    body_cells: np.ndarray
    timings: dict = field(default_factory=dict)
    dim: int = 3
    grad_div: float = 0.0
    body_dofs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def fixed(self) -> np.ndarray:
        """Reduced velocity dofs with prescribed values: no-slip walls and a body surface."""
        return np.setdiff1d(np.arange(self.Pu.shape[1]), self.free)

    @property
    def surface_body(self) -> bool:
        """True when the body is a boundary carrying u_B (module doc), False for the penalty body."""
        return self.body_dofs.size > 0

    # --- sizes -----------------------------------------------------------
    @property
    def n_u(self) -> int:
        """Scalar P2 dofs of the full (unmerged) mesh."""
        return self.ubasis.N

    @property
    def n_free(self) -> int:
        """Unknowns per velocity component."""
        return self.free.size

    @property
    def n_pressure(self) -> int:
        return self.pfree.size

    @property
    def n_unknowns(self) -> int:
        return self.dim * self.n_free + self.n_pressure

    # --- reduced blocks ----------------------------------------------------
    def velocity_block(self) -> sp.csr_matrix:
        """Scalar SPD block ``(K + M_B/ε)`` on the free reduced dofs."""
        A = self.Pu.T @ (self.K + self.M_body / self.penalty) @ self.Pu
        return A.tocsr()[self.free][:, self.free].tocsr()

    def divergence_blocks(self) -> list[sp.csr_matrix]:
        """``B_i`` (n_pressure × n_free) with the system [[A, −Bᵀ], [−B, 0]]."""
        out = []
        for Di in self.D:
            B = (self.Pp.T @ Di @ self.Pu).tocsr()
            out.append(B[self.pfree][:, self.free].tocsr())
        return out

    def _grad_div_reduced(self) -> list | None:
        """g Pᵀ G_ij P (reduced, all dofs; G_ij = ∫ ∂_j φ ∂_i ψ), cached; None without the term."""
        if self.grad_div <= 0:
            return None
        if "grad_div" not in self._cache:
            d = self.dim
            self._cache["grad_div"] = [[(self.grad_div * (self.Pu.T @ asm(grad_div(i, j), self.ubasis) @ self.Pu)).tocsr()
                                        for j in range(d)] for i in range(d)]
        return self._cache["grad_div"]

    def coupling_blocks(self) -> list | None:
        """The grad-div blocks (i, j) on the free dofs, or None (``grad_div = 0``)."""
        G = self._grad_div_reduced()
        if G is None:
            return None
        return [[Gij[self.free][:, self.free].tocsr() for Gij in row] for row in G]

    def saddle_matrix(self) -> sp.csr_matrix:
        """Full symmetric saddle-point matrix in the order [u_x, u_y, u_z, p] (:func:`saddle_matrix`),
        with the grad-div blocks if ``grad_div > 0``."""
        return saddle_matrix(self.velocity_block(), self.divergence_blocks(), self.coupling_blocks())

    def pressure_mass_diagonal(self) -> np.ndarray:
        """Diagonal of the P1 pressure mass matrix on the pressure unknowns."""
        Mp = asm(mass, self.pbasis)
        d = (self.Pp.T @ Mp @ self.Pp).diagonal()
        return d[self.pfree]

    # --- right-hand sides and fields ----------------------------------------
    def rhs(
        self,
        body_velocity: np.ndarray | None = None,
        load: np.ndarray | None = None,
        wall_velocity: np.ndarray | None = None,
    ) -> np.ndarray:
        """Right-hand side of the reduced system.

        Parameters
        ----------
        body_velocity : (3, n_u) array, optional
            Rigid-body velocity u_B at the P2 dof locations (ω/k): the penalty term's data, or the
            values of the body-surface dofs (:attr:`surface_body`; :meth:`expand` needs the same).
        load : (3, n_u) array, optional
            Assembled load vector ⟨f, φ⟩ of an external body force (e.g. the
            polymer spring forces spread onto the mesh).
        wall_velocity : (3,) array or callable, optional
            Velocity of the no-slip walls (default at rest): one vector for all
            walls, or a function of the (3, n) dof coordinates returning (3, n)
            values.  It is lifted into the right-hand side; :meth:`expand`
            needs the same value.
        """
        f = np.zeros((self.dim, self.n_u))
        if body_velocity is not None and not self.surface_body:
            f += (self.M_body @ body_velocity.T).T / self.penalty
        if load is not None:
            f += load
        fr = (self.Pu.T @ f.T).T[:, self.free]
        g = np.zeros(self.n_pressure)
        w = self.fixed_values(wall_velocity, body_velocity)
        if w is not None:
            A, B, C = self._lifting_blocks()
            for i in range(self.dim):
                fr[i] -= A @ w[i]
                g += B[i] @ w[i]
                if C is not None:
                    for j in range(self.dim):
                        fr[i] -= C[i][j] @ w[j]
        return np.concatenate([fr.ravel(), g])

    def fixed_values(self, wall_velocity=None, body_velocity: np.ndarray | None = None) -> np.ndarray | None:
        """(dim, n_fixed) values of the fixed dofs: walls from ``wall_velocity`` (default at rest),
        body-surface dofs from ``body_velocity`` (default at rest); None when all are zero."""
        body = body_velocity is not None and self.surface_body
        if not self.fixed.size or (wall_velocity is None and not body):
            return None
        w = np.zeros((self.dim, self.fixed.size)) if wall_velocity is None else self.wall_values(wall_velocity)
        if body:
            at = np.searchsorted(self.fixed, self.body_dofs)
            w[:, at] = np.asarray(body_velocity)[:, representative_dofs(self.Pu)[self.body_dofs]]
        return w

    def wall_values(self, wall_velocity) -> np.ndarray:
        """(dim, n_fixed) wall velocities at the reduced wall dofs (ω/k)."""
        rep = representative_dofs(self.Pu)[self.fixed]  # one full dof per reduced wall dof
        return evaluate(wall_velocity, self.ubasis.doflocs[:, rep], self.dim)

    def _lifting_blocks(self):
        """Velocity-block, divergence and grad-div (or None) columns of the wall dofs (cached)."""
        if "lifting" not in self._cache:
            fixed = self.fixed
            A = (self.Pu.T @ (self.K + self.M_body / self.penalty) @ self.Pu).tocsr()
            B = [(self.Pp.T @ Di @ self.Pu).tocsr()[self.pfree][:, fixed] for Di in self.D]
            G = self._grad_div_reduced()
            C = None if G is None else [[Gij[self.free][:, fixed].tocsr() for Gij in row] for row in G]
            self._cache["lifting"] = (A[self.free][:, fixed].tocsr(), B, C)
        return self._cache["lifting"]

    def expand(self, x: np.ndarray, wall_velocity: np.ndarray | None = None,
               body_velocity: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Map a reduced solution to full fields ``u`` (3, n_u) and ``p`` (n_p,), with the fixed dofs'
        values of :meth:`fixed_values` (the same wall and body velocities :meth:`rhs` had)."""
        nf = self.n_free
        ured = np.zeros((self.dim, self.Pu.shape[1]))
        w = self.fixed_values(wall_velocity, body_velocity)
        if w is not None:
            ured[:, self.fixed] = w
        ured[:, self.free] = x[: self.dim * nf].reshape(self.dim, nf)
        pred = np.zeros(self.Pp.shape[1])
        pred[self.pfree] = x[self.dim * nf :]
        return (self.Pu @ ured.T).T, self.Pp @ pred

    def rigid_velocity(self, U: float = 0.0, omega: float = 0.0) -> np.ndarray:
        """u_B = U x̂ + ω x̂ × x at the P2 dof locations, shape (3, n_u)."""
        x = self.ubasis.doflocs
        return np.vstack([np.full(x.shape[1], U), -omega * x[2], omega * x[1]])


def assemble_stokes(
    mesh,
    body_cells: np.ndarray,
    penalty: float,
    period: float | None = None,
    no_slip_facets: np.ndarray | None = None,
    grad_div: float = 0.0,
    body_facets: np.ndarray | None = None,
) -> StokesProblem:
    """Assemble the Taylor–Hood operator of a body-in-box mesh.

    Parameters
    ----------
    mesh : skfem.MeshTet (or MeshTri)
        Simplex mesh (lengths 1/k); if ``period`` is given its x faces must match.
    body_cells : int array
        Elements of the rigid body subdomain.
    penalty : float
        ε > 0 of the penalty term (1/ω in flow units; smaller is stiffer).
    period : float, optional
        x period (1/k) or ``None`` for open x ends.
    no_slip_facets : int array, optional
        Facets where u = 0 (walls at rest).  All other outer boundaries are
        natural (zero-gradient).
    grad_div : float
        g ≥ 0 of the grad-div term (module doc).
    body_facets : int array, optional
        Facets of the body surface when the body is a boundary (module doc; ``body_cells`` then
        empty): their dofs carry u_B.
    """
    if penalty <= 0:
        raise ValueError(f"penalty must be > 0, got {penalty}")
    if not grad_div >= 0:
        raise ValueError(f"grad_div must be ≥ 0, got {grad_div}")
    t0 = time.perf_counter()
    th = assemble_blocks(mesh, body_cells=body_cells, period=period)
    t1 = time.perf_counter()

    # no-slip dofs, in the reduced numbering
    walls = np.zeros(0, np.int64) if no_slip_facets is None else np.asarray(no_slip_facets)
    fixed = np.zeros(th.Pu.shape[1], dtype=bool)
    if walls.size:
        fixed[boundary_dofs(th.ubasis, th.Pu, walls)] = True
    surface = np.zeros(0, np.int64) if body_facets is None else np.asarray(body_facets, dtype=np.int64)
    if surface.size and th.body_cells.size:
        raise ValueError("assemble_stokes: a body is either cells (penalty) or a surface, not both")
    body_dofs = boundary_dofs(th.ubasis, th.Pu, surface) if surface.size else np.zeros(0, np.int64)
    fixed[body_dofs] = True
    free = np.flatnonzero(~fixed)
    pfree = np.arange(th.Pp.shape[1])
    if natural_facets(mesh, np.concatenate([walls, surface]).astype(np.int64), period).size == 0:
        pfree = pfree[1:]  # pressure defined up to a constant: pin one unknown
        logger.info("no natural boundary: pressure pinned at one node")
    t2 = time.perf_counter()
    prob = StokesProblem(
        mesh=mesh,
        ubasis=th.ubasis,
        pbasis=th.pbasis,
        K=th.K,
        M_body=th.M_body,
        D=th.D,
        Pu=th.Pu,
        Pp=th.Pp,
        free=free,
        pfree=pfree,
        penalty=float(penalty),
        body_cells=th.body_cells,
        timings={"assemble": t1 - t0, "reduce": t2 - t1},
        dim=mesh.dim(),
        grad_div=float(grad_div),
        body_dofs=body_dofs,
    )
    logger.info(
        "Taylor–Hood: %d cells, %d velocity unknowns, %d pressure unknowns (assembly %.2f s)",
        mesh.t.shape[1],
        prob.dim * prob.n_free,
        prob.n_pressure,
        t1 - t0,
    )
    return prob

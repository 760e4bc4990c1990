"""The Oldroyd-B solver class: set-up, time stepping, fields and observables.

The formulation, the time schemes and the breakdown rules are described in the
package docstring of :mod:`fem_flag.polymer.oldroyd`; the stress assembly is in
:mod:`.stress_form`, the log-conformation step in :mod:`.log_form`, the
momentum system in :mod:`.momentum` and the time-scheme coefficients in
:mod:`.schemes`.  Units: length 1/k, time 1/ω, viscosity η_s = 1 (so stresses
in η_s ω and velocities in ω/k).
"""

from __future__ import annotations

import logging
import time

import numpy as np
from skfem import asm

from fem_flag.fem.bcs import evaluate, reduced_index, velocity_conditions
from fem_flag.fem.forms import facet_normal, grad_test, grad_trial, mass
from fem_flag.fem.observables import penalty_force_and_torque
from fem_flag.fem.periodic import periodic_projection
from fem_flag.fem.solvers import _Factor
from fem_flag.fem.stokes import assemble_blocks, taylor_hood_elements

from .log_form import SPLITTINGS, LogStep
from .momentum import MomentumSystem, load_vector, momentum_load
from .monitor import Monitor, ViscoelasticBreakdown
from .schemes import combine, compute_coefficients
from .state import restore_solver, solver_state
from .stress_form import StressLinearSolver, StressSpace
from .tensors import component_index, nodal_tensor, stress_components

logger = logging.getLogger(__name__)

__all__ = ["INTORDER", "OldroydBSolver"]

#: Quadrature order: P2×P2 penalty mass needs 4 (:data:`fem_flag.fem.stokes.PENALTY_INTORDER`);
#: SUPG terms with a P2 velocity times P1 gradients are order ≤ 4 for P1 stress as well.
INTORDER = 4


def _check_parameters(eta_s: float, eta_p: float, lam: float, log_conformation: bool, order: int,
                      stress_degree: int, natural_bc: str, stress_solver: str, log_splitting: str = "lie") -> None:
    """Reject inconsistent constructor arguments of :class:`OldroydBSolver` (ValueError)."""
    if log_conformation and (lam <= 0 or eta_p <= 0):
        raise ValueError("log_conformation needs lam > 0 and eta_p > 0 (the conformation is I otherwise)")
    if log_conformation and order != 1:
        raise ValueError("log_conformation: the time order is set by log_splitting ('lie' or 'strang'); use order=1")
    if log_splitting not in SPLITTINGS:
        raise ValueError(f"log_splitting must be one of {', '.join(map(repr, SPLITTINGS))}, got {log_splitting!r}")
    if log_splitting != "lie" and not log_conformation:
        raise ValueError(f"log_splitting={log_splitting!r} needs log_conformation=True")
    if eta_s < 0 or eta_p < 0 or lam < 0:
        raise ValueError(f"eta_s, eta_p, lam must be >= 0, got {eta_s}, {eta_p}, {lam}")
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order}")
    if stress_degree not in (1, 2):
        raise ValueError(f"stress_degree must be 1 or 2, got {stress_degree}")
    if natural_bc not in ("solvent", "total"):
        raise ValueError(f"natural_bc must be 'solvent' or 'total', got {natural_bc!r}")
    if stress_solver not in ("auto", "direct", "gmres"):
        raise ValueError(f"stress_solver must be 'auto', 'direct' or 'gmres', got {stress_solver!r}")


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
        Needs lam > 0, eta_p > 0 and order = 1 (the log form's order is ``log_splitting``'s).
    log_splitting : 'strang', 'lie' or None
        Log form only: 'strang' (the log form's default, None) is the second-order Strang step
        (half local, Crank–Nicolson advection, half local, velocity and G extrapolated; module
        docstring); 'lie' the first-order Lie step.  None is 'lie' for the stress form.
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
        in which the rotating helix's shape is steady).  ∇u, and so the upper-convected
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
        log_splitting: str | None = None,
    ):
        if log_splitting is None:
            log_splitting = "strang" if log_conformation else "lie"
        _check_parameters(eta_s, eta_p, lam, log_conformation, order, stress_degree, natural_bc, stress_solver,
                          log_splitting)
        t0 = time.perf_counter()
        self.mesh = mesh
        self.dim = dim = mesh.dim()
        self.eta_s, self.eta_p, self.lam = float(eta_s), float(eta_p), float(lam)
        self.advection_drift = np.zeros(dim) if advection_drift is None else np.asarray(advection_drift, float)
        if self.advection_drift.shape != (dim,):
            raise ValueError(f"advection_drift must have length {dim}, got {self.advection_drift.shape}")
        self.alpha = float(eta_p if alpha is None else alpha)
        if self.eta_s + self.alpha <= 0:
            raise ValueError("eta_s + alpha must be > 0")
        self.order, self.supg, self.period = order, bool(supg), period
        self.log_conformation = bool(log_conformation)
        self.log_splitting = log_splitting
        self.breakdown_eigenvalue = float(breakdown_eigenvalue)
        self.comps = stress_components(dim)
        self.ncomp = len(self.comps)
        self._comp_index = component_index(dim)
        self.torque_origin = np.zeros(dim) if torque_origin is None else np.asarray(torque_origin, float)
        self.timings = {"setup": 0.0, "assemble_stress": 0.0, "factor_stress": 0.0, "solve_stress": 0.0,
                        "stokes_solve": 0.0, "projection": 0.0, "monitor": 0.0}
        self.steps = 0
        self.stress_solver = "gmres" if stress_solver == "auto" else stress_solver
        self.stress_rtol, self.stress_maxiter = stress_rtol, stress_maxiter
        self._linear = StressLinearSolver(self.stress_solver, stress_rtol, stress_maxiter, self.timings)

        self._assemble_operators(body_cells, penalty, stress_degree)
        self._apply_conditions(dirichlet, natural_bc)
        xq = np.asarray(self.ub.global_coordinates())  # (dim, ne, nq)
        self._build_momentum(body_velocity, body_force, xq)
        self._build_force_free(force_free_boundaries, force_free_axis)
        self._space = StressSpace(mesh, self.ub, self.sb, self._su, self._ss, lam=self.lam, eta_p=self.eta_p,
                                  supg=self.supg, advection_drift=self.advection_drift,
                                  stress_source=stress_source, xq=xq)
        self._log_step = LogStep(self._space, self._linear, self.lam, self.eta_p, self.timings)
        self._initial_state()
        if self.log_splitting == "strang":
            self._consistent_start()
        self.timings["setup"] = time.perf_counter() - t0
        logger.info(
            "Oldroyd-B (%d-D): %d cells, %d velocity, %d pressure, %d×%d stress unknowns; setup %.2f s",
            dim, mesh.t.shape[1], dim * self.nu, self.np_, self.ncomp, self.ns, self.timings["setup"],
        )

    # ------------------------------------------------------------------ set-up
    def _assemble_operators(self, body_cells, penalty, stress_degree: int) -> None:
        """Bases, periodic merges and the reduced blocks K, M_B, D_i, E_j, C_j, M_s (stress mass factored)."""
        mesh = self.mesh
        if isinstance(body_cells, str):
            body_cells = mesh.subdomains[body_cells]
        self.body_cells = np.zeros(0, np.int64) if body_cells is None else np.asarray(body_cells, np.int64)
        if self.body_cells.size and (penalty is None or penalty <= 0):
            raise ValueError("a body needs penalty > 0")
        self.penalty = penalty
        es = taylor_hood_elements(mesh, stress_degree)[2]
        th = assemble_blocks(mesh, body_cells=self.body_cells, period=self.period, intorder=INTORDER)
        self._blocks = th
        self.ub, self.pb = th.ubasis, th.pbasis
        ub = self.ub
        self.sb = sb = ub.with_element(es)
        self.Pu, self.Pp = th.Pu, th.Pp
        self.Ps = periodic_projection(sb.doflocs, self.period)
        self.nu, self.np_, self.ns = self.Pu.shape[1], self.Pp.shape[1], self.Ps.shape[1]
        self._su = reduced_index(self.Pu)
        self._ss = reduced_index(self.Ps)
        if self.body_cells.size:
            self._body_basis = th.body_basis
        PuT = self._PuT = self.Pu.T.tocsr()
        self.Kr = (PuT @ th.K @ self.Pu).tocsr()
        self.Mbr = (PuT @ th.M_body @ self.Pu).tocsr()
        self.Dr = [(self.Pp.T @ Di @ self.Pu).tocsr() for Di in th.D]
        # ∫ s ∂_j v: velocity rows, stress columns (reduced)
        self.Er = [(PuT @ asm(grad_test(j), sb, ub) @ self.Ps).tocsr() for j in range(self.dim)]
        # ∫ ∂_j u s: stress rows, velocity columns (reduced) and the stress mass
        self.Cr = [(self.Ps.T @ asm(grad_trial(j), ub, sb) @ self.Pu).tocsr() for j in range(self.dim)]
        self.Msr = (self.Ps.T @ asm(mass, sb) @ self.Ps).tocsr()
        self._Ms_factor = _Factor(self.Msr, kind="spd")

    def _apply_conditions(self, dirichlet, natural_bc: str) -> None:
        """Dirichlet data, natural facets, pressure pin and the natural-boundary traction blocks F_j."""
        self.dirichlet = dict(dirichlet or {})
        bc = velocity_conditions(self.mesh, self.ub, self.Pu, self.dirichlet, self.period)
        self._bc = bc
        self._bdofs = bc.dofs  # boundary name -> reduced velocity dofs
        self._ufixed_mask, self._ufixed_val, self._rep_u = bc.fixed_mask, bc.fixed_values, bc.representatives
        self.pin_pressure = bc.pin_pressure
        self.natural_facets = natural = bc.natural
        # natural boundaries: pass the polymer traction through, so that the
        # natural condition is the solvent "do-nothing" (η_s+α)∂u/∂n − p n = 0,
        # which fully developed channel flow satisfies (the bare weak form
        # would impose (τ − αG)·n + … = 0 there and distort an outflow)
        self.Fr = None
        if natural_bc == "solvent" and natural.size and (self.eta_p > 0 or self.alpha > 0):
            from skfem import FacetBasis

            fbu = FacetBasis(self.mesh, self.ub.elem, facets=natural, intorder=INTORDER)
            fbs = FacetBasis(self.mesh, self.sb.elem, facets=natural, intorder=INTORDER)
            self.Fr = [(self._PuT @ asm(facet_normal(j), fbs, fbu) @ self.Ps).tocsr() for j in range(self.dim)]

    def _build_momentum(self, body_velocity, body_force, xq: np.ndarray) -> None:
        """Factor the saddle system; the constant load (body penalty and body force)."""
        dim = self.dim
        A = (self.eta_s + self.alpha) * self.Kr
        if self.body_cells.size:
            A = A + self.Mbr / self.penalty
        self._Au = A.tocsr()
        self._momentum = m = MomentumSystem(self._Au, self.Dr, self._ufixed_mask, self._ufixed_val,
                                            self.pin_pressure)
        self._S = m.S
        self.timings["factor_stokes"] = m.factor_seconds
        self._fconst = np.zeros((dim, self.nu))
        if self.body_cells.size:
            ubv = np.zeros((dim, self.ub.N)) if body_velocity is None else evaluate(body_velocity, self.ub.doflocs, dim)
            self._uB = ubv
            self._fB = (self._PuT @ (self._blocks.M_body @ ubv.T)).T  # ∫_B u_B φ (reduced), without the 1/ε
            self._fconst += self._fB / self.penalty
        else:
            self._uB = None
        if body_force is not None:
            fq = evaluate(body_force, xq, dim)
            for i in range(dim):
                self._fconst[i] += load_vector(self.ub, fq[i], self._su)

    def _build_force_free(self, boundaries, axis: int) -> None:
        """Unit response to W = 1 on the force-free boundaries (solved once)."""
        self.free_velocity = None
        self._ff = None
        if not boundaries:
            return
        if not self.body_cells.size:
            raise ValueError("force_free_boundaries needs a body (the force that is made to vanish)")
        if not 0 <= axis < self.dim:
            raise ValueError(f"force_free_axis must be in [0, {self.dim}), got {axis}")
        for name in boundaries:
            if name not in self.dirichlet:
                raise KeyError(f"force_free_boundaries: {name!r} has no Dirichlet data")
        x1 = np.zeros(self._S.shape[0])
        for name in boundaries:
            x1[axis * self.nu + self._bdofs[name]] = 1.0
        xs = self._momentum.unit_response(x1)
        u1 = xs[: self.dim * self.nu].reshape(self.dim, self.nu)
        self._ff = {"axis": int(axis), "x1": xs, "F1": float(np.sum(self.Mbr @ u1[axis])) / self.penalty}
        if abs(self._ff["F1"]) < 1e-300:
            raise ValueError("force_free_boundaries: moving them exerts no force on the body")

    def _initial_state(self) -> None:
        """τ = 0 and the Stokes flow it drives (reduced numbering)."""
        self.time = 0.0
        self.tau_r = np.zeros((self.ncomp, self.ns))
        self._tau_prev = None
        self._u_prev = None
        self._G_prev = None
        self._dt_prev = None  # the last step (Strang log form: its extrapolation weights)
        self.psi_r = np.zeros((self.ncomp, self.ns)) if self.log_conformation else None
        self.monitor = Monitor()
        self.G_r = np.zeros((self.dim, self.dim, self.ns))
        self._solve_momentum(self.tau_r, self.G_r)
        self.G_r = self._project_gradient(self.u_r)

    def _consistent_start(self, rtol: float = 1e-13, max_iter: int = 500) -> None:
        """Iterate u⁰ = momentum(τ = 0, G⁰), G⁰ = Π∇u⁰ to its fixed point (the Strang log form).

        :meth:`_initial_state` solves the first momentum problem with G = 0, which is the
        DEVSS-G flow only when the flow does not depend on the viscosity (driven by boundary or
        body velocities alone); a body force then gives a velocity too small by η_s/(η_s + α),
        and the steps that relax it cost a second-order scheme an O(dt) error (measured on a
        body-force-driven cavity: observed order 1.0 instead of 2).  Each iteration contracts
        the error by α/(η_s + α) < 1; a velocity-driven flow is at the fixed point after one.
        """
        for k in range(1, max_iter + 1):
            u0 = self.u_r.copy()
            self._solve_momentum(self.tau_r, self.G_r)
            self.G_r = self._project_gradient(self.u_r)
            change = np.abs(self.u_r - u0).max() / max(np.abs(self.u_r).max(), 1e-300)
            if change < rtol:
                return
        logger.warning("consistent start: velocity change %.2e after %d iterations", change, max_iter)

    # ---------------------------------------------------------------- counters
    @property
    def stress_factorizations(self) -> int:
        """LU factorizations of the stress (or log-advection) operator so far."""
        return self._linear.factorizations

    @property
    def gmres_iterations(self) -> int:
        """GMRES iterations of the stress solves so far."""
        return self._linear.gmres_iterations

    # -------------------------------------------------------------- checkpoint
    def state(self) -> dict:
        """The evolving state as numpy arrays and scalars (:mod:`.state` lists the entries).

        A solver built with the same arguments and given it by :meth:`restore` continues
        exactly like this one.
        """
        return solver_state(self)

    def restore(self, state: dict) -> None:
        """Continue from ``state`` (:meth:`state` of a solver built with the same arguments);
        the stress form's lagged LU is re-factored from the stored operator.  ValueError when
        the state belongs to another discretisation or form."""
        restore_solver(self, state)

    # ---------------------------------------------------------------- momentum
    def _solve_momentum(self, tau_r: np.ndarray, G_r: np.ndarray) -> None:
        """Momentum solve at given τ and G; sets u_r, p_r (and the force-free W)."""
        t0 = time.perf_counter()
        dim, nu = self.dim, self.nu
        f = momentum_load(self._fconst, self.Er, self.Fr, tau_r, G_r, self.alpha, self._comp_index)
        b = np.concatenate([f[i] for i in range(dim)] + [np.zeros(self.np_)])
        self._b_full = b
        x = self._momentum.solve(b)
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

    def load_responses(self, loads: list) -> list[tuple[np.ndarray, float | None]]:
        """The flow driven by each extra momentum load alone, from one multi-right-hand-side back-solve.

        Linear responses: zero body and wall velocity, zero polymer stress, and (with
        ``force_free_boundaries``) the walls' W that makes the body's force vanish again; the flow
        of the current state plus a load is ``u + response`` (the equations are linear in the
        load at given τ).  Used by two-way coupled particles (:mod:`fem_flag.polymer.sheet_coupled`).

        Parameters
        ----------
        loads : list of ndarray (dim, n_P2dofs)
            Loads ∫ f·φ on the full (unmerged) P2 DOFs, force on the fluid (η_s ω/k in 2-D per
            unit depth); merged onto the periodic DOFs here (the transpose of :attr:`u`'s map).

        Returns
        -------
        list of (ndarray (dim, n_P2dofs), float or None)
            Velocity on the full P2 DOFs and the force-free wall velocity W (None without
            ``force_free_boundaries``).
        """
        dim, nu, m = self.dim, self.nu, self._momentum
        if not loads:
            return []
        rhs = np.zeros((m.free.size, len(loads)), order="F")
        for j, L in enumerate(loads):
            L = np.asarray(L, dtype=float)
            if L.shape != (dim, self.Pu.shape[0]):
                raise ValueError(f"load {j} has shape {L.shape}, expected ({dim}, {self.Pu.shape[0]})")
            red = (self._PuT @ L.T).T
            b = np.concatenate([red[i] for i in range(dim)] + [np.zeros(self.np_)])
            rhs[:, j] = b[m.free]
        xf = m.factor.solve(rhs).reshape(m.free.size, len(loads))
        out = []
        for j in range(len(loads)):
            x = np.zeros(self._S.shape[0])
            x[m.free] = xf[:, j]
            W = None
            if self._ff is not None:
                a = self._ff["axis"]
                W = -(float(np.sum(self.Mbr @ x[a * nu:(a + 1) * nu])) / self.penalty) / self._ff["F1"]
                x = x + W * self._ff["x1"]
            out.append(((self.Pu @ x[: dim * nu].reshape(dim, nu).T).T, W))
        return out

    def _project_gradient(self, u_r: np.ndarray) -> np.ndarray:
        """G = L2 projection of ∇u onto the stress space, (dim, dim, ns)."""
        t0 = time.perf_counter()
        dim = self.dim
        rhs = np.stack([self.Cr[j] @ u_r[i] for i in range(dim) for j in range(dim)], axis=1)
        G = self._Ms_factor.solve(rhs).T.reshape(dim, dim, self.ns)
        self.timings["projection"] += time.perf_counter() - t0
        return G

    def _advance_momentum(self, tau_new: np.ndarray, G_s: np.ndarray, dt: float) -> tuple:
        """Momentum solve with the new stress; restores the state on a non-finite velocity.

        Returns the state before the solve (τ, u, p, G, x).
        """
        state = (self.tau_r, self.u_r, self.p_r, self.G_r, self._x)
        self._solve_momentum(tau_new, G_s)
        if not np.all(np.isfinite(self.u_r)):
            self.tau_r, self.u_r, self.p_r, self.G_r, self._x = state
            raise ViscoelasticBreakdown("non-finite", self.time + dt, detail="momentum solve")
        return state

    # -------------------------------------------------------------- stepping
    def step(self, dt: float) -> None:
        """Advance one step of size dt (order of operations in the package docstring).

        Raises :class:`ViscoelasticBreakdown` on non-finite fields (the state
        is left at the last good step).
        """
        if dt <= 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if self.log_conformation:
            return self._step_log(dt)
        k = compute_coefficients(self.order, 0 if self._tau_prev is None else self.steps)
        levels = (self.tau_r, self._tau_prev)[: k.levels]
        hist = combine(k.history, levels)
        u_s = combine(k.extrapolation, (self.u_r, self._u_prev)[: k.levels])
        G_s = combine(k.extrapolation, (self.G_r, self._G_prev)[: k.levels])
        t0 = time.perf_counter()
        A, rhs = self._space.assemble(u_s, G_s, k.a0, hist, dt)
        t1 = time.perf_counter()
        self.timings["assemble_stress"] += t1 - t0
        tau_new = self._linear.solve(A, rhs, (k.a0, dt), self.tau_r.ravel(), t1).reshape(self.ncomp, self.ns)
        if not np.all(np.isfinite(tau_new)):
            raise ViscoelasticBreakdown("non-finite", self.time + dt, detail="stress solve")
        state = self._advance_momentum(tau_new, G_s, dt)
        G_new = self._project_gradient(self.u_r)
        self._tau_prev, self._u_prev, self._G_prev = state[0], state[1], state[3]
        self.tau_r, self.G_r = tau_new, G_new
        self.time += dt
        self.steps += 1

    def _step_log(self, dt: float) -> None:
        """One split log-conformation step (:mod:`.log_form`), then momentum and G."""
        if self.log_splitting == "strang":
            return self._step_strang(dt)
        tau_new, psi_new = self._log_step(self.psi_r, self.u_r, dt, self.time + dt)
        self._advance_momentum(tau_new, self.G_r, dt)
        self.G_r = self._project_gradient(self.u_r)  # (no history: the Lie step is first order)
        self.tau_r, self.psi_r = tau_new, psi_new
        self.time += dt
        self.steps += 1

    def _step_strang(self, dt: float) -> None:
        """One Strang log-conformation step with u* = uⁿ + (uⁿ − uⁿ⁻¹)·dt/(2 dt_prev) at t_{n+1/2},
        then momentum with G* = Gⁿ + (Gⁿ − Gⁿ⁻¹)·dt/dt_prev (the linear extrapolation to t_{n+1} of the
        stress form's BDF2, for steps of any size) and the projection G of ∇uⁿ⁺¹.  The first step
        (no uⁿ⁻¹) uses uⁿ and Gⁿ: one O(dt²) local error, which keeps the global error O(dt²)."""
        if self._u_prev is None:
            u_s, G_s = self.u_r, self.G_r
        else:
            r = dt / self._dt_prev
            u_s = self.u_r + (0.5 * r) * (self.u_r - self._u_prev)
            G_s = self.G_r + r * (self.G_r - self._G_prev)
        tau_new, psi_new = self._log_step.strang(self.psi_r, u_s, dt, self.time + dt)
        state = self._advance_momentum(tau_new, G_s, dt)
        self._u_prev, self._G_prev, self._dt_prev = state[1], state[3], dt
        self.G_r = self._project_gradient(self.u_r)
        self.tau_r, self.psi_r = tau_new, psi_new
        self.time += dt
        self.steps += 1

    def next_step(self, t_end: float, dt: float) -> float | None:
        """The next step towards ``t_end``: ``dt``, the shortened last one that lands on it, or
        None when ``t_end`` is reached (within 1e-12 relative, or a remainder below 1e-9 dt)."""
        if self.time >= t_end - 1e-12 * max(1.0, abs(t_end)):
            return None
        h = min(dt, t_end - self.time)
        return None if h < 1e-9 * dt else h

    def run(self, t_end: float, dt: float, monitor_every: int = 10, callback=None) -> Monitor:
        """Step until ``t_end`` (the last step is shortened to land on it).

        Every ``monitor_every`` steps (and at the end) the minimum conformation
        eigenvalue is recorded in ``self.monitor`` and checked against
        ``breakdown_eigenvalue``; then ``callback(self)`` is called.
        Returns ``self.monitor``.
        """
        n = 0
        while (h := self.next_step(t_end, dt)) is not None:
            self.step(h)
            n += 1
            last = self.next_step(t_end, dt) is None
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
            return float(np.exp(np.linalg.eigvalsh(nodal_tensor(self.psi_r, self.dim))[:, 0].min()))
        C = np.eye(self.dim) + (self.lam / self.eta_p) * nodal_tensor(self.tau_r, self.dim)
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

    def _penalty_force_and_torque(self) -> tuple:
        """Penalty force and torque of the body on the fluid (:func:`fem_flag.fem.observables.penalty_force_and_torque`)."""
        return penalty_force_and_torque(self._blocks.M_body, self.penalty, self.u, self._uB, self.ub.doflocs,
                                        origin=self.torque_origin)

    def _penalty_force(self) -> np.ndarray:
        """(1/ε)∫_B (u − u_B) dx: the penalty force of the fluid on the body."""
        return -self._penalty_force_and_torque()[0]

    def torque(self, name: str) -> np.ndarray | float:
        """Torque about ``torque_origin`` of the fluid on a boundary or the body (scalar in 2-D)."""
        if name in self._bdofs and name != "body":
            r = -self._reaction()[:, self._bdofs[name]]
            # merged dofs use their x_min representative: fine for torques about x
            x = self.ub.doflocs[:, self._rep_u[self._bdofs[name]]] - self.torque_origin.reshape(-1, 1)
            if self.dim == 2:
                return float(np.sum(x[0] * r[1] - x[1] * r[0]))
            return np.cross(x.T, r.T).sum(axis=0)
        if not self.body_cells.size:
            raise KeyError(f"no boundary or body named {name!r}")
        N = self._penalty_force_and_torque()[1]
        return -N

    def flow_rate(self, name: str) -> float:
        """∫ u·n over a named boundary (n outward), by Gauss quadrature on its facets."""
        from skfem import FacetBasis

        fb = FacetBasis(self.mesh, self.ub.elem, facets=self.mesh.boundaries[name], intorder=INTORDER)
        u = self.u
        un = sum(np.asarray(fb.interpolate(u[i])) * fb.normals[i] for i in range(self.dim))
        return float(np.sum(un * fb.dx))

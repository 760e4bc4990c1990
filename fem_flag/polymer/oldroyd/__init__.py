"""Oldroyd-B fluid on triangles (2-D) and tetrahedra (3-D): DEVSS-G / SUPG, decoupled time stepping.

Equations (units: length 1/k, time 1/ω, viscosity η_s = 1; ∇u has entries (∇u)_ij = ∂u_i/∂x_j, so for the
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
BDF2 with second-order extrapolation u*, G* = 2(·)ⁿ − (·)ⁿ⁻¹, first step BDF1;
the coefficients a and hist are tabulated in :mod:`.schemes`)::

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
exponential stress layers breaks down at high De.  With ``log_splitting='lie'`` one step is a
Lie splitting of the constitutive equation into its local part and advection (the default,
'strang', arranges the same parts symmetrically: below)::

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
projected gradient (poor at walls).  The Lie splitting is first order in dt and,
unlike the τ scheme, its steady state carries an O(dt) splitting error:
use a dt that has been shown small enough (time-step study) rather than the
large pseudo-time steps :meth:`steady` takes by default.  A ψ eigenvalue
beyond ``LOG_EIG_MAX`` stops the run ('log-conformation diverged').

``log_splitting='strang'``, the log form's default, takes a second-order step instead (Strang;
``'lie'`` keeps the first-order step above)::

    u*  = uⁿ + (uⁿ − uⁿ⁻¹)/2,  G* = 2Gⁿ − Gⁿ⁻¹     (extrapolated to t_{n+1/2} and t_{n+1})
    1. half local step dt/2 with ∇u* (the same kernel), SUPG-weighted projection Π onto P1
    2. Crank–Nicolson advection (ψ** − ψ*)/dt + u*·∇(ψ** + ψ*)/2 = 0, SUPG
    3. half local step dt/2 with ∇u*, projected by Π;  τⁿ⁺¹ from ψⁿ⁺¹
    4. momentum with −∇·τⁿ⁺¹ and αG*, Gⁿ⁺¹ = Π∇uⁿ⁺¹.

Π is the weighting the Lie step's advection solve gives log c*, so both splittings
converge to the same dt → 0 limit.  The first step uses uⁿ, Gⁿ; the initial
velocity is made DEVSS-G-consistent first (G⁰ = Π∇u⁰ iterated, see
``_consistent_start``), otherwise a body-force-driven start costs an O(dt) error.
The steady state then carries an O(dt²) splitting error instead of O(dt).
Crank–Nicolson does not damp the shortest waves as backward Euler does.

Breakdown
---------
At every monitor step the minimum eigenvalue of the conformation
c = I + λ τ/η_p over the stress nodes is recorded; if it drops below
``breakdown_eigenvalue`` (0 by default) or a field is non-finite, the solver
raises :class:`ViscoelasticBreakdown` with the time and the reason, and the
fields keep the last good state.


Modules
-------
``solver``       :class:`OldroydBSolver`: set-up, stepping, fields, observables.
``stress_form``  DEVSS-G/SUPG assembly of the τ equation and its linear solve.
``log_form``     the log-conformation Lie and Strang steps.
``momentum``     the factored Taylor–Hood saddle system (:mod:`fem_flag.fem.stokes`).
``schemes``      BDF1/BDF2 coefficients as data.
``tensors``      symmetric-tensor component storage.
``monitor``      :class:`ViscoelasticBreakdown` and the monitor record.
"""

from __future__ import annotations

import logging

from .log_form import LOG_EIG_MAX
from .monitor import Monitor, ViscoelasticBreakdown
from .solver import INTORDER, OldroydBSolver
from .stress_form import REUSE_RTOL
from .tensors import stress_components

logger = logging.getLogger(__name__)

#: Former name of the monitor record type.
_Monitor = Monitor

__all__ = ["INTORDER", "LOG_EIG_MAX", "REUSE_RTOL", "OldroydBSolver", "ViscoelasticBreakdown", "stress_components"]

r"""Two-way coupling of Brownian-dynamics dumbbells to the finite-element Stokes solver.

(The module is over 600 lines only because of this derivation, about 140 lines, kept next to the
code it justifies.)

Units and parameters
--------------------
Flow units: length 1/k (the scene's length unit; the major semi-axis for a spheroid), time 1/ω,
η_s = 1.  With De = λ_H ω, Gd = sqrt(3 k_BT/H)·k, γ = η_p/η_s and λ_H = ζ/4H:

    λ_H = De,   k_BT/H = Gd²/3 ≡ s²,   H/ζ = 1/(4 λ_H) = 1/(4 De),   k_BT/ζ = (k_BT/H)(H/ζ) = Gd²/(12 De).

Bead equations (paper Eq. 8), Q = r2 − r1 (minimum image in x), f(Q) = Q or Q/(1 − Q²/Q_m²):

    dr1 = [v(r1) + (H/ζ) f(Q)] dt + sqrt(2k_BT/ζ) dW1,   dr2 = [v(r2) − (H/ζ) f(Q)] dt + sqrt(2k_BT/ζ) dW2.

Each bead sees v at its own position (P2 evaluation, never linearised).  Internally the state is
the mid-point rc (flow units) and Q̂ = Q/s (the spring units of :mod:`fem_flag.kernels.dumbbells`,
time τ = t/De).  Subtracting and adding the bead equations:

    dQ̂ = [V̂ − ½F̂(Q̂)] dτ + dŴ,        V̂ = De (v(r2) − v(r1))/s,
    drc = ½(v(r1) + v(r2)) dt + sqrt(k_BT/ζ) dB,

with dŴ = (dW2 − dW1)/√2·(…) and dB = (dW1 + dW2)/√2 independent standard Wiener increments
(variance of Q: 2·(2k_BT/ζ)dt = s² dτ; of rc: ½·(2k_BT/ζ)dt = (k_BT/ζ)dt, i.e. D_tr = k_BT/2ζ).
Per dumbbell and step six standard normals ξ (counter-based, below): 0–2 drive Q̂, 3–5 the mid-point.

Statistical weight (derivation)
-------------------------------
A simulated dumbbell stands for w real ones.  N simulated dumbbells initially uniform in a region of
volume V give the real number density n_p = N w / V, and the polymer viscosity is
η_p = n_p k_BT λ_H.  Demanding η_p/η_s = γ with η_s = 1:

    w = γ V / (N k_BT λ_H)   ⇒   w H = γ V H / (N k_BT De) = 3 γ V / (De Gd² N).

The force on the fluid at bead 1 is +w H f(Q) (the spring force on bead 1: the overdamped bead
drags the fluid with ζ(ṙ − v) whose mean is the spring force), at bead 2 −w H f(Q); so each
dumbbell's loads sum to zero.  For a dumbbell, F[δ(x − r1) − δ(x − r2)] ≈ ∇·(Q F δ(x − rc)), so
the load is the divergence of the Kramers–Kirkwood stress n_p⟨Q H f(Q)⟩ (paper Eq. 11) — the
isotropic −n_p k_BT δ part is a pressure.  In spring units the point force is
w H s F̂(Q̂) =: c F̂.  Tested by :func:`couette_setup`: in homogeneous shear the wall shear force per
area is 1 + γ (tests/test_coupled.py).

Helix frame
-----------
The mesh holds the helix fixed; the solver computes the held rotation u_B = x̂ × x (U = 0, ω = 1)
with the polymer load.  With zero-gradient lateral boundaries the net x-force on the fluid is zero
(polymer loads sum to zero per dumbbell), so the helix is force-free and U = −⟨u_x⟩_lateral.  In
the frame moving with V_f = U − α (α = cos φ) the helix shape is fixed and the fluid velocity is
u_rot + U x̂ − V_f x̂ = u_rot + α x̂: beads are advected with u_rot + α x̂ on the fixed mesh,
independent of U.  The torque N (body on fluid, :mod:`fem_flag.fem.observables`) is that of the
held rotation; U/U0 and N/N0 are against the Newtonian solve (zero load) of the same mesh.

Time step (order of operations in :meth:`CoupledEngine.step`)
--------------------------------------------------------------
1. beads from (rc, Q̂); locate (warm start from the previous step's cells).
2. spring forces F̂(Q̂); weighted point loads ±c F̂ spread onto the P2 load vector (exact transpose
   of evaluation), one load per half of the ensemble, summed block by block (below); all loads of
   the step (both halves, and the twins') solved in ONE multi-right-hand-side back-solve with the
   factored operator, added to the base flow (body velocity, solved once): the whole flow u, and
   the field u_g each half is advected with (self-exclusion, below).
3. observables at t_n from u: U = −⟨u_x⟩_lateral, torque N_x (drag D for a translating body; and
   the control-variate solve, below).
4. u_g evaluated at each bead of half g → V̂0, v̄0 (+ frame drift α x̂ for the helix).
5. ξ_i ~ N(0,1)^6 of dumbbell i at step n: Philox-4x32-10 keyed by the seed, counter (i, n), and
   Box–Muller (:mod:`fem_flag.kernels.philox`), computed inside the kernels that use it; every
   corrector and the twins recompute the same ξ_i from the counter (nothing stored, no draw).
6. predictor (explicit Euler–Maruyama): Q̂* = Q̂ + (V̂0 − ½F̂(Q̂))dτ + √dτ ξ_Q,
   rc* = rc + v̄0 dt + sqrt(k_BT/ζ dt) ξ_c.
7. correctors (``n_corr = iterations`` for FENE, ``iterations − 1`` for Hookean): the j-th pass
   evaluates a field at the latest iterate's beads — u_g^n for the first FENE pass, otherwise a
   re-solve with the loads of the latest iterate (paper Table I fixed-point iteration) — and
   applies the trapezoidal corrector from the start-of-step state with the same noise:
   FENE Q̂' + (dτ/4)F̂(Q̂') = Q̂ + ½(V̂0 + V̂1)dτ − (dτ/4)F̂(Q̂) + √dτ ξ_Q (Öttinger's semi-implicit
   corrector, |Q̂'| < sqrt(b) by construction: ``kernels.dumbbells.fene_corrector``); Hookean the
   same with F̂ = Q̂ (linear, solved in closed form); rc' = rc + ½(v̄0 + v̄1)dt + noise.
   Hookean with iterations = 1 is plain Euler–Maruyama (weak order 1); the FENE scheme has a
   second-order deterministic part (weak order 1 in general here: the noise is additive but the
   velocity field is re-evaluated at the predicted positions, not a strong Taylor scheme).
8. boundaries on the beads: bounce-back from the tube (2 d n, paper IV.3), reflection at the
   lateral faces; mid-point x wrapped into the period.  A FENE connector pushed to |Q̂|² ≥ b by a
   bounce is shortened to (1 − 1e−9)·sqrt(b) (counted in ``diagnostics['fene_clips']``).
9. blow-up checks (NaN, a connector's x-extent beyond the period and :data:`RUNAWAY_Q` equilibrium
   sizes, FENE overflow, bead outside the mesh) raise
   :class:`PolymerBlowUp`; t_{n+1} = (n+1) dt; checkpoint if due.

Items 1–2 and 4–8 run over blocks of :data:`BLOCK` dumbbells (group by group, in dumbbell order),
so the work arrays are those of one block.  With iterations = 1 each block goes through items 4–8
(FENE: its one corrector uses u_g^n) before the next block is read.  With iterations > 1 every
block is predicted first (items 4–6, and the FENE u_g^n corrector); each further corrector is then
a pass over the blocks locating the latest iterate and spreading its loads, the back-solves of the
summed loads, and a pass over the blocks applying the corrector; items 8–9 follow block by block.
The blocks' start-of-step velocities and iterates are kept between the passes.  Items 4–7 are one
fused kernel per block and pass (:func:`fem_flag.kernels.coupled.predict` / ``correct``: P2
evaluation at both beads, the noise, the predictor or corrector), so no per-bead velocity or
noise array is written.  The result does not depend on the number of numba threads; it depends
on :data:`BLOCK` only through the summation order of the loads (round-off).

Self-exclusion (``self_exclusion=True``, the default)
----------------------------------------------------
A simulated dumbbell carries the weight w of many real ones, so its point forces ±w H f(Q) are
w times those of a real dumbbell, and on the mesh they induce a flow of order w H Q/(η_s h) at
its own beads: a spurious extra relaxation of the simulated dumbbell by its own Stokeslet pair
(a real dumbbell's own drag is already its bead friction ζ).  The ensemble is therefore split
into two halves; each half is advected by the base flow (body, walls) plus twice the flow of
the *other* half's loads — an unbiased estimate of the mean-field polymer flow that contains no
dumbbell's own forces.  The observables use the whole flow (base + both halves).  Cost: two
right-hand sides instead of one (in the same back-solve).  With ``self_exclusion=False`` every dumbbell sees the
whole flow, its own forces included (measured on the rotating spheroid, see README).

Control variate (``control_variate=True``)
-----------------------------------------
Equilibrium twins (rc_eq, Q̂_eq), started equal to the main dumbbells, with no flow: V̂ = 0 and
no advection of their mid-points, the same scheme and the same bounce-back/reflection.  Twin i
is driven by the main dumbbell i's increments rotated about the x axis by θ_twin − θ_main (the
azimuths of the two mid-points at the start of the step), so its connector keeps tracking the
main one in the local cylindrical frame while the main dumbbell is carried round the axis.  The
twins' loads are never applied to the flow; they are spread and solved separately (one more
right-hand side of the step's back-solve, no body velocity) giving U_eq, N_eq, D_eq.  Reported U_cv = U − U_eq,
N_cv = N − N_eq; the main trajectory is identical with or without twins.

Why E[N_eq] = 0: a rotation depending only on the past, applied to the present increment,
leaves it a standard normal independent of the past, so the twins are exactly a quiescent
equilibrium ensemble whatever the flow does.  Its law has every symmetry of the body, the box
and the seeding region — the mirror z → −z for the spheroid, the two-fold (dyad) axis ŷ through
the helix centreline, (x, y, z) → (−x, y, −z), for the helix — and both maps reverse the
x-rotation and x-translation, so E[N_eq] = E[U_eq] = E[D_eq] = 0, up to the mesh, which is not
exactly symmetric.  Rejected designs (measured): twins at the main mid-points without bounce-
back (they enter the body: a bias of −35 % of the polymer effect); twins at the main mid-points
with bounce-back (the positions depend on Q̂ ≈ Q̂_eq through the bounces: a residual bias of
−20 %); twins at their own mid-points with unrotated noise (unbiased, but decorrelated within
a turn: the variance *rose*, factors 0.7 for U and 0.3 for N at De = 0.5); rotated twins that
also co-rotate rigidly with the mean angular velocity at their radius (law-preserving, no
consistent gain).  Measured factors of the present design: README.

Random numbers: the step noise is the counter-based stream of (seed, dumbbell index, step,
component) (:mod:`fem_flag.kernels.philox`), so it is drawn on every thread, in any order, and a
resumed run needs only (seed, step).  The run's numpy Generator (PCG64 seeded with ``seed``) draws
the initial state and fresh inflow dumbbells only.  All kernels are element-wise, spreading is
deterministic, so results do not depend on the numba thread count.  Checkpoints
(:mod:`fem_flag.io.checkpoint`) carry the step, the generator state (for inflow) and the
located-cell hints, so a restarted run continues bit-identically.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fem_flag.errors import PolymerBlowUp
from fem_flag.fem.points import Located, PointEvaluator
from fem_flag.fem.solvers import solve_many
from fem_flag.kernels import coupled as KC
from fem_flag.kernels import dumbbells as KD
from fem_flag.kernels.philox import seed_key
from fem_flag.polymer.dumbbells import paper_initial
from fem_flag.polymer.params import PolymerParams

__all__ = ["BLOCK", "BLOW_UP_REASONS", "CoupledSetup", "CoupledState", "CoupledEngine", "runaway"]

logger = logging.getLogger(__name__)

#: Dumbbells per block of the step (with iterations = 1 the work arrays are ~ 1 KB per dumbbell of
#: a block, so ~70 MB, independent of N).  Part of the arithmetic: results are reproducible for a
#: given value (the load is summed block by block in a fixed order).
BLOCK = 65_536

#: Reasons for the codes of :func:`fem_flag.kernels.coupled.bad_state`.
BLOW_UP_REASONS = {1: "non-finite bead state",
                   2: "connector runaway: x-extent beyond the period and 40 equilibrium sizes",
                   3: "FENE overflow |Q| >= Q_m"}

#: A connector is a runaway when its x-extent |Q̂_x| (units sqrt(k_BT/H)) exceeds both the period
#: and this many equilibrium sizes.  The engine carries Q itself and locates, evaluates and spreads
#: each bead at its own wrapped position, so a dumbbell longer than the period is no numerical
#: failure (the periodic flow sees its images, as the periodic problem does); at equilibrium
#: Q̂_x ~ N(0, 1), and |Q̂_x| ≥ 40 has probability ~1e-349, so only a runaway stretch (Hookean
#: springs where the extension rate exceeds 1/(2λ)) reaches it.  The period alone stopped every
#: large-dumbbell scene (Gd ≳ 1.5 on the helix's period 4.16) at its first steps.
RUNAWAY_Q = 40.0

#: An observable this many times its Newtonian value is a runaway, not a dilute polymer solution
#: (γ = η_p/η_s changes U, N, D by O(γ)); FENE connectors stay below Q_m while their forces explode,
#: which the bead-state checks cannot see (measured: U/U0 = 1.5e9 with b = 1e4 at De = 1.5).
RUNAWAY_FACTOR = 10.0
_REFERENCE = {"U": "U0", "torque": "N0", "drag": "D0", "wall_shear": "wall_shear"}


def runaway(obs: dict, newtonian: dict, factor: float = RUNAWAY_FACTOR) -> str | None:
    """The first observable beyond ``factor`` × its Newtonian reference, as a reason, or None.

    Parameters
    ----------
    obs : dict
        Observables of a step (flow units): ``U``, ``torque``, ``drag``, ``wall_shear`` if present.
    newtonian : dict
        References ``U0``, ``N0``, ``D0``, ``wall_shear`` of the same mesh (zero polymer load).
    factor : float
        Allowed ratio |obs/reference|.

    Returns
    -------
    str or None
        E.g. ``"runaway U = 2.7e+08, 1.5e+09× its Newtonian value"``.
    """
    for k, ref in _REFERENCE.items():
        if k in obs and ref in newtonian and abs(obs[k]) > factor * abs(newtonian[ref]) > 0:
            return f"runaway {k} = {obs[k]:.3g}, {abs(obs[k] / newtonian[ref]):.3g}× its Newtonian value"
    return None


# ------------------------------------------------------------------------------------------------
# What a case hands the engine
# ------------------------------------------------------------------------------------------------
@dataclass
class CoupledSetup:
    """What the engine needs from a scene: the factored operator and the geometry hooks.

    All lengths in 1/k, velocities in k⁻¹ω (flow units).

    Attributes
    ----------
    problem, solver, evaluator
        The Stokes problem (``rhs``, ``expand``, ``n_u``), its factored operator (``solve``) and
        the point locator/evaluator on its mesh.
    volume : float
        Volume of the seeded region (1/k³), for the statistical weight.
    sample : callable
        ``sample(n, rng) -> (n, 3)`` initial mid-points uniform in the seeded region.
    boundary : callable
        ``boundary(beads) -> beads`` bounce-back/reflection (x wrap is done on the mid-points).
    observe, cv_observe : callable
        ``observe(u, p, load, x) -> dict`` per-step observables (floats); ``cv_observe`` the same
        for the twins' flow (default ``observe``).
    body_velocity, wall_velocity
        Boundary data of the base flow (solved once).
    drift : ndarray (3,)
        Added to the bead advection velocity (frame velocity, α x̂ for the helix).
    xmin, period : float
        x-period [xmin, xmin + period) of the mid-points, or ``period = None`` (no wrap).
    newtonian : dict
        Newtonian references (``U0``, ``N0``, ``D0``, ...) for the runaway check.
    info : dict
        Set-up facts for reports (cells, dofs, solver, timings).
    recycle : callable or None
        ``recycle(rc, Q, rng, s, spring) -> indices`` acts in place on the main ensemble after
        the boundaries of every step (an outflow/inflow condition) and returns the indices of
        the dumbbells it replaced.
    """

    problem: object
    solver: object
    evaluator: PointEvaluator
    volume: float
    sample: Callable
    boundary: Callable
    observe: Callable
    cv_observe: Callable | None = None
    body_velocity: np.ndarray | None = None
    wall_velocity: Callable | None = None
    drift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    xmin: float = 0.0
    period: float | None = None
    newtonian: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    recycle: Callable | None = None


# ------------------------------------------------------------------------------------------------
# Engine
# ------------------------------------------------------------------------------------------------
@dataclass
class CoupledState:
    """The dumbbells between steps (what a checkpoint holds with the generator state).

    Attributes
    ----------
    rc : ndarray (N, 3)
        Mid-points (flow units, x wrapped into the period).
    Q : ndarray (N, 3)
        Connectors Q̂ = Q/s in spring units (s = sqrt(k_BT/H)).
    cells : ndarray (2N,) of int64
        Cells of the beads (bead 1 of all, then bead 2 of all) located in the last step: the
        walks' start for the next one (−1: not yet located).
    rc_eq, Q_eq, cells_eq
        The same for the control variate's equilibrium twins, or None.
    step : int
        Steps done; t = step · dt.
    """

    rc: np.ndarray
    Q: np.ndarray
    cells: np.ndarray
    Q_eq: np.ndarray | None = None
    cells_eq: np.ndarray | None = None
    step: int = 0
    rc_eq: np.ndarray | None = None


@dataclass
class _Block:
    """Work of dumbbells a..b (group g) within one step: start-of-step velocities V̂0, v̄0 (m, 3;
    empty when no corrector needs them), start-of-step bead cells (2m,), the latest iterate
    (rc, Q̂) (m, 3) and, during fixed-point iterations, its located beads; θ0 the mid-point
    azimuths (twins).  The noise is not stored: every kernel recomputes it from its counter."""

    g: int
    a: int
    b: int
    V0: np.ndarray
    vbar0: np.ndarray
    hint: np.ndarray
    rc: np.ndarray
    Q: np.ndarray
    theta0: np.ndarray | None = None
    located: Located | None = None


class CoupledEngine:
    """Advance dumbbells two-way coupled to a factored Stokes operator (see the module doc).

    Parameters
    ----------
    setup : CoupledSetup
        Operator and geometry hooks of the case.
    params : PolymerParams
        Model and run parameters (flow units).

    Attributes
    ----------
    wH : float
        Statistical weight times spring constant, w H = 3 γ V/(De Gd² N) (flow units).
    c : float
        Point force on the fluid per unit spring-unit force F̂, c = w H s.
    timings : dict
        Accumulated wall time (s) per phase of the step: ``locate``, ``evaluate_integrate`` (the
        fused P2 evaluation, noise and predictor/corrector kernels), ``spring_spread``, ``solve``
        (the back-solves), ``boundary``, ``control_variate`` (the twins' step), ``observe``.
    diagnostics : dict
        Counts: ``fene_clips`` (connectors shortened after a bounce), ``recycled`` (inflow).
    """

    def __init__(self, setup: CoupledSetup, params: PolymerParams) -> None:
        self.setup = setup
        self.params = params
        self.s = params.s
        self.b = params.b_kernel
        self.wH = params.weight_H(setup.volume)
        self.c = self.wH * self.s  # point force per unit F̂
        self.dt = float(params.dt)
        self.dtau = self.dt / params.De
        self.sqrt_dtau = math.sqrt(self.dtau)
        self.sc = math.sqrt(params.Gd**2 / (12.0 * params.De) * self.dt)  # sqrt(k_BT/ζ dt)
        self.rel_scale = params.De / self.s
        self.drift = np.ascontiguousarray(setup.drift, dtype=np.float64)
        self.n_u = setup.problem.n_u
        self.period = setup.period
        self.key = seed_key(params.seed)
        self.edofs = np.ascontiguousarray(setup.evaluator.element_dofs("P2").T, dtype=np.int64)
        self.timings = {k: 0.0 for k in ("locate", "evaluate_integrate", "spring_spread", "solve", "boundary",
                                         "control_variate", "observe")}
        self.diagnostics = {"fene_clips": 0}
        n = params.dumbbells
        # self-exclusion (module doc): two halves, each advected by the other's doubled flow
        self.group_edges = [0, n // 2, n] if (params.self_exclusion and n >= 2) else [0, n]
        self._base = None
        logger.debug("coupled engine: %d %s dumbbells in %d group(s), blocks of %d, w H = %.6g",
                     n, params.model, len(self.group_edges) - 1, BLOCK, self.wH)

    # --- state --------------------------------------------------------------------------------
    def initial_state(self, rng: np.random.Generator) -> CoupledState:
        """Paper II.2: mid-points uniform in the region, Q Gaussian (Hookean, variance k_BT/H per
        component) or |Q| = sqrt(3 k_BT/H) in a random direction (FENE); beads then bounced and
        reflected like after any step."""
        p = self.params
        rc = self.setup.sample(p.dumbbells, rng)
        Q = paper_initial(p.dumbbells, p.spring, rng)
        beads = np.empty((2 * p.dumbbells, 3))
        KC.beads_from(rc, Q, self.s, beads)
        beads = self.setup.boundary(beads)
        KC.from_beads(beads, self.s, self.setup.xmin, self.period or 0.0, rc, Q)
        if p.model == "fene":
            self.diagnostics["fene_clips"] += int(KC.clip_fene(Q, self.b, 1.0 - 1e-9))
        state = CoupledState(rc=rc, Q=Q, cells=np.full(2 * p.dumbbells, -1, dtype=np.int64))
        if p.control_variate:
            state.rc_eq = rc.copy()
            state.Q_eq = Q.copy()
            state.cells_eq = np.full(2 * p.dumbbells, -1, dtype=np.int64)
        return state

    # --- whole-ensemble helpers (checks and tools; the step itself works in blocks) ----------
    def locate(self, rc: np.ndarray, Q: np.ndarray, hint: np.ndarray | None = None) -> Located:
        """Locate the 2N beads of mid-points ``rc`` (N, 3) and connectors ``Q`` (N, 3, spring units)
        (bead 1 of all, then bead 2 of all; ``hint`` (2N,) cells to start the walks from)."""
        t0 = time.perf_counter()
        beads = np.empty((2 * rc.shape[0], 3))
        KC.beads_from(rc, Q, self.s, beads)
        loc = self.setup.evaluator.locate(beads, cells_hint=hint)
        self.timings["locate"] += time.perf_counter() - t0
        return loc

    def point_forces(self, Q: np.ndarray) -> np.ndarray:
        """(2N, 3) point forces on the fluid, +c F̂(Q̂) at bead 1 and −c F̂(Q̂) at bead 2 (flow units)."""
        F = np.empty_like(Q)
        KD.spring_forces(Q, self.b, F)
        out = np.empty((2 * Q.shape[0], 3))
        KC.bead_loads(F, self.c, out)
        return out

    def load(self, Q: np.ndarray, loc: Located, allow_outside: bool = False) -> np.ndarray:
        """(3, n_u) load vector ⟨f_p, φ⟩ of the weighted spring forces at the located beads."""
        t0 = time.perf_counter()
        out = self.setup.evaluator.spread(self.point_forces(Q), located=loc, n_dofs=self.n_u,
                                          basis_kind="P2", allow_outside=allow_outside)
        self.timings["spring_spread"] += time.perf_counter() - t0
        return out

    def solve(self, load: np.ndarray, with_body: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(u, p) of the load (3, n_u), with the body and wall velocities if ``with_body``."""
        return self.solve_loads([load], with_body=with_body)[0]

    def solve_loads(self, loads: list[np.ndarray], with_body: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
        """(u, p) of each load (3, n_u) from ONE multi-right-hand-side back-solve with the factored
        operator (the body and wall velocities added to every load if ``with_body``)."""
        t0 = time.perf_counter()
        pr, st = self.setup.problem, self.setup
        wv = st.wall_velocity if with_body else None
        bv = st.body_velocity if with_body else None
        rhs = None
        for j, L in enumerate(loads):  # Fortran order: the solver reads the columns without a copy
            col = pr.rhs(body_velocity=bv, load=L, wall_velocity=wv)
            if rhs is None:
                rhs = np.empty((col.size, len(loads)), order="F")
            rhs[:, j] = col
        x = solve_many(st.solver, rhs)
        del rhs
        out = [pr.expand(x[:, j], wall_velocity=wv) for j in range(len(loads))]
        self.timings["solve"] += time.perf_counter() - t0
        return out

    def base_flow(self) -> tuple[np.ndarray, np.ndarray]:
        """(u, p) of the body (and wall) velocity with no polymer load, solved once."""
        if self._base is None:
            self._base = self.solve(np.zeros((3, self.n_u)))
        return self._base

    def group_flows(self, loads: list[np.ndarray], parts: list[tuple[np.ndarray, np.ndarray]] | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
        """From the per-group loads (and their flows ``parts``, solved here if None): (u, p, load)
        of the whole ensemble for the observables and the list of fields each group is advected
        with — the base flow plus G/(G − 1) × the flow of the other groups' loads (G = 1: the
        whole flow)."""
        ub, pb = self.base_flow()
        if parts is None:
            parts = self.solve_loads(loads)
        if len(loads) == 1:
            du, dp = parts[0]
            return ub + du, pb + dp, loads[0], [ub + du]
        du = sum(q[0] for q in parts)
        dp = sum(q[1] for q in parts)
        G = len(loads)
        seen = [ub + (G / (G - 1)) * (du - q[0]) for q in parts]
        return ub + du, pb + dp, sum(loads), seen

    # --- control variate (module doc) ----------------------------------------------------------
    def _equilibrium_load(self, state: CoupledState) -> np.ndarray:
        """The spread loads of the equilibrium twins (never applied to the flow; timed as locate and
        spring_spread)."""
        return self._blocked_load(state.rc_eq, state.Q_eq, state.cells_eq, state.step, "equilibrium-twin beads")

    def _equilibrium_observe(self, load: np.ndarray, flow: tuple[np.ndarray, np.ndarray]) -> dict:
        """Observables ``<key>_eq`` of the twins' load alone and its flow (no body or wall velocity)."""
        t0 = time.perf_counter()
        obs = (self.setup.cv_observe or self.setup.observe)(flow[0], flow[1], load, None)
        self.timings["control_variate"] += time.perf_counter() - t0
        return {k + "_eq": v for k, v in obs.items()}

    def _equilibrium_advance_block(self, state: CoupledState, step: int, a: int, b: int,
                                   theta_main: np.ndarray) -> None:
        """Twins a..b: the main scheme with V̂ = 0 and no advection, driven by the main dumbbells'
        noise (recomputed from its counter) rotated about x by θ_twin − θ_main (``theta_main``: the
        main mid-points' azimuth at the start of the step), then the same boundaries."""
        t0 = time.perf_counter()
        p = self.params
        m = b - a
        mode = 0 if p.model == "fene" else (1 if p.iterations == 1 else 2)
        rcn, Qn = np.empty((m, 3)), np.empty((m, 3))
        KC.twin_advance(state.rc_eq[a:b], state.Q_eq[a:b], theta_main, a, self.key[0], self.key[1], step,
                        self.dtau, self.b, mode, self.sc, rcn, Qn)
        beads = np.empty((2 * m, 3))
        KC.beads_from(rcn, Qn, self.s, beads)
        beads = self.setup.boundary(beads)
        KC.from_beads(beads, self.s, self.setup.xmin, self.period or 0.0, state.rc_eq[a:b], state.Q_eq[a:b])
        if p.model == "fene":
            KC.clip_fene(state.Q_eq[a:b], self.b, 1.0 - 1e-9)
        self.timings["control_variate"] += time.perf_counter() - t0

    # --- blocks -------------------------------------------------------------------------------
    def _blocks(self, lo: int = 0, hi: int | None = None):
        """(a, b) of consecutive blocks of at most :data:`BLOCK` dumbbells covering lo..hi."""
        hi = self.params.dumbbells if hi is None else hi
        for a in range(lo, hi, BLOCK):
            yield a, min(hi, a + BLOCK)

    def _group_blocks(self):
        """(group, a, b) over the blocks of every group, in order."""
        e = self.group_edges
        for g in range(len(e) - 1):
            for a, b in self._blocks(e[g], e[g + 1]):
                yield g, a, b

    def _locate_block(self, rc, Q, cells, a, b, step, what="beads"):
        """Locate the 2(b − a) beads of dumbbells a..b (hints from ``cells``, the (2N,) bead
        cells: bead 1 of all, then bead 2 of all); returns (beads, located)."""
        n = self.params.dumbbells
        beads = np.empty((2 * (b - a), 3))
        KC.beads_from(rc[a:b], Q[a:b], self.s, beads)
        hint = np.concatenate([cells[a:b], cells[n + a:n + b]])
        loc = self.setup.evaluator.locate(beads, cells_hint=hint)
        if np.any(loc.cells < 0):
            raise PolymerBlowUp(step, f"{int(np.count_nonzero(loc.cells < 0))} {what} outside the mesh")
        return beads, loc

    def _blocked_load(self, rc, Q, cells, step, what="beads", lo: int = 0, hi: int | None = None):
        """Σ over the blocks of dumbbells lo..hi of the spread weighted spring forces (fixed block
        order: the sum does not depend on the thread count); ``cells`` is updated in place."""
        n = self.params.dumbbells
        load = np.zeros((3, self.n_u))
        for a, b in self._blocks(lo, hi):
            t0 = time.perf_counter()
            _, loc = self._locate_block(rc, Q, cells, a, b, step, what)
            cells[a:b], cells[n + a:n + b] = loc.cells[: b - a], loc.cells[b - a:]
            t1 = time.perf_counter()
            load += self.setup.evaluator.spread_spring_loads(Q[a:b], self.c, self.b, loc)
            t2 = time.perf_counter()
            self.timings["locate"] += t1 - t0
            self.timings["spring_spread"] += t2 - t1
        return load

    # --- the step (module doc, items 1–9) ----------------------------------------------------
    def step(self, state: CoupledState, rng: np.random.Generator) -> dict:
        """Advance ``state`` in place by dt; return the observables at the start of the step.

        The dumbbells go through in blocks of :data:`BLOCK` (in group order, then dumbbell
        order).  With ``iterations = 1`` each block is predicted, corrected (FENE) and finished
        in one pass, so the work memory is that of one block.  With ``iterations > 1`` each
        fixed-point iteration is a pass over the blocks spreading the latest iterate's loads,
        the re-solve of all of them, then a corrector pass over the blocks; the blocks'
        start-of-step velocities and iterates are kept between the passes (whole-ensemble
        memory).  The loads of the groups and of the twins are solved in one multi-right-hand-
        side back-solve.

        Parameters
        ----------
        state : CoupledState
            Mid-points, connectors and located cells at t_n = n dt; replaced by those at t_{n+1}.
        rng : numpy.random.Generator
            The run's generator, used only by an inflow ``recycle`` hook; the step's noise is the
            counter-based stream of (seed, dumbbell, step) (module doc).

        Returns
        -------
        dict
            Observables at t_n (flow units), with ``<key>_eq`` of the control variate if enabled.

        Raises
        ------
        PolymerBlowUp
            A bead outside the mesh, a bad bead state or observable, or a runaway (item 9).
        """
        p = self.params
        cells = state.cells.copy()
        e = self.group_edges
        loads = [self._blocked_load(state.rc, state.Q, cells, state.step, lo=e[g], hi=e[g + 1])
                 for g in range(len(e) - 1)]
        load_eq = self._equilibrium_load(state) if p.control_variate else None
        flows = self.solve_loads(loads + ([load_eq] if p.control_variate else []))
        u, pres, load, seen = self.group_flows(loads, flows[:len(loads)])
        self.last_flow = (u, pres)  # the coupled flow at t_n, read by the fields time series
        t0 = time.perf_counter()
        obs = self.setup.observe(u, pres, load, (state, self))
        self.timings["observe"] += time.perf_counter() - t0
        if p.control_variate:
            obs.update(self._equilibrium_observe(load_eq, flows[-1]))
        del u, pres, load, loads, flows
        seen = [np.ascontiguousarray(f.T) for f in seen]  # (n_u, 3) for the fused kernels
        pending = []
        for g, a, b in self._group_blocks():
            blk = self._predict_block(state, cells, seen[g], g, a, b)
            if p.iterations == 1:
                self._finish_block(state, blk)
            else:
                pending.append(blk)
        for _ in range(p.iterations - 1):  # fixed-point iterations: re-solve with the latest loads
            seen = self.group_flows(self._iterate_loads(pending, state.step))[3]
            seen = [np.ascontiguousarray(f.T) for f in seen]
            for blk in pending:
                self._correct_block(state, blk, seen[blk.g], blk.located)
        for blk in pending:
            self._finish_block(state, blk)
        return self._finish_step(state, rng, obs, cells)

    def _predict_block(self, state: CoupledState, cells: np.ndarray, uT: np.ndarray, g: int, a: int,
                       b: int) -> _Block:
        """Items 4–6 for dumbbells a..b of group g in its field ``uT`` (n_u, 3); for FENE also the
        first corrector, with the same field at the predicted beads (item 7)."""
        p = self.params
        m = b - a
        t0 = time.perf_counter()
        _, loc = self._locate_block(state.rc, state.Q, cells, a, b, state.step)
        t1 = time.perf_counter()
        rc0, Q0 = state.rc[a:b], state.Q[a:b]
        theta0 = None
        if p.control_variate:
            theta0 = np.empty(m)
            KC.azimuths(rc0, theta0)
        keep = m if (p.model == "fene" or p.iterations > 1) else 0
        V0, vbar0 = np.empty((keep, 3)), np.empty((keep, 3))
        Qp, rcp = np.empty((m, 3)), np.empty((m, 3))
        KC.predict(loc.cells, loc.bary, self.edofs, uT, rc0, Q0, a, self.key[0], self.key[1], state.step,
                   self.rel_scale, self.drift, self.dt, self.dtau, self.b, self.sc, V0, vbar0, rcp, Qp)
        self.timings["locate"] += t1 - t0
        self.timings["evaluate_integrate"] += time.perf_counter() - t1
        blk = _Block(g, a, b, V0, vbar0, loc.cells, rcp, Qp, theta0)
        if p.model == "fene":
            self._correct_block(state, blk, uT, self._locate_iterate(blk, state.step))
        return blk

    def _locate_iterate(self, blk: _Block, step: int) -> Located:
        """Located beads of the block's latest iterate (walks from its start-of-step cells);
        predicted beads may leave the box: then all of the block's are clamped by the boundary
        map for the location (the iterate itself is kept)."""
        t0 = time.perf_counter()
        beads = np.empty((2 * (blk.b - blk.a), 3))
        KC.beads_from(blk.rc, blk.Q, self.s, beads)
        loc = self.setup.evaluator.locate(beads, cells_hint=blk.hint)
        if np.any(loc.cells < 0):
            loc = self.setup.evaluator.locate(self.setup.boundary(beads), cells_hint=blk.hint)
            if np.any(loc.cells < 0):
                raise PolymerBlowUp(step, "predicted beads outside the mesh")
        self.timings["locate"] += time.perf_counter() - t0
        return loc

    def _iterate_loads(self, blocks: list[_Block], step: int) -> list[np.ndarray]:
        """Per-group loads of the latest iterates, summed block by block in order (the located
        beads are kept in ``blk.located`` for the corrector pass)."""
        loads = [np.zeros((3, self.n_u)) for _ in range(len(self.group_edges) - 1)]
        for blk in blocks:
            blk.located = self._locate_iterate(blk, step)
            t0 = time.perf_counter()
            Q = blk.Q if self.params.model == "hookean" else _ball(blk.Q, self.b)
            loads[blk.g] += self.setup.evaluator.spread_spring_loads(Q, self.c, self.b, blk.located)
            self.timings["spring_spread"] += time.perf_counter() - t0
        return loads

    def _correct_block(self, state: CoupledState, blk: _Block, uT: np.ndarray, loc: Located) -> None:
        """Item 7: the trapezoidal corrector of the block from its start-of-step state with the
        velocities of ``uT`` (n_u, 3) at the located iterate ``loc`` and the block's own noise."""
        t0 = time.perf_counter()
        m = blk.b - blk.a
        rc0, Q0 = state.rc[blk.a:blk.b], state.Q[blk.a:blk.b]
        Qn, rcn = np.empty((m, 3)), np.empty((m, 3))
        KC.correct(loc.cells, loc.bary, self.edofs, uT, rc0, Q0, blk.V0, blk.vbar0, blk.a, self.key[0],
                   self.key[1], state.step, self.rel_scale, self.drift, self.dt, self.dtau, self.b,
                   self.params.model == "fene", self.sc, rcn, Qn)
        blk.rc, blk.Q = rcn, Qn
        self.timings["evaluate_integrate"] += time.perf_counter() - t0

    def _finish_block(self, state: CoupledState, blk: _Block) -> None:
        """Items 8–9 for the block: state checks, boundaries, FENE clip, the new state written;
        then the block's equilibrium twins."""
        t0 = time.perf_counter()
        a, b = blk.a, blk.b
        bad = KC.bad_state(blk.rc, blk.Q, 0.0, self.b)
        if bad.any():
            raise PolymerBlowUp(state.step, BLOW_UP_REASONS[int(bad.max())]
                                + f" ({int(np.count_nonzero(bad))} dumbbells)")
        beads = np.empty((2 * (b - a), 3))
        KC.beads_from(blk.rc, blk.Q, self.s, beads)
        beads = self.setup.boundary(beads)
        KC.from_beads(beads, self.s, self.setup.xmin, self.period or 0.0, state.rc[a:b], state.Q[a:b])
        if self.params.model == "fene":
            self.diagnostics["fene_clips"] += int(KC.clip_fene(state.Q[a:b], self.b, 1.0 - 1e-9))
        self.timings["boundary"] += time.perf_counter() - t0
        if self.params.control_variate:
            self._equilibrium_advance_block(state, state.step, a, b, blk.theta0)

    def _finish_step(self, state: CoupledState, rng: np.random.Generator, obs: dict,
                     cells: np.ndarray) -> dict:
        """End of a step: inflow recycling, state checks (module doc, item 9), the located cells
        kept as the next step's hints, t_{n+1}."""
        t0 = time.perf_counter()
        if self.setup.recycle is not None:
            recycled = self.setup.recycle(state.rc, state.Q, rng, self.s, self.params.spring)
            self.diagnostics["recycled"] = self.diagnostics.get("recycled", 0) + int(recycled.size)
        hp = max(self.period / self.s, RUNAWAY_Q) if self.period else 0.0
        bad = KC.bad_state(state.rc, state.Q, hp, self.b)
        if bad.any():
            raise PolymerBlowUp(state.step, BLOW_UP_REASONS[int(bad.max())]
                                + f" ({int(np.count_nonzero(bad))} dumbbells)")
        state.cells = cells
        state.step += 1
        self.timings["boundary"] += time.perf_counter() - t0
        for k, v in obs.items():
            if not math.isfinite(v):
                raise PolymerBlowUp(state.step - 1, f"non-finite observable {k}")
        reason = runaway(obs, self.setup.newtonian)
        if reason is not None:
            raise PolymerBlowUp(state.step - 1, reason)
        return obs


def _ball(Q: np.ndarray, b: float) -> np.ndarray:
    """Predicted FENE connectors may lie outside the ball; their spring force is undefined.  For a
    re-solve with predicted loads use the connector radially clipped to 0.999 sqrt(b)."""
    Qc = Q.copy()
    KC.clip_fene(Qc, b, 0.999)
    return Qc

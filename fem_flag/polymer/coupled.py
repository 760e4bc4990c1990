r"""Two-way coupling of Brownian-dynamics dumbbells to the finite-element Stokes solver.

Units and parameters
--------------------
Flow units: length 1/k, time 1/ω, η_s = 1 (DESIGN §1).  With De = λ_H ω, Gd = sqrt(3 k_BT/H)·k,
γ = η_p/η_s and λ_H = ζ/4H:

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
Per step one ``standard_normal((N, 6))`` draw: columns 0–2 drive Q̂, 3–5 the mid-point.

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

Helix frame (DESIGN §2)
-----------------------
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
   of evaluation), one load per half of the ensemble; one back-solve per half with the factored
   operator, added to the base flow (body velocity, solved once): the whole flow u, and the
   field u_g each half is advected with (self-exclusion, below).
3. observables at t_n from u: U = −⟨u_x⟩_lateral, torque N_x (drag D for a translating body; and
   the control-variate solve, below).
4. u_g evaluated at each bead of half g → V̂0, v̄0 (+ frame drift α x̂ for the helix).
5. ξ ~ N(0,1)^{N×6} from the run's numpy Generator, drawn block by block in dumbbell order (the
   same stream as one draw; the only random numbers of a step, except fresh inflow connectors).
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
9. blow-up checks (NaN, connector ≥ half period, FENE overflow, bead outside the mesh) raise
   :class:`PolymerBlowUp`; t_{n+1} = (n+1) dt; checkpoint if due.

Self-exclusion (``self_exclusion=True``, the default)
----------------------------------------------------
A simulated dumbbell carries the weight w of many real ones, so its point forces ±w H f(Q) are
w times those of a real dumbbell, and on the mesh they induce a flow of order w H Q/(η_s h) at
its own beads: a spurious extra relaxation of the simulated dumbbell by its own Stokeslet pair
(a real dumbbell's own drag is already its bead friction ζ).  The ensemble is therefore split
into two halves; each half is advected by the base flow (body, walls) plus twice the flow of
the *other* half's loads — an unbiased estimate of the mean-field polymer flow that contains no
dumbbell's own forces.  The observables use the whole flow (base + both halves).  Cost: two
back-solves per step instead of one.  With ``self_exclusion=False`` every dumbbell sees the
whole flow, its own forces included (measured on the rotating spheroid, see README).

Control variate (``control_variate=True``)
-----------------------------------------
Equilibrium twins (rc_eq, Q̂_eq), started equal to the main dumbbells, with no flow: V̂ = 0 and
no advection of their mid-points, the same scheme and the same bounce-back/reflection.  Twin i
is driven by the main dumbbell i's increments rotated about the x axis by θ_twin − θ_main (the
azimuths of the two mid-points at the start of the step), so its connector keeps tracking the
main one in the local cylindrical frame while the main dumbbell is carried round the axis.  The
twins' loads are never applied to the flow; they are spread and solved separately (one more
back-solve per step, no body velocity) giving U_eq, N_eq, D_eq.  Reported U_cv = U − U_eq,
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

Random numbers: one numpy Generator per run (PCG64 seeded with ``seed``), drawn in numpy; all
kernels are element-wise, spreading is deterministic, so results do not depend on the numba thread
count.  Checkpoints (:mod:`fem_flag.io.checkpoint`) carry the generator state and the located-cell
hints, so a restarted run continues bit-identically.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from fem_flag.errors import PolymerBlowUp
from fem_flag.fem.observables import body_force_and_torque, boundary_weights
from fem_flag.fem.points import PointEvaluator, bounce_helix, bounce_spheroid, reflect_lateral
from fem_flag.kernels import coupled as KC
from fem_flag.kernels import dumbbells as KD
from fem_flag.polymer.dumbbells import DumbbellModel, paper_initial

__all__ = [
    "PolymerParams",
    "PolymerBlowUp",
    "CoupledSetup",
    "CoupledEngine",
    "CoupledResult",
    "prepare_helix",
    "couette_setup",
    "run_coupled",
    "autocorrelation_time",
    "mean_and_error",
]


#: Dumbbells per block of the blocked step (work arrays ~ 1 KB per dumbbell of a block, so ~70 MB
#: per block, independent of N).  Part of the arithmetic: results are reproducible for a given
#: value (the load is summed block by block in a fixed order).
BLOCK = 65_536

#: Reasons for the codes of :func:`fem_flag.kernels.coupled.bad_state`.
BLOW_UP_REASONS = {1: "non-finite bead state", 2: "connector longer than the period", 3: "FENE overflow |Q| >= Q_m"}

#: An observable this many times its Newtonian value is a runaway, not a dilute polymer solution
#: (γ = η_p/η_s changes U, N, D by O(γ)); FENE connectors stay below Q_m while their forces explode,
#: which the bead-state checks cannot see (measured: U/U0 = 1.5e9 with b = 1e4 at De = 1.5).
RUNAWAY_FACTOR = 10.0
_REFERENCE = {"U": "U0", "torque": "N0", "drag": "D0", "wall_shear": "wall_shear"}


def runaway(obs: dict, newtonian: dict, factor: float = RUNAWAY_FACTOR) -> str | None:
    """The first observable beyond ``factor`` × its Newtonian reference, as a reason, or None."""
    for k, ref in _REFERENCE.items():
        if k in obs and ref in newtonian and abs(obs[k]) > factor * abs(newtonian[ref]) > 0:
            return f"runaway {k} = {obs[k]:.3g}, {abs(obs[k] / newtonian[ref]):.3g}× its Newtonian value"
    return None

# ------------------------------------------------------------------------------------------------
# Parameters
# ------------------------------------------------------------------------------------------------
@dataclass
class PolymerParams:
    """Dumbbell model and run parameters (flow units, see module doc)."""

    model: str = "hookean"
    De: float = 1.0
    Gd: float = 0.55
    gamma: float = 0.05
    b: float | None = None
    dumbbells: int = 10_000
    seed: int = 0
    dt: float = 0.01
    t_end: float = 1.0
    region_radius: float = 2.4
    iterations: int = 1
    checkpoint_every: int | None = None
    control_variate: bool = False
    self_exclusion: bool = True

    def __post_init__(self):
        def bad(name, rule):
            raise ValueError(f"PolymerParams.{name} = {getattr(self, name)!r}: must be {rule}")

        if self.model not in ("hookean", "fene"):
            bad("model", "'hookean' or 'fene'")
        for name in ("De", "Gd", "dt", "t_end", "region_radius"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(name, "a finite number > 0")
        if not (isinstance(self.gamma, (int, float)) and math.isfinite(self.gamma) and self.gamma >= 0):
            bad("gamma", "a finite number >= 0")
        if self.model == "fene":
            if self.b is None or not (math.isfinite(self.b) and self.b > 3):
                bad("b", "a finite number > 3 for FENE (the paper start |Q|² = 3 k_BT/H needs b > 3)")
        elif self.b is not None:
            bad("b", "None for Hookean springs")
        if not (isinstance(self.dumbbells, (int, np.integer)) and self.dumbbells >= 1):
            bad("dumbbells", "an integer >= 1")
        if not (isinstance(self.seed, (int, np.integer)) and self.seed >= 0):
            bad("seed", "an integer >= 0")
        if not (isinstance(self.iterations, (int, np.integer)) and self.iterations >= 1):
            bad("iterations", "an integer >= 1")
        if self.checkpoint_every is not None and not (
                isinstance(self.checkpoint_every, (int, np.integer)) and self.checkpoint_every >= 1):
            bad("checkpoint_every", "None or an integer >= 1")
        if round(self.t_end / self.dt) < 1:
            bad("t_end", f"at least one step dt = {self.dt}")

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))

    @property
    def spring(self) -> DumbbellModel:
        return DumbbellModel(self.model, self.b if self.model == "fene" else None)

    @property
    def b_kernel(self) -> float:
        return self.spring.b_kernel

    @property
    def s(self) -> float:
        """sqrt(k_BT/H) = Gd/√3 (flow length units)."""
        return self.Gd / math.sqrt(3.0)

    def weight_H(self, volume: float) -> float:
        """w·H = 3 γ V / (De Gd² N) (module doc)."""
        return 3.0 * self.gamma * volume / (self.De * self.Gd**2 * self.dumbbells)


# ------------------------------------------------------------------------------------------------
# Geometry-specific pieces
# ------------------------------------------------------------------------------------------------
@dataclass
class CoupledSetup:
    """What the engine needs from a scene: the factored operator and the geometry hooks.

    ``boundary(beads) -> beads`` applies bounce-back/reflection (x wrap is done on the mid-points);
    ``sample(n, rng) -> (n, 3)`` draws initial mid-points uniform in the seeded region of volume
    ``volume``; ``observe(u, p, load, x) -> dict`` returns the per-step observables (floats);
    ``drift`` (3,) is added to the bead advection velocity (frame velocity).  ``recycle(rc, Q, rng, s, spring)
    -> indices``, if given, acts in place on the main ensemble after the boundaries of every step
    (an outflow/inflow condition) and returns the indices of the dumbbells it replaced.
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


def helix_candidates(points: np.ndarray, R: float, rf: float, alpha: float) -> np.ndarray:
    """Indices of the points that can lie within r_f of the helix centreline (a superset, exact).

    The closest-point search of ``bounce_helix`` costs ~7 µs per point, so only these go through
    it (an element-wise kernel: the result equals bouncing every point).  For P = (x, ρ, θ) and
    C(s) = (αs, R cos s, R sin s): |P − C(s)| < r_f needs |x − αs| < r_f, |ρ − R| < r_f and
    ρ² + R² − 2ρR cos(θ − s) ≥ 4ρR sin²((θ − s)/2) < r_f², i.e. |θ − s| < φ_max with
    sin(φ_max/2) = r_f / (2 sqrt((R − r_f) R)); together |θ − x/α| < r_f/α + φ_max (mod 2π).
    """
    rho = np.hypot(points[:, 1], points[:, 2])
    near = np.abs(rho - R) < rf
    idx = np.flatnonzero(near)
    if not idx.size:
        return idx
    phi_max = 2 * math.asin(min(1.0, rf / (2 * math.sqrt(max(R - rf, 1e-300) * R))))
    width = rf / alpha + phi_max + 1e-9
    th = np.arctan2(points[idx, 2], points[idx, 1]) - points[idx, 0] / alpha
    d = np.abs((th + np.pi) % (2 * np.pi) - np.pi)
    return idx[d < width]


def _factored(scene, body_mesh, cache_dir, solver_kind):
    """Mesh (or reuse ``body_mesh``), assemble, factor and build the point locator, timed."""
    from fem_flag.fem.solvers import make_solver
    from fem_flag.simulation import build_mesh, operator

    timings = {}
    t0 = time.perf_counter()
    bm = build_mesh(scene, cache_dir=cache_dir) if body_mesh is None else body_mesh
    timings["mesh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    problem = operator(scene, bm)
    timings["assemble"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    solver = make_solver(problem, solver_kind or scene.flow.solver)
    timings["factor"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ev = PointEvaluator(bm.mesh, period=bm.period)
    timings["locator"] = time.perf_counter() - t0
    return bm, problem, solver, ev, timings


def _cylinder_sampler(xlo: float, Lx: float, radius: float, inside: Callable, oversample: float) -> Callable:
    """``sample(n, rng)``: n points uniform in the periodic cylinder r < radius, rejecting those
    ``inside(points)`` flags (the body); draws in batches of ``oversample`` × the shortfall."""

    def sample(n, rng):
        out = np.empty((0, 3))
        while out.shape[0] < n:
            m = int(oversample * (n - out.shape[0])) + 16
            r = radius * np.sqrt(rng.random(m))
            th = 2 * np.pi * rng.random(m)
            x = np.column_stack([xlo + Lx * rng.random(m), r * np.cos(th), r * np.sin(th)])
            out = np.concatenate([out, x[~inside(x)]])
        return np.ascontiguousarray(out[:n])

    return sample


def _body_observers(problem, uB, name: str, which: int, extra: Callable | None = None):
    """(observe, cv_observe) for a setup: ``name`` = the x-component of the body's force
    (``which`` 0) or torque (1) on the fluid (:func:`body_force_and_torque`) with the body moving at
    ``uB``, and for the twins' loads alone with the body at rest; ``extra(u) -> dict`` adds more."""

    def make(vel):
        def observe(u, p, load, x):
            out = {name: float(body_force_and_torque(problem, u, vel)[which][0])}
            if extra is not None:
                out.update(extra(u))
            return out

        return observe

    return make(uB), make(np.zeros_like(uB))


def prepare_helix(scene, body_mesh=None, cache_dir=None, solver_kind: str | None = None,
                  region_radius: float = 2.4) -> CoupledSetup:
    """Mesh (or reuse ``body_mesh``), assemble, factor and solve the Newtonian reference of a helix
    scene with zero-gradient lateral boundaries."""
    from fem_flag.scene import HelixGeometry
    from fem_flag.simulation import lateral_facets

    g = scene.geometry
    if not isinstance(g, HelixGeometry):
        raise ValueError("geometry.kind: the dumbbell coupling is built for 'helix' scenes only")
    if scene.flow.lateral_boundary != "zero-gradient":
        raise ValueError("flow.lateral_boundary: the coupled helix needs 'zero-gradient' (force-free U)")
    if getattr(g, "shift", 0.0):
        raise ValueError("geometry.shift: the dumbbell coupling needs shift = 0 (bounce-back uses phase 0)")
    R, rf, alpha, half = g.helix_radius, g.filament_radius, math.cos(g.phi), 0.5 * g.lateral_size
    if not (R + rf < region_radius <= half):
        raise ValueError(f"region_radius = {region_radius}: must be in (R_h + r_f, lateral_size/2] = "
                         f"({R + rf:.3f}, {half}]")
    bm, problem, solver, ev, timings = _factored(scene, body_mesh, cache_dir, solver_kind)

    uB = problem.rigid_velocity(U=0.0, omega=1.0)
    a_lat = boundary_weights(problem, lateral_facets(bm))
    Lx = bm.period
    (xlo, _), (ylo, yhi), (zlo, zhi) = bm.bounds

    observe, cv_observe = _body_observers(problem, uB, "torque", 1, lambda u: {"U": float(-(a_lat @ u[0]))})

    def boundary(beads):
        out = np.array(beads, dtype=np.float64, copy=True)
        cand = helix_candidates(out, R, rf, alpha)
        if cand.size:
            out[cand], _ = bounce_helix(out[cand], rf, alpha, R)
        return reflect_lateral(out, (ylo, zlo), (yhi, zhi))

    sample = _cylinder_sampler(xlo, Lx, region_radius, lambda x: bounce_helix(x, rf, alpha, R)[1], 1.2)

    t0 = time.perf_counter()
    u0, p0 = problem.expand(solver.solve(problem.rhs(body_velocity=uB)))
    newt = observe(u0, p0, None, None)
    timings["newtonian_solve"] = time.perf_counter() - t0
    # tube length per period is 2π sqrt(α² + R²) = 2π: V = π r_0² L_x − 2π² r_f²
    volume = math.pi * region_radius**2 * Lx - 2 * math.pi**2 * rf**2
    return CoupledSetup(
        problem=problem, solver=solver, evaluator=ev, volume=volume, sample=sample,
        boundary=boundary, observe=observe, cv_observe=cv_observe, body_velocity=uB,
        drift=np.array([alpha, 0.0, 0.0]), xmin=xlo, period=Lx,
        newtonian={"U0": newt["U"], "N0": newt["torque"]},
        info={"cells": int(bm.mesh.t.shape[1]), "velocity_dofs": int(3 * problem.n_free),
              "region_radius": region_radius, "solver": dict(solver.info), "timings": timings},
    )


def prepare_spheroid(scene, body_mesh=None, cache_dir=None, solver_kind: str | None = None,
                     region_radius: float = 2.4) -> CoupledSetup:
    """Spheroid rotating about its axis (paper IV.3) in an x-periodic box: the body and its
    mesh are fixed (rotation leaves the shape unchanged), beads bounce back off the spheroid
    (2 d n) and reflect at the lateral box; the observable is the held torque (no U).

    Mid-points start uniform in the cylinder of ``region_radius`` about the axis, outside the
    body: V = π r_0² L_x − 4/3 π a² b.  A ``motion = 'translation'`` scene goes to
    :func:`_prepare_spheroid_translation`.
    """
    from fem_flag.scene import SpheroidGeometry

    g = scene.geometry
    if not isinstance(g, SpheroidGeometry):
        raise ValueError("geometry: prepare_spheroid needs a spheroid scene")
    if g.motion == "translation":
        return _prepare_spheroid_translation(scene, body_mesh, cache_dir, solver_kind)
    b_major, a_minor = g.semi_axes
    half = 0.5 * min(g.box[1], g.box[2])
    if not (a_minor < region_radius <= half):
        raise ValueError(f"region_radius = {region_radius}: must be in (a, half the box side] = ({a_minor}, {half}]")
    bm, problem, solver, ev, timings = _factored(scene, body_mesh, cache_dir, solver_kind)
    (xlo, xhi), (ylo, yhi), (zlo, zhi) = bm.bounds
    uB = problem.rigid_velocity(U=0.0, omega=1.0)
    Lx = bm.period

    observe, cv_observe = _body_observers(problem, uB, "torque", 1)

    def boundary(beads):
        out, _ = bounce_spheroid(np.array(beads, dtype=np.float64, copy=True), a_minor, b_major)
        return reflect_lateral(out, (ylo, zlo), (yhi, zhi))

    sample = _cylinder_sampler(xlo, Lx, region_radius, lambda x: bounce_spheroid(x, a_minor, b_major)[1], 1.3)

    t0 = time.perf_counter()
    u0, p0 = problem.expand(solver.solve(problem.rhs(body_velocity=uB)))
    N0 = observe(u0, p0, None, None)["torque"]
    timings["newtonian_solve"] = time.perf_counter() - t0
    volume = math.pi * region_radius**2 * Lx - 4.0 / 3.0 * math.pi * a_minor**2 * b_major
    return CoupledSetup(
        problem=problem, solver=solver, evaluator=ev, volume=volume, sample=sample, boundary=boundary,
        observe=observe, cv_observe=cv_observe, body_velocity=uB, xmin=xlo, period=Lx,
        newtonian={"N0": N0},
        info={"cells": int(bm.mesh.t.shape[1]), "velocity_dofs": int(3 * problem.n_free),
              "region_radius": region_radius, "solver": dict(solver.info), "timings": timings},
    )


def _prepare_spheroid_translation(scene, body_mesh, cache_dir, solver_kind) -> CoupledSetup:
    """Spheroid translating along its axis at U = 1 between no-slip walls, open x ends (paper
    IV.3, the drag D/D0).

    Frames: the Stokes solve is the lab-frame field (body velocity x̂, walls at rest); the walls
    are uniform in x, so the body frame (mesh fixed to the body, walls moving at −x̂) sees the
    same configuration at every instant, and beads are advected with u − x̂ (``drift``).  Fluid
    enters at x_max and leaves at x_min: a dumbbell whose mid-point comes within ℓ = 0.05 of x_min
    is moved by L_x − ℓ to the inflow layer at x_max and given a fresh equilibrium connector
    (``recycle``; the number density is preserved, and the inflow carries unstrained polymer as
    the undisturbed fluid far upstream).  Beads reflect at the walls and at both x ends, bounce
    back off the spheroid (2 d n).  The whole box outside the body is seeded:
    V = L_x L_y L_z − 4/3 π a² b.  Observable: the drag ``drag`` = F_x the body exerts on the fluid
    (sign as :func:`fem_flag.fem.observables.body_force_and_torque`), D/D0 against the Newtonian
    solve of the same mesh.
    """
    from fem_flag.polymer.dumbbells import equilibrium_sample

    g = scene.geometry
    if g.outer != "box" or scene.flow.lateral_boundary != "no-slip":
        raise ValueError("geometry: the translating-spheroid coupling needs outer = 'box' with "
                         "flow.lateral_boundary = 'no-slip'")
    b_major, a_minor = g.semi_axes
    bm, problem, solver, ev, timings = _factored(scene, body_mesh, cache_dir, solver_kind)
    if bm.period is not None:
        raise ValueError("geometry: the translating-spheroid coupling needs open (non-periodic) x ends")
    (xlo, xhi), (ylo, yhi), (zlo, zhi) = bm.bounds
    Lx = xhi - xlo
    layer = 0.05
    if Lx <= 2 * b_major + 4 * layer:
        raise ValueError(f"geometry.box: L_x = {Lx} too short for the inflow/outflow layers")
    uB = problem.rigid_velocity(U=1.0, omega=0.0)

    observe, cv_observe = _body_observers(problem, uB, "drag", 0)

    def boundary(beads):
        out, _ = bounce_spheroid(np.array(beads, dtype=np.float64, copy=True), a_minor, b_major)
        return reflect_lateral(out, (xlo, ylo, zlo), (xhi, yhi, zhi), axes=(0, 1, 2))

    def recycle(rc, Q, rng, s_len, model):
        idx = np.flatnonzero(rc[:, 0] < xlo + layer)
        if idx.size:
            rc[idx, 0] += Lx - layer
            Q[idx] = equilibrium_sample(idx.size, model, rng)
            # a fresh connector may put a bead beyond x_max: reflect it (the layer is far upstream)
            beads = np.empty((2 * idx.size, 3))
            KC.beads_from(np.ascontiguousarray(rc[idx]), np.ascontiguousarray(Q[idx]), s_len, beads)
            beads = reflect_lateral(beads, (xlo, ylo, zlo), (xhi, yhi, zhi), axes=(0, 1, 2))
            rci, Qi = np.empty((idx.size, 3)), np.empty((idx.size, 3))
            KC.from_beads(beads, s_len, xlo, 0.0, rci, Qi)
            rc[idx], Q[idx] = rci, Qi
        return idx

    def sample(n, rng):
        out = np.empty((0, 3))
        while out.shape[0] < n:
            m = int(1.05 * (n - out.shape[0])) + 16
            x = np.column_stack([xlo + Lx * rng.random(m), ylo + (yhi - ylo) * rng.random(m),
                                 zlo + (zhi - zlo) * rng.random(m)])
            out = np.concatenate([out, x[~bounce_spheroid(x, a_minor, b_major)[1]]])
        return np.ascontiguousarray(out[:n])

    t0 = time.perf_counter()
    u0, p0 = problem.expand(solver.solve(problem.rhs(body_velocity=uB)))
    D0 = observe(u0, p0, None, None)["drag"]
    timings["newtonian_solve"] = time.perf_counter() - t0
    volume = Lx * (yhi - ylo) * (zhi - zlo) - 4.0 / 3.0 * math.pi * a_minor**2 * b_major
    return CoupledSetup(
        problem=problem, solver=solver, evaluator=ev, volume=volume, sample=sample, boundary=boundary,
        observe=observe, cv_observe=cv_observe, body_velocity=uB, drift=np.array([-1.0, 0.0, 0.0]),
        xmin=xlo, period=None, newtonian={"D0": D0}, recycle=recycle,
        info={"cells": int(bm.mesh.t.shape[1]), "velocity_dofs": int(3 * problem.n_free),
              "region": "box", "solver": dict(solver.info), "timings": timings},
    )


def couette_setup(Lx: float = 1.0, Lz: float = 1.0, n: tuple = (2, 4, 2), y_nodes=None,
                  seed_y: tuple = (0.0, 1.0), groups: int = 0) -> CoupledSetup:
    """Plane Couette cell: x-periodic (Lx), walls y = 0 (rest) and y = 1 (velocity x̂), natural z
    faces (beads reflected there and at the walls); wall shear rate 1.  ``n`` cells per direction
    (or explicit ``y_nodes``); dumbbells are seeded uniformly in seed_y[0] < y < seed_y[1]
    (volume V = Lx Lz (seed_y[1] − seed_y[0])).

    Observable ``wall_shear``: x-force per area the top wall exerts on the fluid, the reaction of the
    lifted system, measured as the weak residual tested with v = y x̂ (equal to 1 on the top wall,
    0 on the bottom; at interior dofs the residual vanishes, so this is the sum of the top-wall
    reactions):  R = ∫∇u_x·∇y − ∫p ∂_x y − ⟨f_x, y⟩ = A·γ̇ + Σ_dumbbells wH f_x Q_y exactly
    (P2 reproduces y), i.e. solvent stress plus the Kramers–Kirkwood polymer stress.
    With ``groups = G > 0`` the observables also hold ``wall_shear_g{j}`` = 1 + G·(the polymer term
    of dumbbells j·N/G ≤ i < (j+1)·N/G): G independent estimates (the dumbbells are independent
    up to the weak coupling through the flow) whose mean is the polymer part of ``wall_shear``.
    """
    from skfem import MeshTet

    from fem_flag.fem.solvers import make_solver
    from fem_flag.fem.stokes import assemble_stokes

    yn = np.linspace(0, 1, n[1] + 1) if y_nodes is None else np.asarray(y_nodes, float)
    m = MeshTet.init_tensor(np.linspace(0, Lx, n[0] + 1), yn, np.linspace(0, Lz, n[2] + 1))
    walls = m.facets_satisfying(lambda x: np.isclose(x[1], 0) | np.isclose(x[1], 1))
    problem = assemble_stokes(m, body_cells=[], penalty=1.0, period=Lx, no_slip_facets=walls)
    solver = make_solver(problem, "direct")
    ev = PointEvaluator(m, period=Lx)
    y = problem.ubasis.doflocs[1].copy()
    area = Lx * Lz

    def wall(x):
        return np.vstack([x[1], 0 * x[1], 0 * x[1]])

    def observe(u, p, load, state):
        r = y @ (problem.K @ u[0]) - y @ (problem.D[0].T @ p)
        if load is not None:
            r -= y @ load[0]
        out = {"wall_shear": float(r / area)}
        if groups and state is not None:
            st, eng = state
            F = np.empty_like(st.Q)
            KD.spring_forces(st.Q, eng.b, F)
            beads = np.empty((2 * st.Q.shape[0], 3))
            KC.beads_from(st.rc, st.Q, eng.s, beads)
            n = st.Q.shape[0]
            qy = beads[n:, 1] - beads[:n, 1]  # actual y-difference of the beads
            edges = np.linspace(0, n, groups + 1).round().astype(int)
            for j in range(groups):
                sl = slice(edges[j], edges[j + 1])
                out[f"wall_shear_g{j}"] = float(1.0 + groups * eng.c * (F[sl, 0] @ qy[sl]) / area)
        return out

    def boundary(beads):
        return reflect_lateral(beads, (0.0, 0.0), (1.0, Lz))

    def sample(k, rng):
        y = seed_y[0] + (seed_y[1] - seed_y[0]) * rng.random(k)
        return np.column_stack([Lx * rng.random(k), y, Lz * rng.random(k)])

    u0, p0 = problem.expand(solver.solve(problem.rhs(wall_velocity=wall)), wall_velocity=wall)
    return CoupledSetup(
        problem=problem, solver=solver, evaluator=ev, volume=area * (seed_y[1] - seed_y[0]), sample=sample,
        boundary=boundary, observe=observe, wall_velocity=wall, xmin=0.0, period=Lx,
        newtonian={"wall_shear": observe(u0, p0, None, None)["wall_shear"]},
        info={"cells": int(m.t.shape[1])},
    )


# ------------------------------------------------------------------------------------------------
# Engine
# ------------------------------------------------------------------------------------------------
@dataclass
class CoupledState:
    rc: np.ndarray
    Q: np.ndarray
    cells: np.ndarray
    Q_eq: np.ndarray | None = None
    cells_eq: np.ndarray | None = None
    step: int = 0
    rc_eq: np.ndarray | None = None


class CoupledEngine:
    """Advance dumbbells two-way coupled to a factored Stokes operator (see the module doc)."""

    def __init__(self, setup: CoupledSetup, params: PolymerParams):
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
        self.timings = {k: 0.0 for k in ("locate", "evaluate", "spring_spread", "solve", "integrate",
                                         "boundary", "control_variate", "observe")}
        self.diagnostics = {"fene_clips": 0}
        n = params.dumbbells
        self._work = None  # whole-ensemble work arrays, allocated on first use (not by the blocked step)
        # self-exclusion (module doc): two halves, each advected by the other's doubled flow
        self.group_edges = [0, n // 2, n] if (params.self_exclusion and n >= 2) else [0, n]
        self._base = None

    def _buffers(self):
        if self._work is None:
            n = self.params.dumbbells
            self._work = (np.empty((2 * n, 3)), np.empty((n, 3)), np.empty((2 * n, 3)))
        return self._work

    @property
    def _beads(self):
        return self._buffers()[0]

    @property
    def _F(self):
        return self._buffers()[1]

    @property
    def _loads(self):
        return self._buffers()[2]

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

    # --- pieces -------------------------------------------------------------------------------
    def locate(self, rc, Q, hint):
        t0 = time.perf_counter()
        KC.beads_from(rc, Q, self.s, self._beads)
        loc = self.setup.evaluator.locate(self._beads, cells_hint=hint)
        self.timings["locate"] += time.perf_counter() - t0
        return loc

    def load(self, Q, loc, allow_outside=False):
        """(3, n_u) load vector ⟨f_p, φ⟩ of the weighted spring forces at the located beads."""
        t0 = time.perf_counter()
        KD.spring_forces(Q, self.b, self._F)
        KC.bead_loads(self._F, self.c, self._loads)
        out = self.setup.evaluator.spread(self._loads, located=loc, n_dofs=self.n_u, basis_kind="P2",
                                          allow_outside=allow_outside)
        self.timings["spring_spread"] += time.perf_counter() - t0
        return out

    def solve(self, load, with_body=True):
        t0 = time.perf_counter()
        pr, st = self.setup.problem, self.setup
        wv = st.wall_velocity if with_body else None
        rhs = pr.rhs(body_velocity=st.body_velocity if with_body else None, load=load, wall_velocity=wv)
        u, p = pr.expand(st.solver.solve(rhs), wall_velocity=wv)
        self.timings["solve"] += time.perf_counter() - t0
        return u, p

    def _group_loads(self, Q, loc):
        """Per-group loads at located beads (whole-ensemble arrays; forces of the other groups
        masked)."""
        e = self.group_edges
        if len(e) == 2:
            return [self.load(Q, loc)]
        n = self.params.dumbbells
        out = []
        t0 = time.perf_counter()
        KD.spring_forces(Q, self.b, self._F)
        KC.bead_loads(self._F, self.c, self._loads)
        for g in range(len(e) - 1):
            f = np.zeros_like(self._loads)
            for off in (0, n):
                f[off + e[g]:off + e[g + 1]] = self._loads[off + e[g]:off + e[g + 1]]
            out.append(self.setup.evaluator.spread(f, located=loc, n_dofs=self.n_u, basis_kind="P2"))
        self.timings["spring_spread"] += time.perf_counter() - t0
        return out

    def _group_velocities(self, seen, loc):
        """V̂, v̄ at all beads, each group's beads in its own field ``seen[g]``."""
        if len(seen) == 1:
            return self.velocities(seen[0], loc)
        e, n = self.group_edges, self.params.dumbbells
        V, vbar = np.empty((n, 3)), np.empty((n, 3))
        for g, ug in enumerate(seen):
            Vg, vg = self.velocities(ug, loc)
            V[e[g]:e[g + 1]], vbar[e[g]:e[g + 1]] = Vg[e[g]:e[g + 1]], vg[e[g]:e[g + 1]]
        return V, vbar

    def velocities(self, u, loc):
        """V̂ (connector units per λ_H) and v̄ (+ drift) at the located beads."""
        t0 = time.perf_counter()
        vel = self.setup.evaluator.evaluate(u, located=loc, basis_kind="P2")
        n = self.params.dumbbells
        V = np.empty((n, 3))
        vbar = np.empty((n, 3))
        KC.relative_and_mean(vel, self.rel_scale, self.drift, V, vbar)
        self.timings["evaluate"] += time.perf_counter() - t0
        return V, vbar

    # --- control variate (module doc) ----------------------------------------------------------
    def _equilibrium_observe(self, state: CoupledState) -> dict:
        """Observables ``<key>_eq`` of the uncoupled equilibrium twins' loads alone (no body
        velocity, no wall velocity)."""
        t0 = time.perf_counter()
        load = self._blocked_load(state.rc_eq, state.Q_eq, state.cells_eq, state.step, "equilibrium-twin beads")
        self.timings["control_variate"] += time.perf_counter() - t0
        u, p = self.solve(load, with_body=False)
        t0 = time.perf_counter()
        obs = (self.setup.cv_observe or self.setup.observe)(u, p, load, None)
        self.timings["control_variate"] += time.perf_counter() - t0
        return {k + "_eq": v for k, v in obs.items()}

    def _equilibrium_advance_block(self, state: CoupledState, xi: np.ndarray, a: int, b: int,
                                   theta_main: np.ndarray) -> None:
        """Twins a..b: the main scheme with V̂ = 0 and no advection, driven by ξ rotated about x
        by θ_twin − θ_main (``theta_main``: the main mid-points' azimuth at the start of the step),
        then the same boundaries (bounce-back, reflection, x wrap)."""
        t0 = time.perf_counter()
        p = self.params
        m = b - a
        rce, Qe = state.rc_eq[a:b], state.Q_eq[a:b]
        d = np.arctan2(rce[:, 2], rce[:, 1]) - theta_main
        c, sn = np.cos(d), np.sin(d)
        xr = np.empty_like(xi)
        for j in (0, 3):  # connector and mid-point increments: x kept, (y, z) rotated
            xr[:, j] = xi[:, j]
            xr[:, j + 1] = c * xi[:, j + 1] - sn * xi[:, j + 2]
            xr[:, j + 2] = sn * xi[:, j + 1] + c * xi[:, j + 2]
        Z = np.zeros((m, 3))
        Qn = np.empty((m, 3))
        if p.model == "fene":
            Qn[:] = Qe
            KD.fene_corrector(Qn, Z, Z, self.dtau, self.b, xr, self.sqrt_dtau)
        elif p.iterations == 1:
            KC.hookean_predictor(Qe, Z, self.dtau, xr, self.sqrt_dtau, Qn)
        else:
            KC.hookean_corrector(Qe, Z, Z, self.dtau, xr, self.sqrt_dtau, Qn)
        rcn = np.empty((m, 3))
        KC.centre_predictor(rce, Z, self.dt, xr, self.sc, rcn)
        beads = np.empty((2 * m, 3))
        KC.beads_from(rcn, Qn, self.s, beads)
        beads = self.setup.boundary(beads)
        rcb, Qb = np.empty((m, 3)), np.empty((m, 3))
        KC.from_beads(beads, self.s, self.setup.xmin, self.period or 0.0, rcb, Qb)
        if p.model == "fene":
            KC.clip_fene(Qb, self.b, 1.0 - 1e-9)
        state.rc_eq[a:b], state.Q_eq[a:b] = rcb, Qb
        self.timings["control_variate"] += time.perf_counter() - t0

    # --- blocked step (iterations = 1) ----------------------------------------------------------
    def _blocks(self, lo: int = 0, hi: int | None = None):
        hi = self.params.dumbbells if hi is None else hi
        for a in range(lo, hi, BLOCK):
            yield a, min(hi, a + BLOCK)

    def _group_blocks(self):
        """(group, a, b) over the blocks of every group, in order."""
        e = self.group_edges
        for g in range(len(e) - 1):
            for a, b in self._blocks(e[g], e[g + 1]):
                yield g, a, b

    def base_flow(self):
        """(u, p) of the body (and wall) velocity with no polymer load, solved once."""
        if self._base is None:
            self._base = self.solve(np.zeros((3, self.n_u)))
        return self._base

    def group_flows(self, loads):
        """From the per-group loads: (u, p, load) of the whole ensemble for the observables and
        the field each group is advected with — the base flow plus G/(G − 1) × the flow of the
        other groups' loads (G = 1: the whole flow).  One back-solve per group."""
        ub, pb = self.base_flow()
        if len(loads) == 1:
            du, dp = self.solve(loads[0], with_body=False)
            return ub + du, pb + dp, loads[0], [ub + du]
        parts = [self.solve(L, with_body=False) for L in loads]
        du = sum(q[0] for q in parts)
        dp = sum(q[1] for q in parts)
        G = len(loads)
        seen = [ub + (G / (G - 1)) * (du - q[0]) for q in parts]
        return ub + du, pb + dp, sum(loads), seen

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
        t0 = time.perf_counter()
        n = self.params.dumbbells
        load = np.zeros((3, self.n_u))
        for a, b in self._blocks(lo, hi):
            _, loc = self._locate_block(rc, Q, cells, a, b, step, what)
            cells[a:b], cells[n + a:n + b] = loc.cells[: b - a], loc.cells[b - a:]
            F = np.empty((b - a, 3))
            KD.spring_forces(Q[a:b], self.b, F)
            loads = np.empty((2 * (b - a), 3))
            KC.bead_loads(F, self.c, loads)
            load += self.setup.evaluator.spread(loads, located=loc, n_dofs=self.n_u, basis_kind="P2")
        self.timings["spring_spread"] += time.perf_counter() - t0
        return load

    def _step_blocked(self, state: CoupledState, rng: np.random.Generator) -> dict:
        """One step as :meth:`step` (module doc, items 1–9) with the particle work in blocks."""
        p = self.params
        cells = state.cells.copy()
        e = self.group_edges
        loads = [self._blocked_load(state.rc, state.Q, cells, state.step, lo=e[g], hi=e[g + 1])
                 for g in range(len(e) - 1)]
        u, pres, load, seen = self.group_flows(loads)
        t0 = time.perf_counter()
        obs = self.setup.observe(u, pres, load, (state, self))
        self.timings["observe"] += time.perf_counter() - t0
        if p.control_variate:
            obs.update(self._equilibrium_observe(state))
        fene = p.model == "fene"
        for g, a, b in self._group_blocks():
            m = b - a
            t0 = time.perf_counter()
            _, loc = self._locate_block(state.rc, state.Q, cells, a, b, state.step)
            self.timings["locate"] += time.perf_counter() - t0
            V0, vbar0 = self._velocities_block(seen[g], loc, m)
            xi = rng.standard_normal((m, 6))
            t0 = time.perf_counter()
            rc0, Q0 = state.rc[a:b], state.Q[a:b]
            theta0 = np.arctan2(rc0[:, 2], rc0[:, 1]) if p.control_variate else None
            Qp, rcp = np.empty((m, 3)), np.empty((m, 3))
            if fene:
                KD.fene_predictor(Q0, V0, self.dtau, self.b, xi, self.sqrt_dtau, Qp)
            else:
                KC.hookean_predictor(Q0, V0, self.dtau, xi, self.sqrt_dtau, Qp)
            KC.centre_predictor(rc0, vbar0, self.dt, xi, self.sc, rcp)
            self.timings["integrate"] += time.perf_counter() - t0
            if fene:  # trapezoidal corrector with u^n at the predicted beads
                t0 = time.perf_counter()
                beads = np.empty((2 * m, 3))
                KC.beads_from(rcp, Qp, self.s, beads)
                loc1 = self.setup.evaluator.locate(beads, cells_hint=loc.cells)
                if np.any(loc1.cells < 0):  # predicted beads may leave the box: clamp them by reflection
                    loc1 = self.setup.evaluator.locate(self.setup.boundary(beads), cells_hint=loc.cells)
                    if np.any(loc1.cells < 0):
                        raise PolymerBlowUp(state.step, "predicted beads outside the mesh")
                self.timings["locate"] += time.perf_counter() - t0
                V1, vbar1 = self._velocities_block(seen[g], loc1, m)
                t0 = time.perf_counter()
                Qp = Q0.copy()
                KD.fene_corrector(Qp, V0, V1, self.dtau, self.b, xi, self.sqrt_dtau)
                KC.centre_corrector(rc0, vbar0, vbar1, self.dt, xi, self.sc, rcp)
                self.timings["integrate"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            bad = KC.bad_state(rcp, Qp, 0.0, self.b)
            if bad.any():
                raise PolymerBlowUp(state.step, BLOW_UP_REASONS[int(bad.max())] + f" ({int(np.count_nonzero(bad))} dumbbells)")
            beads = np.empty((2 * m, 3))
            KC.beads_from(rcp, Qp, self.s, beads)
            beads = self.setup.boundary(beads)
            rcn, Qn = np.empty((m, 3)), np.empty((m, 3))
            KC.from_beads(beads, self.s, self.setup.xmin, self.period or 0.0, rcn, Qn)
            if fene:
                self.diagnostics["fene_clips"] += int(KC.clip_fene(Qn, self.b, 1.0 - 1e-9))
            state.rc[a:b], state.Q[a:b] = rcn, Qn
            if p.control_variate:
                self._equilibrium_advance_block(state, xi, a, b, theta0)
            self.timings["boundary"] += time.perf_counter() - t0
        return self._finish_step(state, rng, obs, cells)

    def _finish_step(self, state: CoupledState, rng, obs: dict, cells) -> dict:
        """End of a step (both paths): inflow recycling, state checks (module doc, item 9), the
        located cells kept as the next step's hints, t_{n+1}."""
        t0 = time.perf_counter()
        if self.setup.recycle is not None:
            recycled = self.setup.recycle(state.rc, state.Q, rng, self.s, self.params.spring)
            self.diagnostics["recycled"] = self.diagnostics.get("recycled", 0) + int(recycled.size)
        hp = self.period / self.s if self.period else 0.0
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

    def _velocities_block(self, u, loc, m):
        t0 = time.perf_counter()
        vel = self.setup.evaluator.evaluate(u, located=loc, basis_kind="P2")
        V, vbar = np.empty((m, 3)), np.empty((m, 3))
        KC.relative_and_mean(vel, self.rel_scale, self.drift, V, vbar)
        self.timings["evaluate"] += time.perf_counter() - t0
        return V, vbar

    def step(self, state: CoupledState, rng: np.random.Generator) -> dict:
        """Advance ``state`` in place by dt; return the observables at the start of the step.

        With ``iterations = 1`` (Hookean Euler–Maruyama, FENE predictor–corrector on u^n) the
        dumbbells go through in blocks of :data:`BLOCK` (:meth:`_step_blocked`): memory per
        dumbbell is the state alone.  Fixed-point iterations (``iterations > 1``) re-solve with
        the predicted loads of *all* dumbbells and use whole-ensemble work arrays.
        """
        if self.params.iterations == 1:
            return self._step_blocked(state, rng)
        return self._step_full(state, rng)

    def _step_full(self, state: CoupledState, rng: np.random.Generator) -> dict:
        """One step with whole-ensemble work arrays (any ``iterations``)."""
        p = self.params
        n = p.dumbbells
        loc = self.locate(state.rc, state.Q, state.cells)
        if np.any(loc.cells < 0):
            raise PolymerBlowUp(state.step, f"{int(np.count_nonzero(loc.cells < 0))} beads outside the mesh")
        u, pres, load, seen = self.group_flows(self._group_loads(state.Q, loc))
        t0 = time.perf_counter()
        obs = self.setup.observe(u, pres, load, (state, self))
        self.timings["observe"] += time.perf_counter() - t0
        if p.control_variate:
            obs.update(self._equilibrium_observe(state))
            theta0 = np.arctan2(state.rc[:, 2], state.rc[:, 1])

        V0, vbar0 = self._group_velocities(seen, loc)
        xi = rng.standard_normal((n, 6))

        t0 = time.perf_counter()
        Qp = np.empty_like(state.Q)
        rcp = np.empty_like(state.rc)
        if p.model == "fene":
            KD.fene_predictor(state.Q, V0, self.dtau, self.b, xi, self.sqrt_dtau, Qp)
        else:
            KC.hookean_predictor(state.Q, V0, self.dtau, xi, self.sqrt_dtau, Qp)
        KC.centre_predictor(state.rc, vbar0, self.dt, xi, self.sc, rcp)
        self.timings["integrate"] += time.perf_counter() - t0
        n_corr = p.iterations if p.model == "fene" else p.iterations - 1
        for j in range(n_corr):
            loc1 = self.locate(rcp, Qp, loc.cells)
            if np.any(loc1.cells < 0):  # predicted beads may leave the box: clamp them by reflection
                self._beads[:] = self.setup.boundary(self._beads)
                loc1 = self.setup.evaluator.locate(self._beads, cells_hint=loc.cells)
                if np.any(loc1.cells < 0):
                    raise PolymerBlowUp(state.step, "predicted beads outside the mesh")
            if p.model == "fene" and j == 0:
                seen1 = seen
            else:
                seen1 = self.group_flows(self._group_loads(Qp if p.model == "hookean" else _ball(Qp, self.b), loc1))[3]
            V1, vbar1 = self._group_velocities(seen1, loc1)
            t0 = time.perf_counter()
            Qn = np.empty_like(state.Q)
            if p.model == "fene":
                Qn[:] = state.Q
                KD.fene_corrector(Qn, V0, V1, self.dtau, self.b, xi, self.sqrt_dtau)
            else:
                KC.hookean_corrector(state.Q, V0, V1, self.dtau, xi, self.sqrt_dtau, Qn)
            KC.centre_corrector(state.rc, vbar0, vbar1, self.dt, xi, self.sc, rcp)
            Qp = Qn
            self.timings["integrate"] += time.perf_counter() - t0

        t0 = time.perf_counter()
        bad = KC.bad_state(rcp, Qp, 0.0, self.b)
        if bad.any():
            code = int(bad.max())
            raise PolymerBlowUp(state.step, BLOW_UP_REASONS[code]
                                + f" ({int(np.count_nonzero(bad))} dumbbells)")
        KC.beads_from(rcp, Qp, self.s, self._beads)
        beads = self.setup.boundary(self._beads)
        KC.from_beads(beads, self.s, self.setup.xmin, self.period or 0.0, state.rc, state.Q)
        if p.model == "fene":
            self.diagnostics["fene_clips"] += int(KC.clip_fene(state.Q, self.b, 1.0 - 1e-9))
        if p.control_variate:
            self._equilibrium_advance_block(state, xi, 0, n, theta0)
        self.timings["boundary"] += time.perf_counter() - t0
        return self._finish_step(state, rng, obs, loc.cells)


def _ball(Q, b):
    """Predicted FENE connectors may lie outside the ball; their spring force is undefined.  For a
    re-solve with predicted loads use the connector radially clipped to 0.999 sqrt(b)."""
    Qc = Q.copy()
    KC.clip_fene(Qc, b, 0.999)
    return Qc


# ------------------------------------------------------------------------------------------------
# Statistics
# ------------------------------------------------------------------------------------------------
def autocorrelation_time(x, c: float = 5.0) -> float:
    """Integrated autocorrelation time τ_int (in samples) of a series, Sokal's automatic window:
    τ(M) = 1 + 2 Σ_{k=1..M} ρ_k with the smallest M ≥ c τ(M).  τ_int = 1 for uncorrelated data,
    and the variance of the mean of n samples is τ_int var(x)/n."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 4 or not np.all(np.isfinite(x)):
        return float("nan")
    y = x - x.mean()
    v = float(y @ y)
    if v == 0.0:
        return 1.0
    f = np.fft.rfft(y, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / v
    tau = 1.0
    for m in range(1, n):
        tau += 2.0 * acf[m]
        if m >= c * tau:
            break
    return float(max(tau, 1.0))


def mean_and_error(x, min_eff: float = 30.0) -> dict:
    """Mean of a correlated series with its standard error from the integrated autocorrelation
    time: se = sqrt(τ_int var(x) / n).  ``n_eff = n/τ_int``; ``reliable`` is False when fewer than
    ``min_eff`` effectively independent samples lie in the series (then the se, and τ_int
    itself, are underestimates: run longer).  The estimate of τ_int is itself low on short series
    (an AR(1) series of 5 τ_int gives n_eff ≈ 16 at the median), hence the margin of 30.

    (Fixed-count batch means — ten batches over the window — are biased low when a batch is
    shorter than the correlation time, which is of order λ_H for the torque: they were used here
    before and underestimated the error several-fold.)"""
    x = np.asarray(x, dtype=float)
    if x.size < 4:
        return {"mean": float(x.mean()) if x.size else float("nan"), "se": float("nan"),
                "tau_int": float("nan"), "n_eff": 0.0, "reliable": False}
    tau = autocorrelation_time(x)
    se = math.sqrt(tau * float(x.var(ddof=1)) / x.size)
    n_eff = x.size / tau
    return {"mean": float(x.mean()), "se": se, "tau_int": tau, "n_eff": n_eff, "reliable": bool(n_eff >= min_eff)}


# ------------------------------------------------------------------------------------------------
# Run
# ------------------------------------------------------------------------------------------------
@dataclass
class CoupledResult:
    series: dict
    newtonian: dict
    quasi_steady: dict
    timings: dict
    state: dict = field(repr=False)
    params: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    weight: dict = field(default_factory=dict)
    setup_info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"series": {k: np.asarray(v).tolist() for k, v in self.series.items()},
                "newtonian": self.newtonian, "quasi_steady": self.quasi_steady,
                "timings": self.timings, "params": self.params, "diagnostics": self.diagnostics,
                "weight": self.weight}


def _normalise(series: dict, newt: dict) -> dict:
    out = {k: np.asarray(v, dtype=float) for k, v in series.items()}
    if "U" in out and "U0" in newt:
        out["U_over_U0"] = out["U"] / newt["U0"]
        if "U_eq" in out:
            out["U_cv_over_U0"] = (out["U"] - out["U_eq"]) / newt["U0"]
    if "drag" in out and "D0" in newt:
        out["D_over_D0"] = out["drag"] / newt["D0"]
        if "drag_eq" in out:
            out["D_cv_over_D0"] = (out["drag"] - out["drag_eq"]) / newt["D0"]
    if "torque" in out and "N0" in newt:
        out["N_over_N0"] = out["torque"] / newt["N0"]
        if "torque_eq" in out:
            out["N_cv_over_N0"] = (out["torque"] - out["torque_eq"]) / newt["N0"]
    return out


def quasi_steady(series: dict, window: float = 0.5) -> dict:
    """Means and standard errors (:func:`mean_and_error`: autocorrelation-time based) over the last
    ``window`` fraction of the series; each entry also carries τ_int (steps), n_eff and
    ``reliable``."""
    t = np.asarray(series["t"])
    n0 = int(math.floor((1.0 - window) * t.size))
    out = {"window": [float(t[n0]) if t.size else float("nan"), float(t[-1]) if t.size else float("nan")],
           "window_fraction": window, "samples": int(t.size - n0), "error_method": "autocorrelation time (Sokal)"}
    for k, v in series.items():
        if k == "t":
            continue
        out[k] = mean_and_error(np.asarray(v)[n0:])
    return out


def run_coupled(scene, params: PolymerParams, progress: bool = True, checkpoint=None, restart=None,
                body_mesh=None, cache_dir=None, setup: CoupledSetup | None = None,
                on_step: Callable | None = None) -> CoupledResult:
    """Run the coupled dumbbell–Stokes time loop on a helix scene (or a prepared ``setup``).

    Parameters
    ----------
    scene : Scene (helix, zero-gradient lateral boundaries); ignored when ``setup`` is given.
    params : PolymerParams
    progress : tqdm progress bar with ETA on stderr.
    checkpoint : HDF5 path written every ``params.checkpoint_every`` steps and at the end.
    restart : HDF5 checkpoint to continue from (same params except t_end/checkpoint_every; runs on
        to ``params.t_end``).
    body_mesh, cache_dir : reuse a mesh / mesh cache directory (see ``simulation.build_mesh``).
    setup : a prepared :class:`CoupledSetup` (from :func:`prepare_helix` or :func:`couette_setup`)
        to skip meshing and factorization.
    on_step : ``on_step(state, t)`` called after every step with the state at time t (read only;
        e.g. to accumulate structure maps).  Not part of checkpoints.

    Raises
    ------
    PolymerBlowUp with the step index and reason; the last good checkpoint is kept.
    """
    from fem_flag.io.checkpoint import read_checkpoint, restore_generator, write_checkpoint

    if not isinstance(params, PolymerParams):
        raise TypeError("params must be a PolymerParams")
    t_start = time.perf_counter()
    if setup is None:
        setup = prepare_helix(scene, body_mesh=body_mesh, cache_dir=cache_dir,
                              region_radius=params.region_radius)
    t_setup = time.perf_counter() - t_start
    eng = CoupledEngine(setup, params)
    meta = {k: v for k, v in asdict(params).items() if k not in ("checkpoint_every", "t_end")}
    series: dict[str, list] = {"t": []}
    if restart is not None:
        ck = read_checkpoint(restart)
        if ck["meta"].get("params") != meta:
            raise ValueError(f"restart: checkpoint {restart} was written with different params "
                             f"({ck['meta'].get('params')})")
        st = ck["state"]
        state = CoupledState(rc=np.ascontiguousarray(st["rc"]), Q=np.ascontiguousarray(st["Q"]),
                             cells=np.ascontiguousarray(st["cells"]), Q_eq=st.get("Q_eq"),
                             cells_eq=st.get("cells_eq"), rc_eq=st.get("rc_eq"), step=ck["step"])
        eng.diagnostics.update(ck["meta"].get("diagnostics", {}))
        rng = restore_generator(ck["rng_state"])
        series = {k: list(v) for k, v in ck["series"].items()}
    else:
        rng = np.random.Generator(np.random.PCG64(params.seed))
        state = eng.initial_state(rng)
    n_steps = params.n_steps

    def save():
        if checkpoint is None:
            return None
        return write_checkpoint(
            checkpoint, step=state.step, t=state.step * params.dt,
            state={"rc": state.rc, "Q": state.Q, "cells": state.cells, "Q_eq": state.Q_eq,
                   "cells_eq": state.cells_eq, "rc_eq": state.rc_eq},
            series=series, rng_state=rng.bit_generator.state,
            meta={"params": meta, "diagnostics": eng.diagnostics})

    last_ck = Path(checkpoint) if (checkpoint is not None and Path(checkpoint).exists() and restart) else None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, initial=state.step, file=sys.stderr, desc="coupled BD", unit="step",
                   mininterval=1.0)
    t_loop = time.perf_counter()
    try:
        while state.step < n_steps:
            t_n = state.step * params.dt
            try:
                obs = eng.step(state, rng)
            except PolymerBlowUp as e:
                raise PolymerBlowUp(e.step, e.reason, last_ck) from None
            series["t"].append(t_n)
            for k, v in obs.items():
                series.setdefault(k, []).append(v)
            if on_step is not None:
                on_step(state, state.step * params.dt)
            if params.checkpoint_every and state.step % params.checkpoint_every == 0:
                last_ck = save()
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if checkpoint is not None and (not params.checkpoint_every or state.step % params.checkpoint_every):
        save()
    loop = time.perf_counter() - t_loop
    out_series = _normalise(series, setup.newtonian)
    timings = dict(eng.timings)
    timings.update(setup=t_setup, loop=loop, total=time.perf_counter() - t_start,
                   per_step=loop / max(1, n_steps - (0 if restart is None else 0)))
    return CoupledResult(
        series=out_series,
        newtonian=dict(setup.newtonian),
        quasi_steady=quasi_steady(out_series) if out_series["t"].size else {},
        timings=timings,
        state={"rc": state.rc, "Q": state.Q, "Q_eq": state.Q_eq, "rc_eq": state.rc_eq, "cells": state.cells,
               "step": state.step, "t": state.step * params.dt},
        params=asdict(params),
        diagnostics=dict(eng.diagnostics),
        weight={"wH": eng.wH, "volume": setup.volume, "n_sim": params.dumbbells / setup.volume,
                "point_force_per_F": eng.c},
        setup_info=dict(setup.info),
    )

"""Geometry-specific set-ups of the coupled dumbbell engine and its run loop (being moved into
the cases and the driver)."""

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
from fem_flag.polymer.engine import CoupledEngine, CoupledSetup, CoupledState
from fem_flag.polymer.params import PolymerParams
from fem_flag.stats import quasi_steady

__all__ = ["CoupledResult", "prepare_helix", "prepare_spheroid", "couette_setup", "run_coupled"]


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

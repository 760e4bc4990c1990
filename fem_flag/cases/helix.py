"""The rotating helix: one pitch of a helical filament in an x-periodic box.

Frames.  The mesh holds the helix fixed; every solve is the held rotation u_B = x̂ × x (U = 0,
ω = 1 about +x).  The centreline is x(s) = α s x̂ + R_h (cos s ŷ + sin s ẑ), α = cos φ,
R_h = sin φ, so one pitch is 2π α long.

Force-free swimming.  With zero-gradient (natural) lateral boundaries the net x-force on the fluid
vanishes by construction (polymer loads, too, sum to zero per dumbbell), so the helix is
force-free, and its speed is the uniform translation that brings the far field to rest,
U = −⟨u_x⟩_lateral (the mean over the lateral boundary).  Adding a uniform translation changes no
force, so N is the force-free torque.  The zero pseudo-traction makes the box fluid co-rotate
slightly (:mod:`fem_flag.fem.farfield`), which lowers U and N by ≈ 0.76/L² relatively (0.76 % at
the default L = 10); ``flow.lateral_boundary = "rotlet"`` (Newtonian only) imposes the unbounded
rotlet far field instead, leaving U at L = 10 within 0.04 % of L = 20.  With no-slip walls, two solves (held rotation, unit
translation) give the resistance matrix F = a U − b ω, N = −b U + d ω (the reference study's
Eq. 17), so U = b/a and N = d − b²/a; reciprocity (the x-force of the held rotation equals the
torque of the unit translation) is reported as a check.

Polymer frame.  In the frame moving with V_f = U − α ω/k the helix shape is fixed and the fluid
velocity is u_rot + α x̂, independent of U: dumbbells and the Oldroyd-B stress are advected with
that drift on the fixed mesh.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from fem_flag.fem.farfield import rotlet_traction_load
from fem_flag.fem.observables import (
    body_force_and_torque,
    boundary_mean,
    boundary_weights,
    reaction_force_and_torque,
)
from fem_flag.fem.points import bounce_helix, helix_boundary
from fem_flag.fem.solvers import make_solver
from fem_flag.mesh import helix_mesh
from fem_flag.mesh.surface import helix_projection
from fem_flag.polymer.engine import CoupledSetup
from fem_flag.polymer.oldroyd import OldroydBSolver

from .base import (
    Case,
    OldroydPlan,
    body_observers,
    cylinder_sampler,
    lateral_facets,
    locator,
    respond,
    section_view,
    setup_info,
)

logger = logging.getLogger(__name__)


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


class HelixCase(Case):
    """The rotating helix (module doc)."""

    kind = "helix"

    def build_mesh(self, scene, cache_dir=None):
        g, m = scene.geometry, scene.mesh
        return helix_mesh(pitch_angle=g.pitch_angle, filament_radius=g.filament_radius,
                          lateral_size=g.lateral_size, h_body=m.h_body, h_far=m.h_far, growth=m.growth,
                          cache_dir=cache_dir, shift=g.shift, interior_growth=m.interior_growth)

    def surface_projection(self, scene):
        """The tube of radius r_f around the centreline (phase −2π·shift, as the mesh builder)."""
        g = scene.geometry
        return helix_projection(math.cos(g.phi), math.sin(g.phi), g.filament_radius, -2 * math.pi * g.shift)

    def drift(self, scene) -> np.ndarray:
        """Advection drift of the helix frame, α x̂ (module doc)."""
        return np.array([math.cos(scene.geometry.phi), 0.0, 0.0])

    def newtonian(self, scene, problem, solver, bm) -> tuple[dict, dict]:
        u, p, F, N = respond(problem, solver, 0.0, 1.0)
        if scene.flow.lateral_boundary == "rotlet":
            u, p, F, N, gamma = with_rotlet_far_field(problem, solver, bm, u, p, F, N)
        obs = {"torque": float(N[0]), "force_x_rotation": float(F[0])}
        if scene.flow.lateral_boundary == "rotlet":
            obs["far_field_torque_per_length"] = gamma
        if scene.flow.lateral_boundary in ("zero-gradient", "rotlet"):
            obs["U"] = -boundary_mean(problem, lateral_facets(bm), u[0])
        else:
            _, _, Ft, Nt = respond(problem, solver, 1.0, 0.0)
            a, b, d = float(Ft[0]), -float(F[0]), float(N[0])
            obs["resistance"] = {"a": a, "b": b, "d": d}
            obs["torque_translation"] = float(Nt[0])
            obs["reciprocity_error"] = abs(Nt[0] - F[0]) / max(abs(F[0]), 1e-300)
            obs["U"] = b / a
            obs["torque_held"] = d
            obs["torque"] = d - b * b / a
        obs["frame_velocity"] = obs["U"] - math.cos(scene.geometry.phi)  # V_f = U − α ω/k
        return obs, {"u": u, "p": p}

    def coupled_setup(self, scene, bm, solver_kind: str | None = None,
                      region_radius: float | None = None) -> CoupledSetup:
        """Dumbbells around the helix: seeded in the cylinder r < region_radius outside the
        filament, bounced back off the filament, reflected at the lateral faces; observables the
        torque and U (zero-gradient lateral boundaries)."""
        g = scene.geometry
        region_radius = scene.polymer.region_radius if region_radius is None else region_radius
        if scene.flow.lateral_boundary != "zero-gradient":
            raise ValueError("flow.lateral_boundary: the coupled helix needs 'zero-gradient' (force-free U)")
        if getattr(g, "shift", 0.0):
            raise ValueError("geometry.shift: the dumbbell coupling needs shift = 0 (bounce-back uses phase 0)")
        R, rf, alpha, half = g.helix_radius, g.filament_radius, math.cos(g.phi), 0.5 * g.lateral_size
        if not (R + rf < region_radius <= half):
            raise ValueError(f"region_radius = {region_radius}: must be in (R_h + r_f, lateral_size/2] = "
                             f"({R + rf:.3f}, {half}]")
        problem, solver, timings = self.factored(scene, bm, solver_kind)
        ev = locator(bm, timings)
        uB = problem.rigid_velocity(U=0.0, omega=1.0)
        a_lat = boundary_weights(problem, lateral_facets(bm))
        Lx = bm.period
        (xlo, _), (ylo, yhi), (zlo, zhi) = bm.bounds
        observe, cv_observe = body_observers(problem, uB, "torque", 1, lambda u: {"U": float(-(a_lat @ u[0]))})

        def boundary(beads):  # = bounce the helix_candidates, then reflect_lateral (one fused pass)
            return helix_boundary(beads, rf, alpha, R, (ylo, zlo), (yhi, zhi))

        sample = cylinder_sampler(xlo, Lx, region_radius, lambda x: bounce_helix(x, rf, alpha, R)[1], 1.2)
        t0 = time.perf_counter()
        u0, p0 = problem.expand(solver.solve(problem.rhs(body_velocity=uB)))
        newt = observe(u0, p0, None, None)
        timings["newtonian_solve"] = time.perf_counter() - t0
        # tube length per period is 2π sqrt(α² + R²) = 2π: V = π r_0² L_x − 2π² r_f²
        volume = math.pi * region_radius**2 * Lx - 2 * math.pi**2 * rf**2
        return CoupledSetup(
            problem=problem, solver=solver, evaluator=ev, volume=volume, sample=sample,
            boundary=boundary, observe=observe, cv_observe=cv_observe, body_velocity=uB,
            drift=self.drift(scene), xmin=xlo, period=Lx, newtonian={"U0": newt["U"], "N0": newt["torque"]},
            info=setup_info(bm, problem, solver, timings, region_radius=region_radius),
        )

    def oldroyd(self, scene, bm, timings: dict) -> OldroydPlan:
        """Held rotation with zero-gradient sides, from rest; the stress advected with u + α x̂."""
        return rotating_oldroyd(self, scene, bm, timings, helix=True)

    def view(self, scene, bm) -> dict:
        g = scene.geometry
        return section_view(bm, 1.5 * (g.helix_radius + g.filament_radius))

    def helical_structure(self, scene) -> dict:
        g = scene.geometry
        return {"alpha": math.cos(g.phi), "period": g.period}


def with_rotlet_far_field(problem, solver, bm, u, p, F, N):
    """The held rotation with the rotlet far field on the lateral boundary (:mod:`fem_flag.fem.farfield`).

    The response to the unit rotlet pseudo-traction (body at rest) is superposed with the weight
    Γ that makes Γ the torque per unit length the body exerts: Γ = (N_0 + Γ N_1)/L_x, so
    Γ = N_0/(L_x − N_1).  One more back-solve of the same factorisation.  Returns u, p, F, N of
    the sum and Γ (η_s ω/k²).
    """
    load = rotlet_traction_load(problem, lateral_facets(bm))
    u1, p1 = problem.expand(solver.solve(problem.rhs(load=load)))
    F1, N1 = (reaction_force_and_torque(problem, u1, p1, load=load) if problem.surface_body
              else body_force_and_torque(problem, u1, np.zeros_like(u1)))
    gamma = float(N[0] / (bm.period - N1[0]))
    return u + gamma * u1, p + gamma * p1, F + gamma * F1, N + gamma * N1, gamma


def rotating_oldroyd(case: Case, scene, bm, timings: dict, helix: bool) -> OldroydPlan:
    """The Oldroyd-B set-up of a body held in rotation about x (helix or spheroid).

    η_s = 1, η_p = γ, λ = De (time unit 1/ω).  N0 (and U0 for the helix) come from the core's
    Newtonian solve of the same mesh (equal to the Oldroyd-B solver's at γ = 0: tested).
    """
    ps = scene.polymer
    t0 = time.perf_counter()
    problem = case.operator(scene, bm)
    solver = make_solver(problem, scene.flow.solver)
    uB = problem.rigid_velocity(U=0.0, omega=1.0)
    u0, _ = problem.expand(solver.solve(problem.rhs(body_velocity=uB)))
    newt = {"N0": float(body_force_and_torque(problem, u0, uB)[1][0])}
    a_lat = boundary_weights(problem, lateral_facets(bm)) if helix else None
    if helix:
        newt["U0"] = float(-(a_lat @ u0[0]))
    timings["newtonian"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = OldroydBSolver(
        bm.mesh, eta_s=1.0, eta_p=ps.gamma, lam=ps.De, body_cells=bm.mesh.subdomains["body"],
        body_velocity=lambda x: np.array([0.0 * x[0], -x[2], x[1]]), penalty=scene.flow.penalty,
        period=bm.period, order=1 if ps.log_conformation else 2, log_conformation=ps.log_conformation,
        log_splitting=ps.log_splitting,
        advection_drift=[math.cos(scene.geometry.phi), 0.0, 0.0] if helix else None,
    )
    timings["oldroyd_setup"] = time.perf_counter() - t0

    def observe(s) -> dict:
        out = {"torque": float(-s.torque("body")[0])}  # the body on the fluid, as the core
        if helix:
            out["U"] = float(-(a_lat @ s.u[0]))
        return out

    ratios = {"torque": ("N0", "N_over_N0")}
    if helix:
        ratios["U"] = ("U0", "U_over_U0")
    return OldroydPlan(newtonian=newt, solver=sol, observe=observe, ratios=ratios,
                       report=("U", "torque", "U_over_U0", "N_over_N0"), problem=problem, core_solver=solver,
                       mesh_info=case.mesh_info(bm, problem), solver_info=dict(solver.info))

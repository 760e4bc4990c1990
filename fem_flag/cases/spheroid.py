"""The spheroidal cell body: a prolate spheroid (major semi-axis along x) in a box or a tube.

Motions.  ``rotation``: held rotation about the x axis in an x-periodic box (the shape is
unchanged by the rotation, so the mesh is fixed): the torque.  ``translation``: unit translation
along x between no-slip walls with open (natural) x ends: the drag.

Dumbbells.  Rotation: beads bounce back off the spheroid (2 d n, the reference study's IV.3)
and reflect at the lateral box; mid-points start uniform in the cylinder r < region_radius
outside the body, V = π r_0² L_x − 4/3 π a² b.  Translation: the Stokes solve is the lab-frame
field (body at x̂, walls at rest); the walls are uniform in x, so the body frame (mesh fixed to
the body, walls moving at −x̂) sees the same configuration at every instant and beads are
advected with u − x̂.  Fluid enters at x_max and leaves at x_min: a dumbbell whose mid-point
comes within ℓ = 0.05 of x_min is moved by L_x − ℓ to the inflow layer at x_max with a fresh
equilibrium connector (the number density is preserved, the inflow carries unstrained polymer).
The whole box outside the body is seeded, V = L_x L_y L_z − 4/3 π a² b; D/D0 is against the
Newtonian drag of the same mesh.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from fem_flag.fem.points import bounce_spheroid, reflect_lateral
from fem_flag.kernels import coupled as KC
from fem_flag.mesh import spheroid_mesh
from fem_flag.mesh.surface import spheroid_projection
from fem_flag.polymer.dumbbells import equilibrium_sample
from fem_flag.polymer.engine import CoupledSetup

from .base import (
    Case,
    OldroydPlan,
    body_observers,
    cylinder_sampler,
    locator,
    respond,
    section_view,
    setup_info,
)
from .helix import rotating_oldroyd

logger = logging.getLogger(__name__)

#: Thickness ℓ of the outflow layer at x_min of a translating spheroid (module doc).
OUTFLOW_LAYER = 0.05


class SpheroidCase(Case):
    """The rotating or translating spheroid (module doc)."""

    kind = "spheroid"

    def build_mesh(self, scene, cache_dir=None):
        g, m = scene.geometry, scene.mesh
        return spheroid_mesh(semi_axes=tuple(g.semi_axes), box=tuple(g.box), outer=g.outer,
                             periodic=g.period is not None, h_body=m.h_body, h_far=m.h_far, growth=m.growth,
                             cache_dir=cache_dir, interior_growth=m.interior_growth)

    def surface_projection(self, scene):
        """The spheroid (x/b)² + (y² + z²)/a² = 1."""
        b_major, a_minor = scene.geometry.semi_axes
        return spheroid_projection(b_major, a_minor)

    def newtonian(self, scene, problem, solver, bm) -> tuple[dict, dict]:
        if scene.geometry.motion == "rotation":
            u, p, F, N = respond(problem, solver, 0.0, 1.0)
            return {"torque": float(N[0])}, {"u": u, "p": p}
        u, p, F, N = respond(problem, solver, 1.0, 0.0)
        return {"drag": float(F[0])}, {"u": u, "p": p}

    def coupled_setup(self, scene, bm, solver_kind: str | None = None,
                      region_radius: float | None = None) -> CoupledSetup:
        if scene.geometry.motion == "translation":
            return self._translation_setup(scene, bm, solver_kind)
        g = scene.geometry
        region_radius = scene.polymer.region_radius if region_radius is None else region_radius
        b_major, a_minor = g.semi_axes
        half = 0.5 * min(g.box[1], g.box[2])
        if not (a_minor < region_radius <= half):
            raise ValueError(f"region_radius = {region_radius}: must be in (a, half the box side] = ({a_minor}, {half}]")
        problem, solver, timings = self.factored(scene, bm, solver_kind)
        ev = locator(bm, timings)
        (xlo, xhi), (ylo, yhi), (zlo, zhi) = bm.bounds
        uB = problem.rigid_velocity(U=0.0, omega=1.0)
        Lx = bm.period
        observe, cv_observe = body_observers(problem, uB, "torque", 1)

        def boundary(beads):
            out, _ = bounce_spheroid(np.array(beads, dtype=np.float64, copy=True), a_minor, b_major)
            return reflect_lateral(out, (ylo, zlo), (yhi, zhi))

        sample = cylinder_sampler(xlo, Lx, region_radius, lambda x: bounce_spheroid(x, a_minor, b_major)[1], 1.3)
        t0 = time.perf_counter()
        u0, p0 = problem.expand(solver.solve(problem.rhs(body_velocity=uB)))
        N0 = observe(u0, p0, None, None)["torque"]
        timings["newtonian_solve"] = time.perf_counter() - t0
        volume = math.pi * region_radius**2 * Lx - 4.0 / 3.0 * math.pi * a_minor**2 * b_major
        return CoupledSetup(
            problem=problem, solver=solver, evaluator=ev, volume=volume, sample=sample, boundary=boundary,
            observe=observe, cv_observe=cv_observe, body_velocity=uB, xmin=xlo, period=Lx,
            newtonian={"N0": N0}, info=setup_info(bm, problem, solver, timings, region_radius=region_radius),
        )

    def _translation_setup(self, scene, bm, solver_kind) -> CoupledSetup:
        g = scene.geometry
        if g.outer != "box" or scene.flow.lateral_boundary != "no-slip":
            raise ValueError("geometry: the translating-spheroid coupling needs outer = 'box' with "
                             "flow.lateral_boundary = 'no-slip'")
        b_major, a_minor = g.semi_axes
        if bm.period is not None:
            raise ValueError("geometry: the translating-spheroid coupling needs open (non-periodic) x ends")
        problem, solver, timings = self.factored(scene, bm, solver_kind)
        ev = locator(bm, timings)
        (xlo, xhi), (ylo, yhi), (zlo, zhi) = bm.bounds
        Lx, layer = xhi - xlo, OUTFLOW_LAYER
        if Lx <= 2 * b_major + 4 * layer:
            raise ValueError(f"geometry.box: L_x = {Lx} too short for the inflow/outflow layers")
        uB = problem.rigid_velocity(U=1.0, omega=0.0)
        observe, cv_observe = body_observers(problem, uB, "drag", 0)
        lo, hi = (xlo, ylo, zlo), (xhi, yhi, zhi)

        def boundary(beads):
            out, _ = bounce_spheroid(np.array(beads, dtype=np.float64, copy=True), a_minor, b_major)
            return reflect_lateral(out, lo, hi, axes=(0, 1, 2))

        def recycle(rc, Q, rng, s_len, model):
            idx = np.flatnonzero(rc[:, 0] < xlo + layer)
            if idx.size:
                rc[idx, 0] += Lx - layer
                Q[idx] = equilibrium_sample(idx.size, model, rng)
                # a fresh connector may put a bead beyond x_max: reflect it (the layer is far upstream)
                beads = np.empty((2 * idx.size, 3))
                KC.beads_from(np.ascontiguousarray(rc[idx]), np.ascontiguousarray(Q[idx]), s_len, beads)
                beads = reflect_lateral(beads, lo, hi, axes=(0, 1, 2))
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
            info=setup_info(bm, problem, solver, timings, region="box"),
        )

    def oldroyd(self, scene, bm, timings: dict) -> OldroydPlan:
        """Held rotation about x (the scene's validation admits rotation only)."""
        return rotating_oldroyd(self, scene, bm, timings, helix=False)

    def view(self, scene, bm) -> dict:
        return section_view(bm, 2.0 * scene.geometry.semi_axes[1])

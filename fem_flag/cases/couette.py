"""Plane Couette cell: the test-only case of the coupled engine (homogeneous shear with walls).

Not a scene kind: tests use it to check the dumbbell weight (the polymer viscosity γ) and the
Kramers–Kirkwood wall stress against the exact Oldroyd-B start-up in a layer.
"""

from __future__ import annotations

import numpy as np
from skfem import MeshTet

from fem_flag.fem.points import PointEvaluator, reflect_lateral
from fem_flag.fem.solvers import make_solver
from fem_flag.fem.stokes import assemble_stokes
from fem_flag.kernels import coupled as KC
from fem_flag.kernels import dumbbells as KD
from fem_flag.polymer.engine import CoupledSetup

__all__ = ["couette_setup"]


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

"""Worked example of the Oldroyd-B library API (fem_flag.polymer.oldroyd).

Oldroyd-B flow past a cylinder in a channel (2-D, gmsh triangles), β = 0.59,
Wi = 0.3: build a mesh with named boundaries, give Dirichlet data per boundary
(a parabolic inflow profile, no-slip walls and cylinder), step in time with
the paper's dt = 0.0025, monitor the conformation, read the drag, then jump to
the steady state.  Runs in about a minute.
"""

# %% Parameters
import numpy as np

from fem_flag.mesh.channel import cylinder_channel_mesh
from fem_flag.polymer.oldroyd import OldroydBSolver, ViscoelasticBreakdown

eta_s, eta_p, Wi = 0.59, 0.41, 0.3  # R = U = 1, so λ = Wi

# %% Mesh: any skfem MeshTri/MeshTet with mesh.boundaries works
mesh = cylinder_channel_mesh(h_cyl=0.1, h_far=0.5, growth=0.3, upstream=15, downstream=25).mesh
print("boundaries:", sorted(mesh.boundaries), "cells:", mesh.t.shape[1])

# %% Problem: Dirichlet data are constants or callables x (dim, n) -> (dim, n)
solver = OldroydBSolver(
    mesh, eta_s=eta_s, eta_p=eta_p, lam=Wi,
    dirichlet={
        "inlet": lambda x: np.array([1.5 * (1 - x[1] ** 2 / 4), 0 * x[1]]),  # mean velocity 1
        "walls": [0.0, 0.0],
        "cylinder": [0.0, 0.0],
    },
    # outlet: not listed -> natural (solvent do-nothing) boundary
)
print("Stokes (τ = 0) drag K =", solver.force("cylinder")[0])

# %% Main loop: start-up; the callback runs every monitor_every steps
history = []


def record(s):
    history.append((s.time, s.force("cylinder")[0], s.monitor.min_eig[-1]))


try:
    solver.run(t_end=1.0, dt=0.0025, monitor_every=40, callback=record)
except ViscoelasticBreakdown as e:  # a named reason, never NaNs
    print("stopped:", e.reason, "at t =", e.time)
for t, K, m in history:
    print(f"t = {t:5.2f}  K = {K:8.3f}  min eig(c) = {m:.3f}")

# %% Steady state: the scheme's steady state does not depend on dt -> large pseudo-time steps
n = solver.steady(dt=0.2, tol=1e-8)
K = solver.force("cylinder")[0]
print(f"steady after {n} more steps: K = {K:.3f} (published 123.19 at Wi = 0.3; coarse mesh)")

# %% Analysis: fields are arrays on the mesh's P2 (u), P1 (p) and stress-space dofs
u, p, tau = solver.u, solver.p, solver.tau  # (2, n_P2), (n_P1,), (2, 2, n_stress)
print("max τ_xx =", tau[0, 0].max(), " torque on cylinder ≈", solver.torque("cylinder"))
assert abs(K - 123.19) / 123.19 < 5e-3  # coarse-mesh drag within 0.5 % (measured +0.08 %)
assert abs(solver.torque("cylinder")) < 1e-2 * K  # symmetric flow: no torque
assert solver.min_conformation_eigenvalue() > 0

"""Worked example of the Oldroyd-B library API (fem_flag.polymer.oldroyd).

Oldroyd-B flow past a cylinder in a channel (2-D, gmsh triangles), β = 0.59,
Wi = 0.3: build a mesh with named boundaries, give Dirichlet data per boundary
(a parabolic inflow profile, no-slip walls and cylinder), step in time with
the paper's dt = 0.0025, monitor the conformation, read the drag, then jump to
the steady state.  Runs in about a minute.

    python studies/oldroyd_example.py

From a test or a notebook: ``main(**SMALL)`` runs the same cells on a coarser mesh and a
shorter start-up (about 20 s).
"""

# %% [markdown]
# ## Parameters
# Every knob of the example; `main(**overrides)` overrides them.  Lengths in cylinder radii R,
# times in R/U (U the mean inflow velocity), viscosities in η_0 = η_s + η_p.

# %%
from types import SimpleNamespace

import numpy as np

from fem_flag.mesh.channel import cylinder_channel_mesh
from fem_flag.polymer.oldroyd import OldroydBSolver, ViscoelasticBreakdown
from fem_flag.studies import literate

eta_s, eta_p, Wi = 0.59, 0.41, 0.3  # solvent and polymer viscosity [η_0], Wi = λU/R [-]; R = U = 1, so λ = Wi
h_cyl, h_far, growth = 0.1, 0.5, 0.3  # element size at the cylinder and far away [R], size growth rate [-]
upstream, downstream = 15, 25  # channel length before and after the cylinder [R]
dt, t_end = 0.0025, 1.0  # start-up time step and its end [R/U] (the paper's dt)
monitor_every = 40  # steps between the start-up records [-]
steady_dt, steady_tol = 0.2, 1e-8  # pseudo-time step to the steady state [R/U], its relative stopping change [-]
K_published = 123.19  # published drag coefficient K = F_x/(η_0 U) at Wi = 0.3 (Alves et al. 2001) [-]
full = True  # the settings the checks were written for (all of them also hold at SMALL)

PARAMETERS = ("eta_s", "eta_p", "Wi", "h_cyl", "h_far", "growth", "upstream", "downstream", "dt", "t_end",
              "monitor_every", "steady_dt", "steady_tol", "K_published", "full")
# small settings for a quick run (tests): h_cyl 0.2 (steady K measured −0.06 % from the published value,
# inside the 0.5 % check) and 20 start-up steps; every check still applies
SMALL = {"h_cyl": 0.2, "t_end": 0.05, "monitor_every": 10, "full": False}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# Mesh: any skfem MeshTri/MeshTet with mesh.boundaries works.  Dirichlet data are constants or
# callables x (dim, n) -> (dim, n); a boundary not listed (the outlet) is natural (solvent
# do-nothing).  What is computed: the drag coefficient of the start-up and of the steady state;
# reference: the published steady drag at Wi = 0.3, the symmetric flow's zero torque and a
# positive-definite conformation.

# %%
def problem(p: SimpleNamespace) -> OldroydBSolver:
    mesh = cylinder_channel_mesh(h_cyl=p.h_cyl, h_far=p.h_far, growth=p.growth, upstream=p.upstream,
                                 downstream=p.downstream).mesh
    print("boundaries:", sorted(mesh.boundaries), "cells:", mesh.t.shape[1])
    return OldroydBSolver(
        mesh, eta_s=p.eta_s, eta_p=p.eta_p, lam=p.Wi,
        dirichlet={
            "inlet": lambda x: np.array([1.5 * (1 - x[1] ** 2 / 4), 0 * x[1]]),  # mean velocity 1
            "walls": [0.0, 0.0],
            "cylinder": [0.0, 0.0],
        },
        # outlet: not listed -> natural (solvent do-nothing) boundary
    )


# %% [markdown]
# ## Run
# Start-up (the callback runs every monitor_every steps), then the steady state: the scheme's
# steady state does not depend on dt, so large pseudo-time steps reach it.  Fields are arrays on
# the mesh's P2 (u), P1 (p) and stress-space dofs.

# %%
def run(p: SimpleNamespace) -> dict:
    solver = problem(p)
    K_stokes = solver.force("cylinder")[0]
    print("Stokes (τ = 0) drag K =", K_stokes)
    history = []

    def record(s):
        history.append((s.time, s.force("cylinder")[0], s.monitor.min_eig[-1]))

    try:
        solver.run(t_end=p.t_end, dt=p.dt, monitor_every=p.monitor_every, callback=record)
    except ViscoelasticBreakdown as e:  # a named reason, never NaNs
        print("stopped:", e.reason, "at t =", e.time)
    for t, K, m in history:
        print(f"t = {t:5.2f}  K = {K:8.3f}  min eig(c) = {m:.3f}")

    n = solver.steady(dt=p.steady_dt, tol=p.steady_tol)
    K = solver.force("cylinder")[0]
    print(f"steady after {n} more steps: K = {K:.3f} (published {p.K_published} at Wi = 0.3; coarse mesh)")
    u, pr, tau = solver.u, solver.p, solver.tau  # (2, n_P2), (n_P1,), (2, 2, n_stress)
    torque = solver.torque("cylinder")
    print("max τ_xx =", tau[0, 0].max(), " torque on cylinder ≈", torque)
    return {"K_stokes": K_stokes, "history": history, "steady_steps": n, "K": K, "torque": torque,
            "max_tau_xx": float(tau[0, 0].max()), "min_eig": solver.min_conformation_eigenvalue(),
            "shapes": {"u": u.shape, "p": pr.shape, "tau": tau.shape}}


# %% [markdown]
# ## Checks

# %%
def checks(r: dict, p: SimpleNamespace) -> None:
    K = r["K"]
    assert abs(K - p.K_published) / p.K_published < 5e-3  # coarse-mesh drag within 0.5 % (measured +0.08 %)
    assert abs(r["torque"]) < 1e-2 * K  # symmetric flow: no torque
    assert r["min_eig"] > 0
    print("checks passed")


def main(**overrides) -> dict:
    """Run the example with the Parameters overridden; returns its numbers after the checks."""
    p = settings(**overrides)
    r = run(p)
    checks(r, p)
    return r


if __name__ == "__main__":
    main()

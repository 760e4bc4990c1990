"""Oldroyd-B solver timings: time per step and per phase.

Cases: (a) 2-D confined cylinder (gmsh triangles), (b) coarse 3-D box with a
penalty body (structured tets), (c) ``--helix``: the helix scene's own set-up on
the default mesh, De = 1, dt = 0.05, three steps of each form (stress, log);
(d) ``--helix-run``: the issue's target, a helix Oldroyd-B run at De = 1 to
quasi-steady state in <= 10 minutes on 2 cores (log form, dt = 0.025, t = 4).

Phases (seconds, from ``OldroydBSolver.timings``): setup (assembly + Stokes
factorization, once), assemble_stress, factor_stress, solve_stress,
stokes_solve (back-solve), projection (G), monitor.

Usage:  python benchmarks/oldroyd.py [--helix] [--helix-run] [--steps 10] [--out FILE.json]
"""

import argparse
import json
import time

import numpy as np

from fem_flag.polymer.oldroyd import OldroydBSolver

PHASES = ("assemble_stress", "factor_stress", "solve_stress", "stokes_solve", "projection", "monitor")


def report(name, s, steps, wall):
    per = {k: s.timings[k] / steps for k in PHASES}
    row = dict(case=name, cells=int(s.mesh.t.shape[1]), velocity_unknowns=int(s.dim * s.nu),
               stress_unknowns=int(s.ncomp * s.ns), setup=s.timings["setup"],
               factor_stokes=s.timings["factor_stokes"], per_step=wall / steps,
               **{f"per_step_{k}": v for k, v in per.items()})
    print(f"{name}: {row['cells']} cells, {row['velocity_unknowns']} velocity / {row['stress_unknowns']} stress "
          f"unknowns; setup {row['setup']:.2f} s (Stokes factor {row['factor_stokes']:.2f} s); "
          f"{row['per_step']:.3f} s/step = " + ", ".join(f"{k} {v:.3f}" for k, v in per.items()), flush=True)
    return row


def case_2d(steps):
    from fem_flag.mesh.channel import cylinder_channel_mesh

    mesh = cylinder_channel_mesh(h_cyl=0.05, h_far=0.4, growth=0.3, upstream=15, downstream=25).mesh
    s = OldroydBSolver(mesh, eta_s=0.59, eta_p=0.41, lam=0.6,
                       dirichlet={"inlet": lambda x: np.array([1.5 * (1 - x[1] ** 2 / 4), 0 * x[1]]),
                                  "walls": [0, 0], "cylinder": [0, 0]}, breakdown_eigenvalue=-np.inf)
    t0 = time.perf_counter()
    s.run(steps * 0.0025, 0.0025, monitor_every=1)
    return report("2-D cylinder", s, steps, time.perf_counter() - t0)


def case_3d(steps, n=8):
    from skfem import MeshTet

    m = MeshTet.init_tensor(np.linspace(0, 2, 2 * n + 1), np.linspace(-1, 1, 2 * n + 1), np.linspace(-1, 1, 2 * n + 1))
    m = m.with_boundaries({"lateral": lambda x: np.isclose(np.abs(x[1]), 1) | np.isclose(np.abs(x[2]), 1)})
    c = m.p[:, m.t].mean(axis=1)
    body = np.flatnonzero(np.hypot(c[1], c[2]) < 0.3)  # a rod along x rotating about its axis
    s = OldroydBSolver(m, eta_s=1.0, eta_p=0.05, lam=1.0, dirichlet={"lateral": [0, 0, 0]}, period=2.0,
                       body_cells=body, body_velocity=lambda x: np.array([0 * x[0], -x[2], x[1]]), penalty=1e-4,
                       breakdown_eigenvalue=-np.inf)
    t0 = time.perf_counter()
    s.run(steps * 0.0025, 0.0025, monitor_every=1)
    return report(f"3-D box {m.t.shape[1]} tets", s, steps, time.perf_counter() - t0)


def case_helix(steps, log):
    """The helix scene's own Oldroyd-B set-up (fem_flag.cases.helix), De = 1, dt = 0.05."""
    import fem_flag

    form = "log-conformation" if log else "stress (BDF2)"
    sc = fem_flag.load_scene("helix-newtonian").with_updates(
        # the Lie step the README's table was measured with (the log form's default is now Strang)
        polymer={"model": "oldroyd-b", "De": 1.0, "log_conformation": log, **({"log_splitting": "lie"} if log else {})},
        time={"dt": 0.05, "t_end": 0.05 * steps})
    t0 = time.perf_counter()
    r = fem_flag.run(sc)
    wall = time.perf_counter() - t0
    t = r.polymer["solver"]["timings"]
    per = {k: t.get(k, 0.0) / steps for k in PHASES + ("local_step",)}
    row = dict(case=f"helix default mesh, {form}", cells=r.mesh_info["cells"], per_step=r.timings["time_loop"] / steps,
               setup=r.timings["newtonian"] + r.timings["oldroyd_setup"], wall=wall,
               **{f"per_step_{k}": v for k, v in per.items()})
    print(f"{row['case']}: {row['cells']} cells; set-up {row['setup']:.1f} s (Newtonian reference + Oldroyd-B); "
          f"{row['per_step']:.2f} s/step = " + ", ".join(f"{k} {v:.3f}" for k, v in per.items() if v), flush=True)
    return row


def helix_to_quasi_steady(t_end=4.0, dt=0.025):
    """Target: a helix Oldroyd-B run to quasi-steady state at De = 1 in <= 10 minutes on 2 cores.

    Quasi-steady: N/N0 at t_end within 1e-3 of its value one relaxation time earlier
    (measured on this mesh: 1.03664 at t = 4 against 1.03671 at t = 8, dt 0.05).  dt = 0.025: the
    splitting error of N/N0 is 7e-4 there (1.3e-3 at 0.05; studies/oldroyd_timestep.py).
    """
    import fem_flag

    sc = fem_flag.load_scene("helix-newtonian").with_updates(
        # the Lie step the README's 326 s was measured with (Strang, the default now, needs dt 0.1)
        polymer={"model": "oldroyd-b", "De": 1.0, "log_conformation": True, "log_splitting": "lie"},
        time={"dt": dt, "t_end": t_end})
    t0 = time.perf_counter()
    r = fem_flag.run(sc)
    wall = time.perf_counter() - t0
    tt, n = np.asarray(r.series["t"]), np.asarray(r.series["N_over_N0"])
    drift = abs(n[-1] - np.interp(t_end - 1.0, tt, n))
    row = dict(case="helix De 1 to quasi-steady (log form)", wall=wall, t_end=t_end, dt=dt, N_over_N0=float(n[-1]),
               U_over_U0=float(r.series["U_over_U0"][-1]), drift_last_lambda=float(drift),
               target_seconds=600.0, met=bool(wall <= 600.0 and drift < 1e-3))
    print(f"{row['case']}: {wall:.0f} s wall (target 600 s), N/N0 {row['N_over_N0']:.5f}, U/U0 {row['U_over_U0']:.5f}, "
          f"|ΔN/N0| over the last λ {drift:.1e}: target {'met' if row['met'] else 'NOT met'}", flush=True)
    return row


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--helix", action="store_true", help="per-step phases of both forms on the default helix mesh")
    ap.add_argument("--helix-run", action="store_true", help="the De = 1 run to quasi-steady against its target")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    rows = [case_2d(a.steps), case_3d(a.steps)]
    if a.helix:
        rows += [case_helix(3, log=False), case_helix(3, log=True)]
    if a.helix_run:
        rows.append(helix_to_quasi_steady())
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(rows, fh, indent=1)

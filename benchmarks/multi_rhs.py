"""Per-load cost of one multi-right-hand-side back-solve against single solves (not a test).

    python benchmarks/multi_rhs.py [--mesh default|coarse] [--loads 1 2 3 4] [--repeat 5]

The coupled step solves, with the one factored Stokes operator, the loads of both halves of the
self-exclusion split and of the control-variate twins: three right-hand sides.  Here the operator
of the helix mesh is factored once (PARDISO), and for k loads (random P2 loads, the shape of the
polymer's) the time of k separate ``solve`` calls is compared with one ``solve_many`` of the k
columns, interleaved, best of ``--repeat``; printed: seconds per load both ways and their ratio,
and the largest difference between the two solutions relative to the solution's size.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mesh", choices=["default", "coarse"], default="default")
    ap.add_argument("--loads", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()

    from fem_flag.cases import coupled_setup
    from fem_flag.fem.solvers import solve_many
    from fem_flag.scene import load_scene, scene_from_dict

    if a.mesh == "coarse":
        scene = scene_from_dict({"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
                                 "mesh": {"h_body": 0.1, "h_far": 1.0}})
    else:
        scene = load_scene("helix-newtonian")
    setup = coupled_setup(scene)
    pr, solver = setup.problem, setup.solver
    rng = np.random.default_rng(0)
    kmax = max(a.loads)
    rhs = np.column_stack([pr.rhs(load=rng.standard_normal((3, pr.n_u))) for _ in range(kmax)])
    solver.solve(rhs[:, 0])  # warm-up
    print(f"{a.mesh} helix: {setup.info['cells']} cells, {pr.n_unknowns} unknowns, solver {setup.info['solver']}")
    print(f"{'loads':>6} {'single [s/load]':>16} {'multi [s/load]':>15} {'multi/single':>13} {'max rel diff':>13}")
    for k in a.loads:
        single, multi = np.inf, np.inf
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            xs = np.column_stack([solver.solve(rhs[:, j]) for j in range(k)])
            single = min(single, time.perf_counter() - t0)
            t0 = time.perf_counter()
            xm = solve_many(solver, rhs[:, :k])
            multi = min(multi, time.perf_counter() - t0)
        diff = float(np.abs(xs - xm).max() / np.abs(xs).max())
        print(f"{k:>6} {single / k:>16.4f} {multi / k:>15.4f} {multi / single:>13.2f} {diff:>13.1e}")


if __name__ == "__main__":
    main()

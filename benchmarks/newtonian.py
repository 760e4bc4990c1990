"""Benchmark: phase timings and peak memory of the Newtonian helix scene.

Run on demand (not a test)::

    python benchmarks/newtonian.py [--levels 2] [--scene helix-newtonian] [--solver auto]
                                   [--h 0.05 0.035] [--penalty 1e-7] [--reference N_converged]

Each level (h_body halved per level) runs in its own process so that its peak
resident memory is its own; meshes are rebuilt (no cache) so "mesh" is the real
meshing time.  Printed per level: cells, unknowns, mesh / assemble / factor /
solve seconds, the back-solve time of one extra right-hand side, total wall
time, peak RSS, torque and U, and each level's relative difference from the
finest level.  Targets (issue "Newtonian core"): torque within 0.2 % of its
converged value in ≤ 30 s including meshing; back-solve at ~190k velocity DOFs
≤ 1.5 s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time, tempfile
from fem_flag.scene import load_scene
from fem_flag.runner import run
scene_name, h, solver, penalty = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
flow = {"solver": solver} if penalty == "scene" else {"solver": solver, "penalty": float(penalty)}
scene = load_scene(scene_name).with_updates(mesh={"h_body": h}, flow=flow)
t0 = time.perf_counter()
with tempfile.TemporaryDirectory() as d:
    res = run(scene, cache_dir=d)
wall = time.perf_counter() - t0
prob = res.problem
# one more right-hand side through the factorization the run made
rhs = prob.rhs(body_velocity=prob.rigid_velocity(1.0, 0.0))
t1 = time.perf_counter(); res.solver.solve(rhs); back = time.perf_counter() - t1
print(json.dumps({
    "h_body": h, "cells": res.mesh_info["cells"], "velocity_dofs": res.mesh_info["velocity_dofs"],
    "unknowns": prob.n_unknowns, "timings": res.timings, "back_solve": back, "wall": wall,
    "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    "solver": res.solver_info, "torque": res.observables.get("torque"), "U": res.observables.get("U"),
}))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="helix-newtonian")
    ap.add_argument("--levels", type=int, default=2)
    ap.add_argument("--solver", default="auto")
    ap.add_argument("--h", type=float, nargs="*", help="explicit h_body list (overrides --levels)")
    ap.add_argument("--penalty", default="scene", help="penalty ε (default: the scene's)")
    ap.add_argument("--reference", type=float, help="converged torque to compare with (e.g. a Richardson estimate)")
    args = ap.parse_args()
    from fem_flag.scene import load_scene

    h0 = load_scene(args.scene).mesh.h_body
    hs = args.h or [h0 / 2**i for i in range(args.levels)]
    rows = []
    for h in hs:
        out = subprocess.run(
            [sys.executable, "-c", CHILD, args.scene, str(h), args.solver, args.penalty],
            capture_output=True, text=True, check=True,
        ).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        r = rows[-1]
        t = r["timings"]
        print(
            f"h_body={h:<7.4g} cells={r['cells']:>7d} unknowns={r['unknowns']:>8d} "
            f"mesh={t['mesh']:6.1f}s assemble={t['assemble']:5.1f}s factor={t['factor']:6.1f}s "
            f"solve={t['solve']:5.2f}s back-solve={r['back_solve']:5.2f}s total={t['total']:6.1f}s "
            f"peak={r['peak_rss_gb']:5.2f}GB torque={r['torque']:.6g} U={r['U']:.6g}",
            flush=True,
        )
    finest = rows[-1]
    for r in rows:
        for k in ("torque", "U"):
            if r[k] is not None and finest[k]:
                r[f"{k}_vs_finest"] = r[k] / finest[k] - 1
        if args.reference and r["torque"] is not None:
            r["torque_vs_reference"] = r["torque"] / args.reference - 1
            print(f"h_body={r['h_body']:<7.4g} torque vs reference {r['torque_vs_reference']:+.3%} "
                  f"in {r['timings']['total']:.1f} s")
    print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Brownian dynamics against the Oldroyd-B continuum for small dumbbells (issue: Oldroyd-B, item 6).

Hookean dumbbells are an Oldroyd-B fluid when they are small compared with the flow's length scale
(Gd → 0).  On one helix mesh, from rest, with the same time step and window, compare U/U0 and
N/N0 of the coupled dumbbells at Gd = 0.0055 (the paper's small-Gd case) with the Oldroyd-B solver.

    python studies/bd_vs_oldroyd.py [--de 0.5 1.0] [--dumbbells 20000] [--t-end 6]   # ~4 min per De

Coarse mesh (r_f = 0.2, box 6, h_body = 0.1): both methods see the same discrete flow operator, so
the comparison is of the polymer models, not of the mesh.  The continuum fills the box; the
dumbbells are seeded in the largest cylinder it holds (r < 3), so only the box's corners lack
polymer in BD (with the default r < 2.4 BD read N/N0 0.0057 below Oldroyd-B at De = 0.5: the
polymer beyond r = 2.4 carries ~10 % of the polymer torque, by a two-layer Couette estimate).  The paper's range De = 0.1–2 is a
longer run of the same script (--de 0.1 0.5 1 1.5 2 --t-end 12).

Checks: the two agree within 3 standard errors of BD plus 0.1·γ (the Oldroyd-B side is
deterministic; 0.1·γ allows for the polymer-free corners, ~3 % of the polymer torque, the
dumbbells' finite size Gd and the depletion at the wall).
"""

import argparse
import json

import numpy as np

from fem_flag import run
from fem_flag.polymer.coupled import PolymerParams, prepare_helix, run_coupled
from fem_flag.scene import scene_from_dict

# Parameters
ap = argparse.ArgumentParser()
ap.add_argument("--de", type=float, nargs="+", default=[0.5, 1.0])
ap.add_argument("--dumbbells", type=int, default=20000)
ap.add_argument("--t-end", type=float, default=6.0)
ap.add_argument("--dt", type=float, default=0.02)
ap.add_argument("--gd", type=float, default=0.0055)
ap.add_argument("--gamma", type=float, default=0.05)
ap.add_argument("--seed", type=int, default=3)
args = ap.parse_args()
base = {"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
        "mesh": {"h_body": 0.1, "h_far": 1.0}}

# Mesh, problem, solver for the dumbbells (factored once)
region = 0.5 * base["geometry"]["lateral_size"]
setup = prepare_helix(scene_from_dict(base), region_radius=region)

# Main loop
rows = []
for De in args.de:
    p = PolymerParams(model="hookean", De=De, Gd=args.gd, gamma=args.gamma, dumbbells=args.dumbbells,
                      seed=args.seed, dt=args.dt, t_end=args.t_end, region_radius=region)
    bd = run_coupled(None, p, progress=False, setup=setup)
    ob = run(scene_from_dict({**base, "polymer": {"model": "oldroyd-b", "De": De, "gamma": args.gamma},
                              "time": {"dt": args.dt, "t_end": args.t_end}}))
    row = {"De": De, "window": bd.quasi_steady["window"],
           "BD": {k: bd.quasi_steady[k] for k in ("U_over_U0", "N_over_N0")},
           "OB": {k: ob.observables[k] for k in ("U_over_U0", "N_over_N0", "min_conformation_eigenvalue")},
           "OB_final": {"N_over_N0": float(ob.series["N_over_N0"][-1]), "U_over_U0": float(ob.series["U_over_U0"][-1])},
           "BD_transient": {"t": np.asarray(bd.series["t"])[::25].tolist(),
                            "N_over_N0": np.asarray(bd.series["N_over_N0"])[::25].tolist()},
           "OB_transient": {"t": np.asarray(ob.series["t"])[::25].tolist(),
                            "N_over_N0": np.asarray(ob.series["N_over_N0"])[::25].tolist()}}
    rows.append(row)
    print(json.dumps(row), flush=True)

# Analysis
print(f"\n{'De':>5} {'U/U0 BD':>18} {'U/U0 OB':>9} {'N/N0 BD':>20} {'N/N0 OB':>9} {'min eig c':>10}")
for r in rows:
    u, n = r["BD"]["U_over_U0"], r["BD"]["N_over_N0"]
    print(f"{r['De']:>5} {u['mean']:>9.4f} ± {u['se']:.4f} {r['OB']['U_over_U0']:>9.4f} "
          f"{n['mean']:>10.5f} ± {n['se']:.5f} {r['OB']['N_over_N0']:>9.5f} {r['OB']['min_conformation_eigenvalue']:>10.3f}")

# Checks
tol = 0.1 * args.gamma
for r in rows:
    for k in ("U_over_U0", "N_over_N0"):
        d = abs(r["BD"][k]["mean"] - r["OB"][k])
        assert d < 3 * r["BD"][k]["se"] + tol, (r["De"], k, d, r["BD"][k], r["OB"][k])
print("checks passed")

"""Self-exclusion of the weighted dumbbells (issue: dumbbells, item 4): does a simulated dumbbell
feel its own point forces?

A simulated dumbbell stands for w real ones (w ∝ γ V / (N Gd²)), so the flow its own forces
induce at its beads scales as w H Q / (η_s h): a spurious extra relaxation that grows as the
mesh is refined and vanishes only as N → ∞.  With ``self_exclusion`` (the default) each half of
the ensemble is advected by the other half's doubled flow (fem_flag.polymer.engine).

Scene: the prolate spheroid (a/b = 0.35) rotating about its axis in the x-periodic box 4×10×10,
Hookean dumbbells De = 0.1, Gd = 0.05, γ = 0.05 (Oldroyd-B limit: N/N0 ≈ 1 + γ less a thin
depletion layer at the wall), on two meshes, with and without self-exclusion.

    python studies/self_exclusion.py [--dumbbells 50000] [--t-end 1.5]     # ~6 minutes

Check: with self-exclusion the two meshes agree within 4 combined standard errors (control-
variate estimates, the precise ones); without it the finer mesh is lower by more than that.
"""

import argparse
import json
import math

from fem_flag.cases import coupled_setup
from fem_flag.runner import simulate_coupled
from fem_flag.polymer.params import PolymerParams
from fem_flag.scene import scene_from_dict

# Parameters
ap = argparse.ArgumentParser()
ap.add_argument("--dumbbells", type=int, default=50000)
ap.add_argument("--t-end", type=float, default=1.5)
ap.add_argument("--seed", type=int, default=2)
args = ap.parse_args()

rows = []
for h in (0.12, 0.08):
    # Mesh, problem, solver: factored once per mesh
    scene = scene_from_dict({"geometry": {"kind": "spheroid", "semi_axes": [1.0, 0.35], "box": [4.0, 10.0, 10.0],
                                          "motion": "rotation"},
                             "mesh": {"h_body": h, "h_far": 1.5}})
    setup = coupled_setup(scene)
    # Main loop
    for se in (False, True):
        p = PolymerParams(model="hookean", De=0.1, Gd=0.05, gamma=0.05, dumbbells=args.dumbbells, seed=args.seed,
                          dt=0.005, t_end=args.t_end, control_variate=True, self_exclusion=se)
        q = simulate_coupled(params=p, progress=False, setup=setup).quasi_steady
        row = {"h_body": h, "cells": setup.info["cells"], "self_exclusion": se,
               "N_over_N0": q["N_over_N0"], "N_cv_over_N0": q["N_cv_over_N0"]}
        rows.append(row)
        print(json.dumps(row), flush=True)

# Analysis
print(f"\n{'h_body':>7} {'cells':>6} {'self-excl.':>10} {'N/N0 raw':>18} {'N/N0 cv':>18}")
for r in rows:
    a, c = r["N_over_N0"], r["N_cv_over_N0"]
    print(f"{r['h_body']:>7} {r['cells']:>6} {str(r['self_exclusion']):>10} {a['mean']:>10.4f} ± {a['se']:.4f} "
          f"{c['mean']:>10.4f} ± {c['se']:.4f}")


# Checks
def gap(se):
    coarse, fine = (r["N_cv_over_N0"] for r in rows if r["self_exclusion"] is se)
    return coarse["mean"] - fine["mean"], math.hypot(coarse["se"], fine["se"])


d_on, s_on = gap(True)
d_off, s_off = gap(False)
print(f"coarse − fine: self-exclusion {d_on:+.4f} ± {s_on:.4f}; without {d_off:+.4f} ± {s_off:.4f}")
assert abs(d_on) < 4 * s_on, "with self-exclusion the result should not depend on the mesh"
assert d_off > 4 * s_off, "without self-exclusion the finer mesh should lose polymer torque"
print("checks passed")

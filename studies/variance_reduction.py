"""Control-variate variance reduction of the coupled dumbbell helix (issue: dumbbells, item 6).

Equilibrium twins, driven by the main dumbbells' Brownian increments (rotated into each twin's
local frame) and not coupled to the flow, are subtracted from the force/torque estimate (their
expectation vanishes by the helix's dyad symmetry, fem_flag.polymer.engine); the variance-
reduction factor is (se_raw / se_cv)² of the quasi-steady U/U0 and N/N0 (standard errors from
the integrated autocorrelation time, so the factors themselves are uncertain by tens of percent
at this run length).

    python studies/variance_reduction.py [--dumbbells 20000] [--t-end 6]    # ~4 minutes

Coarse mesh (r_f = 0.2, box 6, h_body 0.1): the factors, not the absolute values, are the point.
"""

import argparse
import json

import numpy as np

from fem_flag.cases import coupled_setup
from fem_flag.runner import simulate_coupled
from fem_flag.polymer.params import PolymerParams
from fem_flag.scene import scene_from_dict

# Parameters
ap = argparse.ArgumentParser()
ap.add_argument("--dumbbells", type=int, default=20000)
ap.add_argument("--t-end", type=float, default=6.0)
ap.add_argument("--seed", type=int, default=7)
args = ap.parse_args()
scene = scene_from_dict({"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
                         "mesh": {"h_body": 0.1, "h_far": 1.0}})

# Mesh, problem, solver (factored once, shared by both runs)
setup = coupled_setup(scene)

# Main loop: De = 0.5 and 1 with the control variate switched on
factors = {}
for De in (0.5, 1.0):
    p = PolymerParams(model="hookean", De=De, Gd=0.55, gamma=0.05, dumbbells=args.dumbbells, seed=args.seed,
                      dt=0.02, t_end=args.t_end, control_variate=True)
    res = simulate_coupled(params=p, progress=False, setup=setup)
    q = res.quasi_steady
    # Analysis
    half = len(res.series["t"]) // 2
    row = {"De": De, "window": q["window"]}
    for raw, cv, obs in (("U_over_U0", "U_cv_over_U0", "U"), ("N_over_N0", "N_cv_over_N0", "torque")):
        row[raw], row[cv] = q[raw], q[cv]
        row[raw + "_factor"] = (q[raw]["se"] / q[cv]["se"]) ** 2
        row[obs + "_corr"] = float(np.corrcoef(res.series[obs][half:], res.series[obs + "_eq"][half:])[0, 1])
    factors[De] = row
    print(json.dumps(row))

# Checks: the twin-corrected estimate must not move beyond 4 combined standard errors from the raw
# one (the twins' expectation is zero), and the twins must carry part of the main noise (U)
for De, row in factors.items():
    for raw, cv in (("U_over_U0", "U_cv_over_U0"), ("N_over_N0", "N_cv_over_N0")):
        diff = abs(row[raw]["mean"] - row[cv]["mean"])
        assert diff < 4 * (row[raw]["se"] ** 2 + row[cv]["se"] ** 2) ** 0.5, (De, raw, row)
    assert row["U_corr"] > 0.3, row
print("checks passed")

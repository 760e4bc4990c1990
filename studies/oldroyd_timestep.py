"""Time-step independence of the Oldroyd-B helix runs (issue: Oldroyd-B, item 1).

The same scene from rest to the same t_end with dt, dt/2, dt/4; the quasi-steady N/N0 and U/U0
(last value) and the whole transient N/N0(t) (max difference at the coarse run's times) are
compared, the observed order is p = log2(|q(dt) − q(dt/2)| / |q(dt/2) − q(dt/4)|), and the
Richardson estimate of the dt → 0 limit gives the error left at each dt.

    python studies/oldroyd_timestep.py                                   # log form, default mesh, De 1
    python studies/oldroyd_timestep.py --form stress --mesh coarse --de 0.5

Default: the log-conformation form (first order, Lie splitting) on the default helix mesh at De = 1
(where the stress form breaks), dt = 0.1, 0.05, 0.025 to t = 4 (quasi-steady: N/N0 changes by
< 1e-4 after t ≈ 4, measured), about 8 minutes on 2 cores.  Measured: N/N0 = 1.035568, 1.036595,
1.037163 (order 0.86, dt → 0: 1.03786), U/U0 = 0.995008, 0.993905, 0.993269 (order 0.79): the
splitting error is 1.3e-3 at dt = 0.05 — 3.5 % of the polymer effect N/N0 − 1 — and 7e-4 at 0.025.

Checks: the observed order is that of the scheme within ±0.5 (1 for the log form, 2 for BDF2
stress form once the start-up step's first-order error is small), and at the finest dt the
estimated error of N/N0 and U/U0 is below 1e-3 (the size of the BD error bars it is compared with);
the step that reaches 1e-3 is printed (error ∝ dt^p from the finest pair).
"""

import argparse
import json
import math

import numpy as np

from fem_flag import load_scene, run

ap = argparse.ArgumentParser()
ap.add_argument("--form", choices=["log", "stress"], default="log")
ap.add_argument("--mesh", choices=["default", "coarse"], default="default")
ap.add_argument("--de", type=float, default=1.0)
ap.add_argument("--gamma", type=float, default=0.05)
ap.add_argument("--dt", type=float, default=0.1, help="largest step; the others are dt/2, dt/4")
ap.add_argument("--t-end", type=float, default=4.0)
args = ap.parse_args()

scene = load_scene("helix-newtonian")
if args.mesh == "coarse":
    scene = scene.with_updates(geometry={"filament_radius": 0.2, "lateral_size": 6.0},
                               mesh={"h_body": 0.1, "h_far": 1.0})
KEYS = ("N_over_N0", "U_over_U0")

runs = []
for k in range(3):
    dt = args.dt / 2**k
    sc = scene.with_updates(polymer={"model": "oldroyd-b", "De": args.de, "gamma": args.gamma,
                                     "log_conformation": args.form == "log"},
                            time={"dt": dt, "t_end": args.t_end})
    r = run(sc)
    s = r.series
    runs.append({"dt": dt, "t": np.asarray(s["t"]), **{q: np.asarray(s[q]) for q in KEYS},
                 "seconds": r.timings["time_loop"], "min_eig": float(np.min(s["min_eigenvalue"]))})
    print(f"dt = {dt:<7g} N/N0 = {s['N_over_N0'][-1]:.6f}  U/U0 = {s['U_over_U0'][-1]:.6f}  "
          f"min eig {runs[-1]['min_eig']:.3f}  ({runs[-1]['seconds']:.0f} s)", flush=True)

# Analysis: final values, transients on the coarse run's times, order, Richardson limit
report = {"args": vars(args), "dt": [r["dt"] for r in runs]}
for q in KEYS:
    v = [r[q][-1] for r in runs]
    d1, d2 = v[0] - v[1], v[1] - v[2]
    p = math.log2(abs(d1 / d2)) if d2 != 0 and d1 != 0 else float("nan")
    limit = v[2] - d2 / (2**p - 1) if np.isfinite(p) and p > 0 else float("nan")
    err = [abs(x - limit) for x in v]
    t0 = runs[0]["t"]
    trans = [float(np.max(np.abs(np.interp(t0, r["t"], r[q]) - runs[0][q]))) for r in runs[1:]]
    dt_1e3 = runs[2]["dt"] * (1e-3 / err[2]) ** (1 / p) if np.isfinite(p) and p > 0 and err[2] > 0 else float("nan")
    report[q] = {"final": v, "observed_order": p, "limit": limit, "error": err,
                 "max_transient_difference_to_dt": trans, "dt_for_1e-3": dt_1e3}
    print(f"{q}: final {', '.join(f'{x:.6f}' for x in v)}; order {p:.2f}; dt→0 {limit:.6f}; "
          f"errors {', '.join(f'{e:.1e}' for e in err)}; transient max |Δ| vs dt {trans[0]:.1e}, {trans[1]:.1e}; "
          f"dt for 1e-3: {dt_1e3:.3g}")
print(json.dumps(report, default=float))

# Checks
expected = 1.0 if args.form == "log" else 2.0
for q in KEYS:
    assert abs(report[q]["observed_order"] - expected) < 0.5, (q, report[q]["observed_order"])
    assert report[q]["error"][2] < 1e-3, (q, report[q]["error"])
print("checks passed")

"""The swimming sheet in an Oldroyd-B fluid against Lauga's small-amplitude law (paper Fig. 3a, b).

Lauga (2007): U/U_N = (1 + De² η_s/η)/(1 + De²) at O(ε²), ε = b k, for any kinematics.  The
sheet scene (transverse kinematics, thickness 0.02π, walls at ±2π) is run from rest for each De,
with the stress form (BDF2) and the log-conformation form (first order); U_N is the same mesh's
Newtonian speed, so the ratio carries no mesh or wall error of U_N itself.  A second sweep over
the amplitude at De = 1 shows the O(ε²) departure from the law.

    python studies/sheet_oldroyd.py [--de 0.25 0.5 1 2 4] [--amplitudes 0.05 0.1 0.2] [--out DIR]

γ = 1 (the reference study's sheet), dt = 0.05, t_end = max(8, 8 De) (the speed is steady to
1e-4 after ~6 λ, measured at De = 1).  About 2 minutes per run on 2 cores.

Checks: at ε = 0.1 the stress form is within 1 % of Lauga's law (ε² = 1 % is the size of the
neglected terms) and the log form within 2.5 % (its first-order splitting error at dt = 0.05,
measured: +0.09 % at De 0.25 up to +2.0 % at De 2, against +0.04 % to +0.6 % for the stress form);
the stress form's departure |U/U_N − law| grows with ε.

Measured (dt 0.05, h_body 0.04): U/U_N stress / log / law = 0.97101 / 0.97151 / 0.97059 (De 0.25),
0.90138 / 0.90360 / 0.9 (0.5), 0.75120 / 0.75768 / 0.75 (1), 0.60369 / 0.61181 / 0.6 (2),
0.53269 / 0.53856 / 0.52941 (4).
"""

import argparse
import json
from pathlib import Path

import numpy as np

from fem_flag import run
from fem_flag.errors import PolymerBlowUp
from fem_flag.scene import load_scene

ap = argparse.ArgumentParser()
ap.add_argument("--de", type=float, nargs="+", default=[0.25, 0.5, 1.0, 2.0, 4.0])
ap.add_argument("--amplitudes", type=float, nargs="+", default=[0.05, 0.1, 0.2])
ap.add_argument("--gamma", type=float, default=1.0)
ap.add_argument("--dt", type=float, default=0.05)
ap.add_argument("--out", type=Path, default=None)
args = ap.parse_args()

base = load_scene("sheet-oldroyd")


def one(De: float, amplitude: float, log: bool) -> dict:
    sc = base.with_updates(geometry={"amplitude": amplitude},
                           polymer={"model": "oldroyd-b", "De": De, "gamma": args.gamma, "log_conformation": log},
                           time={"dt": args.dt, "t_end": max(8.0, 8.0 * De)})
    try:
        r = run(sc)
    except PolymerBlowUp as e:
        return {"De": De, "amplitude": amplitude, "log": log, "breakdown": e.reason}
    o = r.observables
    return {"De": De, "amplitude": amplitude, "log": log, "U_N": o["U_N"], "U_over_U_N": o["U_over_U_N"],
            "lauga": o["lauga_ratio"], "min_eig": o["min_conformation_eigenvalue"], "seconds": r.timings["time_loop"],
            "transient": {"t": np.asarray(r.series["t"]).tolist(), "U_over_U_N": np.asarray(r.series["U_over_U_N"]).tolist()}}


rows = [one(De, 0.1, log) for De in args.de for log in (False, True)]
rows += [one(1.0, b, False) for b in args.amplitudes if b != 0.1]  # the stress form: second order in dt

print(f"{'De':>5} {'bk':>5} {'form':>6} {'U/U_N':>9} {'Lauga':>8} {'diff':>9} {'min eig':>8}")
for r in rows:
    form = "log" if r["log"] else "stress"
    if "breakdown" in r:
        print(f"{r['De']:>5g} {r['amplitude']:>5g} {form:>6}  breakdown: {r['breakdown']}")
        continue
    print(f"{r['De']:>5g} {r['amplitude']:>5g} {form:>6} {r['U_over_U_N']:>9.5f} {r['lauga']:>8.5f} "
          f"{r['U_over_U_N'] - r['lauga']:>+9.5f} {r['min_eig']:>8.3f}")

if args.out is not None:
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sheet_oldroyd.json").write_text(json.dumps({"args": vars(args), "rows": rows}, default=str))

# Checks
for r in rows:
    if "breakdown" not in r and r["amplitude"] == 0.1:
        assert abs(r["U_over_U_N"] / r["lauga"] - 1) < (0.025 if r["log"] else 0.01), r
amp = sorted((r["amplitude"], abs(r["U_over_U_N"] - r["lauga"])) for r in rows
             if r["De"] == 1.0 and not r["log"] and "breakdown" not in r)
assert all(a[1] < b[1] for a, b in zip(amp, amp[1:])), amp
print("checks passed")

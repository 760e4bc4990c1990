"""Wall time and error bars of one quotable coupled helix point, for this checkout and an older one
(not a test; a full run is long: ~15–30 min per version on 2 quiet cores at the defaults).

    python benchmarks/coupled_point.py [--old PATH] [--dumbbells 2e5] [--dt 0.02] [--t-end 20]
                                       [--threads 2] [--mesh default|coarse] [--no-twins]
                                       [--interior-growth G]

The point: default helix mesh (scene ``helix-newtonian``), Hookean dumbbells, De 1, Gd 0.55,
γ 0.05, self-exclusion and (unless ``--no-twins``) the control-variate twins on, seed 1.  Each version runs the scene
through the public API (``fem_flag.run``) in a fresh process importing its own fem_flag; printed
per version: wall time, and for U/U0 and N/N0 (raw and twin-corrected) over the second half of
the run the mean, the standard error (autocorrelation time, :func:`fem_flag.stats.quasi_steady`),
n_eff, and whether the point is quotable by the performance target: n_eff ≥ 30 for each and the
standard error of N/N0 − 1 at most 2 % of its value.  Versions run one after the other (a shared
machine makes the wall times of each contended; their ratio is printed).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import checkout  # benchmarks/checkout.py: the worker in a checkout's own process

ROOT = Path(__file__).resolve().parent.parent

WORKER = r"""
import json, sys, time
import numba
N, dt, t_end, threads, mesh = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
twins, g_in = sys.argv[6] == "1", float(sys.argv[7])
numba.set_num_threads(threads)
import numpy as np
import fem_flag
from fem_flag import run
from fem_flag.scene import load_scene, scene_from_dict
from fem_flag.stats import quasi_steady

poly = {"model": "hookean", "De": 1.0, "Gd": 0.55, "gamma": 0.05, "dumbbells": int(N), "seed": 1,
        "control_variate": twins}
if mesh == "coarse":
    scene = scene_from_dict({"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
                             "mesh": {"h_body": 0.1, "h_far": 1.0}, "polymer": poly,
                             "time": {"dt": dt, "t_end": t_end}})
else:
    scene = load_scene("helix-newtonian").with_updates(polymer=poly, time={"dt": dt, "t_end": t_end})
    if g_in:  # mesh.interior_growth (absent from older checkouts: only pass it when set)
        scene = scene.with_updates(mesh={"interior_growth": g_in})
t0 = time.perf_counter()
res = run(scene)
wall = time.perf_counter() - t0
qs = quasi_steady({k: np.asarray(v, dtype=float) for k, v in res.series.items()})
keys = [k for k in ("U_over_U0", "N_over_N0", "U_cv_over_U0", "N_cv_over_N0") if k in qs]
print("@@" + json.dumps({"fem_flag": fem_flag.__file__, "wall": wall,
                         "stats": {k: {m: qs[k][m] for m in ("mean", "se", "n_eff")} for k in keys}}))
"""


def run_worker(root: Path, a) -> dict:
    return checkout.run_worker(root, WORKER, str(a.dumbbells), str(a.dt), str(a.t_end), str(a.threads), a.mesh,
                               "0" if a.no_twins else "1", str(a.interior_growth))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--old", type=Path, default=None)
    ap.add_argument("--dumbbells", type=float, default=2e5)
    ap.add_argument("--dt", type=float, default=0.02)
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--mesh", choices=["default", "coarse"], default="default")
    ap.add_argument("--no-twins", action="store_true", help="without the control-variate twins (one load fewer)")
    ap.add_argument("--interior-growth", type=float, default=0.0, help="mesh.interior_growth of the helix mesh (0: as today)")
    a = ap.parse_args()
    versions = {"new": ROOT} | ({"old": a.old.resolve()} if a.old else {})
    res = {}
    for name, root in versions.items():
        t0 = time.perf_counter()
        res[name] = run_worker(root, a)
        print(f"{name}: done in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    print(f"\n{a.mesh} helix mesh, Hookean De 1, Gd 0.55, gamma 0.05, {a.dumbbells:.0e} dumbbells, dt {a.dt}, "
          f"t_end {a.t_end}, twins {'off' if a.no_twins else 'on'}, interior growth {a.interior_growth}, {a.threads} threads")
    for name, r in res.items():
        print(f"{name}: wall {r['wall']:.0f} s")
        for k, s in r["stats"].items():
            se = s["se"]
            line = f"  {k:>14} = {s['mean']:.5f} ± {se:.5f}" if se is not None else f"  {k:>14} = {s['mean']:.5f} ± n/a"
            print(f"{line}  n_eff {s['n_eff']:.1f}")
        n = r["stats"].get("N_over_N0")
        ok = all(s["n_eff"] >= 30 for s in r["stats"].values()) and n is not None and n["se"] is not None \
            and n["se"] <= 0.02 * abs(n["mean"] - 1.0)
        print(f"  quotable (n_eff >= 30 each, se(N/N0 - 1) <= 2 % of it): {ok}")
    if "old" in res:
        print(f"wall-time ratio new/old: {res['new']['wall'] / res['old']['wall']:.2f}")


if __name__ == "__main__":
    main()

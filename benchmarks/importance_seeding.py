"""Would importance-sampled seeding near the filament pay?  The variance it could remove, predicted
from a coupled state (not a test; ~4 min on 2 cores).

    python benchmarks/importance_seeding.py [--dumbbells 20000] [--t-end 3] [--mesh-cache DIR]

Why a prediction is enough.  The torque is linear in the spread load, and the saddle operator is
symmetric, so the polymer part of the torque is exactly (discrete reciprocity) a sum over the
dumbbells of c_i = w H s Q_i·(û(x₂ᵢ) − û(x₁ᵢ)), û the Newtonian held-rotation field of the same
mesh.  (So a "reciprocal-theorem" estimator that integrates the polymer stress against û *is* the
current penalty-force torque: it cannot lower the variance.)  For independent dumbbells the
variance of the estimate is Σ var(c_i).  Seeding with a density ρ(x) ∝ the rms of c at the
dumbbell's distance d from the centreline, and weights ∝ 1/ρ, is the variance-optimal importance
sampling (minimises ∫ E[c²]/ρ); its variance over the uniform seeding's is

    (Σ_b p_b r_b)² / Σ_b p_b r_b²,   p_b the uniform fraction and r_b the rms of c in distance bin b,

an upper bound on what any seeding by distance can gain (dumbbells hardly move radially over a
run: centre-of-mass diffusion is slow).  Printed: the table per bin and that factor.  The state:
a short coupled run on the coarse helix (r_f 0.2, lateral 6, h_body 0.1; Hookean De 1, Gd 0.55,
γ 0.05, dt 0.02, seed 1), its final checkpoint.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import h5py
import numpy as np

from fem_flag.fem.points import PointEvaluator
from fem_flag.mesh.surface import helix_closest
from fem_flag.runner import run
from fem_flag.scene import scene_from_dict

EDGES = (0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0)  # distance bins from the centreline (1/k)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dumbbells", type=int, default=20000)
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--mesh-cache", type=Path, default=None)
    a = ap.parse_args()
    base = {"name": "importance-probe", "geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
            "mesh": {"h_body": 0.1, "h_far": 1.0}}
    poly = {"model": "hookean", "De": 1.0, "Gd": 0.55, "gamma": 0.05, "dumbbells": a.dumbbells, "seed": 1,
            "checkpoint_every": 10**6}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        coupled = scene_from_dict(base | {"polymer": poly, "time": {"dt": 0.02, "t_end": a.t_end}})
        run(coupled, out=out, cache_dir=a.mesh_cache)
        with h5py.File(out / "checkpoint.h5") as f:
            rc, Q = f["state/rc"][:], f["state/Q"][:]
    newt = run(scene_from_dict(base | {"polymer": {"model": "none"}}), cache_dir=a.mesh_cache)
    bm, u = newt.body_mesh, newt.fields["u"]
    s = coupled.polymer.Gd / math.sqrt(3.0)
    ev = PointEvaluator(bm.mesh, period=bm.period)
    du = np.asarray(ev.evaluate(u, ev.locate(rc + 0.5 * s * Q))) - np.asarray(ev.evaluate(u, ev.locate(rc - 0.5 * s * Q)))
    du = du if du.shape == Q.shape else du.T
    c = s * np.einsum("ij,ij->i", Q, du)  # c_i / (w H): the dumbbell's share of the torque
    g = coupled.geometry
    dist = np.linalg.norm(rc.T - helix_closest(rc.T, math.cos(g.phi), math.sin(g.phi)), axis=0)
    b = np.digitize(dist, EDGES)
    p = np.array([np.mean(b == k) for k in range(len(EDGES) + 1)])
    r = np.array([np.sqrt(np.mean(c[b == k] ** 2)) if np.any(b == k) else 0.0 for k in range(len(EDGES) + 1)])
    m = np.array([np.mean(c[b == k]) if np.any(b == k) else 0.0 for k in range(len(EDGES) + 1)])
    print(f"t = {a.t_end}, {a.dumbbells} dumbbells; bins of the distance d from the centreline (r_f = 0.2)")
    print("| d (1/k) | fraction of dumbbells | share of Σ c² | rms c | mean c |")
    print("|---|---|---|---|---|")
    tot = np.sum(c**2)
    for k in range(1, len(EDGES)):
        if p[k] > 0:
            share = np.sum(c[b == k] ** 2) / tot
            print(f"| {EDGES[k - 1]}–{EDGES[k]} | {p[k]:.3f} | {share:.3f} | {r[k]:.3e} | {m[k]:.3e} |")
    print(f"variance with the optimal seeding by distance / uniform: {np.sum(p * r) ** 2 / np.sum(p * r**2):.3f}")


if __name__ == "__main__":
    main()

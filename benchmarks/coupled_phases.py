"""Where the time of a coupled dumbbell step goes, per phase, for this checkout and an older one
measured in the same run (not a test).

    python benchmarks/coupled_phases.py --old PATH [--mesh coarse|default] [--dumbbells 2e5]
                                        [--steps 3] [--rounds 2] [--threads 2]

The coupled helix point of the reference study's sweeps — Hookean, De 1, Gd 0.55, γ 0.05,
dt 0.02, self-exclusion and the control-variate twins on — on the coarse regression helix
(filament radius 0.2, box 6, h_body 0.1, h_far 1.0) or the default helix mesh (scene
``helix-newtonian``).  Each code version runs in a fresh process importing its own fem_flag
(``--old``: e.g. ``git worktree add <path> <revision>``); versions alternate ``--rounds`` times
and the medians per phase are printed with the ratio new/old.  One warm-up step (JIT, cold
locate) precedes ``--steps`` timed steps.

Phases: the engine's own ``timings`` per step.  This checkout: ``locate`` (both passes, twins
included), ``evaluate_integrate`` (the fused P2 evaluation + counter-based noise + predictor
kernel), ``spring_spread``, ``boundary``, ``control_variate`` (the twins' step), ``solve`` (one
multi-right-hand-side back-solve) and ``observe``.  The older code timed the load pass's locate
inside ``spring_spread`` and the twins' locate + spread inside both ``spring_spread`` and
``control_variate``, and drew the noise (numpy, one thread) outside any timer: the worker times
that draw through a proxy of the generator (``noise``), and ``other`` is the step's wall time
less all of them (negative when phases are counted twice).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import checkout  # benchmarks/checkout.py: the worker in a checkout's own process

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

WORKER = r"""
import json, sys, time
import numba, numpy as np
mesh, N, steps, threads = sys.argv[1], int(float(sys.argv[2])), int(sys.argv[3]), int(sys.argv[4])
numba.set_num_threads(threads)
import fem_flag
from fem_flag.cases import coupled_setup
from fem_flag.polymer.engine import CoupledEngine
from fem_flag.polymer.params import PolymerParams
from fem_flag.scene import load_scene, scene_from_dict

if mesh == "coarse":
    scene = scene_from_dict({"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
                             "mesh": {"h_body": 0.1, "h_far": 1.0}})
else:
    scene = load_scene("helix-newtonian")
setup = coupled_setup(scene)

class Timed:
    # the generator, with its standard_normal calls timed (the old engine's noise draw)
    def __init__(self, g):
        self.g, self.t = g, 0.0
    def standard_normal(self, *a, **k):
        t0 = time.perf_counter(); r = self.g.standard_normal(*a, **k); self.t += time.perf_counter() - t0
        return r
    def __getattr__(self, name):
        return getattr(self.g, name)

p = PolymerParams(model="hookean", De=1.0, Gd=0.55, gamma=0.05, dumbbells=N, seed=0, dt=0.02, t_end=1.0,
                  control_variate=True)
eng = CoupledEngine(setup, p)
rng = Timed(np.random.Generator(np.random.PCG64(0)))
st = eng.initial_state(rng.g)
eng.step(st, rng)
for k in eng.timings:
    eng.timings[k] = 0.0
rng.t = 0.0
t0 = time.perf_counter()
for _ in range(steps):
    eng.step(st, rng)
wall = (time.perf_counter() - t0) / steps
ph = {k: v / steps for k, v in eng.timings.items()}
ph["noise"] = rng.t / steps
ph["other"] = wall - sum(ph.values())
ph["step"] = wall
print("@@" + json.dumps({"fem_flag": fem_flag.__file__, "phases": ph, "cells": setup.info.get("cells"),
                         "dofs": setup.info.get("velocity_dofs")}))
"""

ORDER = ["locate", "evaluate", "evaluate_integrate", "integrate", "noise", "spring_spread", "boundary",
         "control_variate", "solve", "observe", "other", "step"]


def run_worker(root: Path, mesh: str, n: float, steps: int, threads: int) -> dict:
    return checkout.run_worker(root, WORKER, mesh, str(n), str(steps), str(threads))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--mesh", choices=["coarse", "default"], default="coarse")
    ap.add_argument("--dumbbells", type=float, default=2e5)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    versions = {"new": ROOT, "old": a.old.resolve()}
    runs: dict[str, list] = {k: [] for k in versions}
    info = None
    for r in range(a.rounds):
        for name, root in (versions.items() if r % 2 == 0 else reversed(versions.items())):
            out = run_worker(root, a.mesh, a.dumbbells, a.steps, a.threads)
            runs[name].append(out["phases"])
            info = (out["cells"], out["dofs"])
            print(f"round {r + 1}: {name} done", file=sys.stderr, flush=True)
    med = {n: {k: float(np.median([ph.get(k, 0.0) for ph in runs[n]])) for k in ORDER} for n in versions}
    print(f"\n{a.mesh} helix mesh ({info[0]} cells, {info[1]} velocity dofs), {a.dumbbells:.0e} dumbbells, "
          f"Hookean De 1, twins on, {a.threads} threads; seconds per step (median of {a.rounds} runs x {a.steps} steps)")
    print(f"{'phase':>20} {'old':>9} {'new':>9} {'new/old':>8}")
    for k in ORDER:
        o, n = med["old"][k], med["new"][k]
        if o == 0.0 and n == 0.0:
            continue
        ratio = f"{n / o:8.2f}" if o > 0 and n > 0 else f"{'-':>8}"
        print(f"{k:>20} {o:9.3f} {n:9.3f} {ratio}")


if __name__ == "__main__":
    main()

"""Bead-step throughput of the coupled dumbbell engine on the default helix mesh, against an older
checkout of the code in the same run, and against the machine's memory bandwidth (not a test).

    python benchmarks/bd_kernels.py [--sizes 1e6] [--threads 2] [--old PATH] [--rounds 2]
                                    [--iterations 1] [--control-variate]

Per size N and code version (this checkout; ``--old``: another checkout, e.g. a ``git worktree``
of an earlier revision, run with its own fem_flag in a subprocess): one warm-up step, then 3 timed
steps of ``CoupledEngine.step`` (Hookean, De 1, Gd 0.55, self-exclusion).  The particle part of a
step (locate + P2 evaluation at 2N beads + noise + spring forces + integrate + boundaries + spread
onto the P2 load) is the step time less the back-solves and the observables; bead-steps/s = 2N /
that time (median).  Bytes per dumbbell: the state arrays plus the peak of numpy's traced
allocations during one step (tracemalloc), divided by N.  New and old alternate ``--rounds``
times (each a fresh process: mesh from the cache, factorisation), and the ratio new/old of the
medians is printed.

Memory-bandwidth limit: a numba STREAM triad ``a = b + s c`` over 3 × 8e7 B arrays on the same
threads gives the sustainable bandwidth BW (24 B moved per element).  A step must at least read
and write each dumbbell's state once — mid-point, connector (2 × 24 B) and the two bead cells
(2 × 8 B): 128 B per dumbbell, 64 B per bead-step — so the bandwidth limit is BW / 64 bead-steps/s,
and the printed fraction is (bead-steps/s) / (BW / 64).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import checkout  # benchmarks/checkout.py: the worker in a checkout's own process

import numba
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MIN_BYTES_PER_BEAD_STEP = 64.0

WORKER = r"""
import json, sys, time, tracemalloc
import numba, numpy as np
sizes, threads, iterations, cv = json.loads(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
numba.set_num_threads(threads)
import fem_flag
from fem_flag.cases import coupled_setup
from fem_flag.polymer.engine import CoupledEngine
from fem_flag.polymer.params import PolymerParams
from fem_flag.scene import load_scene

setup = coupled_setup(load_scene("helix-newtonian"))
rows = []
for N in sizes:
    p = PolymerParams(model="hookean", De=1.0, Gd=0.55, gamma=0.05, dumbbells=int(N), seed=0, dt=0.01,
                      t_end=0.05, iterations=iterations, control_variate=cv)
    eng = CoupledEngine(setup, p)
    rng = np.random.Generator(np.random.PCG64(0))
    st = eng.initial_state(rng)
    eng.step(st, rng)  # warm-up: JIT, first cold locate
    parts, fulls = [], []
    start = dict(eng.timings)
    for _ in range(3):
        before = dict(eng.timings)
        t0 = time.perf_counter()
        eng.step(st, rng)
        full = time.perf_counter() - t0
        solve = (eng.timings["solve"] - before["solve"]) + (eng.timings["observe"] - before["observe"])
        parts.append(full - solve)
        fulls.append(full)
    phases = {k: (v - start[k]) / 3 for k, v in eng.timings.items()}
    state_bytes = sum(a.nbytes for a in (st.rc, st.Q, st.cells, st.rc_eq, st.Q_eq, st.cells_eq) if a is not None)
    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    eng.step(st, rng)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    tp = float(np.median(parts))
    rows.append({"N": int(N), "particle_step_s": tp, "bead_steps_per_s": 2 * N / tp,
                 "bytes_per_dumbbell": (state_bytes + peak) / N, "state_bytes_per_dumbbell": state_bytes / N,
                 "full_step_s": float(np.median(fulls)), "phases": phases})
    del eng, st
print("@@" + json.dumps({"fem_flag": fem_flag.__file__, "rows": rows}))
"""


@numba.njit(parallel=True, cache=False)
def _triad(a, b, c, s):
    for i in numba.prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


def stream_bandwidth(threads: int, n: int = 10_000_000, reps: int = 10) -> float:
    """Sustained bytes/s of the STREAM triad on ``threads`` numba threads (best of ``reps``)."""
    numba.set_num_threads(threads)
    a, b, c = np.zeros(n), np.ones(n), np.full(n, 2.0)
    _triad(a, b, c, 3.0)
    best = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        _triad(a, b, c, 3.0)
        best = min(best, time.perf_counter() - t0)
    return 24.0 * n / best


def run_worker(root: Path, sizes, threads: int, iterations: int, cv: bool) -> dict:
    """The worker in a fresh process importing the fem_flag of checkout ``root``."""
    return checkout.run_worker(root, WORKER, json.dumps(sizes), str(threads), str(iterations), "1" if cv else "0")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e6])
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    ap.add_argument("--old", type=Path, default=None, help="another checkout to compare with")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--iterations", type=int, default=1)
    ap.add_argument("--control-variate", action="store_true")
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes]
    versions = {"new": ROOT} | ({"old": a.old.resolve()} if a.old else {})
    runs: dict[str, list] = {k: [] for k in versions}
    bw = [stream_bandwidth(a.threads)]
    for r in range(a.rounds):
        for name, root in (versions.items() if r % 2 == 0 else reversed(versions.items())):
            runs[name].append(run_worker(root, sizes, a.threads, a.iterations, a.control_variate)["rows"])
            print(f"round {r + 1}: {name} done", file=sys.stderr, flush=True)
        bw.append(stream_bandwidth(a.threads))
    BW = float(np.median(bw))
    limit = BW / MIN_BYTES_PER_BEAD_STEP
    print(f"\nnumba threads: {a.threads}; STREAM triad bandwidth {BW / 1e9:.2f} GB/s (median of {len(bw)}, "
          f"spread {min(bw) / 1e9:.2f}-{max(bw) / 1e9:.2f}); limit at {MIN_BYTES_PER_BEAD_STEP:.0f} B per "
          f"bead-step: {limit:.3e} bead-steps/s")
    print(f"{'code':>5} {'N':>8} {'particle step [s]':>18} {'bead-steps/s':>13} {'of limit':>9} {'B/dumbbell':>11} "
          f"{'(state)':>8} {'full step [s]':>14}")
    med = {}
    for name in versions:
        for i, N in enumerate(sizes):
            rows = [rr[i] for rr in runs[name]]
            m = {k: float(np.median([x[k] for x in rows])) for k in rows[0] if k not in ("N", "phases")}
            m["phases"] = {k: float(np.median([x["phases"][k] for x in rows])) for k in rows[0]["phases"]}
            med[name, N] = m
            print(f"{name:>5} {N:>8.0e} {m['particle_step_s']:>18.3f} {m['bead_steps_per_s']:>13.3e} "
                  f"{m['bead_steps_per_s'] / limit:>9.1%} {m['bytes_per_dumbbell']:>11.0f} "
                  f"{m['state_bytes_per_dumbbell']:>8.0f} {m['full_step_s']:>14.3f}")
    print("phases [s per step] (the older code timed the load pass's locate inside spring_spread and drew "
          "the noise outside any timer):")
    for (name, N), m in med.items():
        print(f"  {name} {N:.0e}: " + ", ".join(f"{k} {v:.3f}" for k, v in m["phases"].items()))
    if a.old:
        for N in sizes:
            n, o = med["new", N], med["old", N]
            print(f"ratio new/old at N = {N:.0e}: bead-steps/s {n['bead_steps_per_s'] / o['bead_steps_per_s']:.2f}, "
                  f"bytes/dumbbell {n['bytes_per_dumbbell'] / o['bytes_per_dumbbell']:.2f}, "
                  f"full step {n['full_step_s'] / o['full_step_s']:.2f}")


if __name__ == "__main__":
    main()

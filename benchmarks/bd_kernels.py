"""Bead-step throughput of the coupled dumbbell engine on the default helix mesh (not a test).

    python benchmarks/bd_kernels.py [--sizes 1e5 1e6 4e6] [--probes 2000] [--threads 2] [--iterations 1]

Per size N: one warm-up step, then 3 timed steps of the engine (``CoupledEngine.step``, Hookean;
with iterations = 1 each block of ``BLOCK`` dumbbells is finished before the next is read, so the
work memory is one block's; iterations > 1 keeps every block's noise and iterate between the
passes and adds one re-solve per extra iteration, which counts as solve time below).  The particle part of a step (locate with warm start + P2
evaluation at 2N beads + spring forces + integrate + boundaries + spread onto the P2 load) is the
step time less the Stokes back-solve and the observables; bead-steps/s = 2N / that time (median).
Bytes per dumbbell are measured: the state arrays plus the peak of numpy's traced allocations
during one step (tracemalloc), divided by N.  The N = 1e6 row also gives the full coupled step.
For the ratio: a few thousand points through scikit-fem's ``Basis.probes``.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numba
import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e5, 1e6, 4e6])
    ap.add_argument("--probes", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    ap.add_argument("--scene", default="helix-newtonian")
    ap.add_argument("--iterations", type=int, default=1)
    a = ap.parse_args()
    numba.set_num_threads(a.threads)

    from skfem import Basis, ElementTetP2

    from fem_flag.cases import coupled_setup
    from fem_flag.polymer.engine import CoupledEngine
    from fem_flag.polymer.params import PolymerParams
    from fem_flag.scene import load_scene

    t0 = time.perf_counter()
    setup = coupled_setup(load_scene(a.scene))
    print(f"setup {time.perf_counter() - t0:.1f} s: {setup.info['cells']} cells, "
          f"{setup.info['velocity_dofs']} velocity dofs, solver {setup.info['solver']}")
    pr = setup.problem
    u = pr.expand(setup.solver.solve(pr.rhs(body_velocity=setup.body_velocity)))[0]
    rows = []
    for N in [int(s) for s in a.sizes]:
        p = PolymerParams(model="hookean", De=1.0, Gd=0.55, gamma=0.05, dumbbells=N, seed=0, dt=0.01,
                          t_end=0.05, iterations=a.iterations)
        eng = CoupledEngine(setup, p)
        rng = np.random.Generator(np.random.PCG64(0))
        st = eng.initial_state(rng)
        eng.step(st, rng)  # warm-up: JIT, first cold locate
        parts, fulls = [], []
        for _ in range(3):
            before = dict(eng.timings)
            t0 = time.perf_counter()
            eng.step(st, rng)
            full = time.perf_counter() - t0
            solve = (eng.timings["solve"] - before["solve"]) + (eng.timings["observe"] - before["observe"])
            parts.append(full - solve)
            fulls.append(full)
        state_bytes = st.rc.nbytes + st.Q.nbytes + st.cells.nbytes
        tracemalloc.start()
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        eng.step(st, rng)
        peak = tracemalloc.get_traced_memory()[1] - base
        tracemalloc.stop()
        tp = float(np.median(parts))
        rows.append({"N": N, "particle_step_s": tp, "bead_steps_per_s": 2 * N / tp,
                     "bytes_per_dumbbell": (state_bytes + peak) / N, "state_bytes_per_dumbbell": state_bytes / N,
                     "full_step_s": float(np.median(fulls))})
        del eng, st

    # skfem probes for the ratio
    basis = Basis(setup.evaluator.mesh, ElementTetP2())
    rng = np.random.Generator(np.random.PCG64(1))
    x = setup.sample(a.probes, rng)
    t0 = time.perf_counter()
    P = basis.probes(x.T)
    _ = P @ u[0]
    t_probe = time.perf_counter() - t0
    t0 = time.perf_counter()
    loc = setup.evaluator.locate(x)
    setup.evaluator.evaluate(u, located=loc, basis_kind="P2")
    t_ours = time.perf_counter() - t0

    print(f"\nnumba threads: {numba.get_num_threads()}")
    print(f"{'N':>10} {'particle step [s]':>18} {'bead-steps/s':>14} {'B/dumbbell':>11} {'(state)':>8} "
          f"{'full step [s]':>14}")
    for r in rows:
        print(f"{r['N']:>10.0e} {r['particle_step_s']:>18.3f} {r['bead_steps_per_s']:>14.3e} "
              f"{r['bytes_per_dumbbell']:>11.0f} {r['state_bytes_per_dumbbell']:>8.0f} {r['full_step_s']:>14.3f}")
    print(f"\nskfem Basis.probes: {a.probes} points in {t_probe:.2f} s ({1e3 * t_probe / a.probes:.3f} ms/point); "
          f"PointEvaluator cold locate+evaluate: {t_ours:.4f} s; ratio {t_probe / max(t_ours, 1e-12):.0f}×")


if __name__ == "__main__":
    main()

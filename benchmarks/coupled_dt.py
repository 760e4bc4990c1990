"""Time-step dependence of a coupled helix point, Euler against the predictor–corrector (not a test;
~5 min for the six runs on 2 cores).

    python benchmarks/coupled_dt.py [--dts 0.04 0.02 0.01] [--dumbbells 20000] [--t-end 4]

Coarse helix (r_f 0.2, lateral 6, h_body 0.1, h_far 1), Hookean De 1, Gd 0.55, γ 0.05, seed 1,
``polymer.iterations`` 1 (Euler–Maruyama) and 2 (predictor–corrector, the flow re-evaluated at the
predicted beads).  The noise is counter-based (Philox keyed by seed, dumbbell and step), so at equal
dt both schemes see the same random numbers and their difference has almost none of the runs'
statistical error (common random numbers): its decrease with dt is the order of Euler's weak error
against the corrector's.  Runs at different dt draw different numbers, so each mean carries its
own error bar (printed, from the autocorrelation time over the second half of the run).
"""

from __future__ import annotations

import argparse

import numpy as np

from fem_flag.runner import run
from fem_flag.scene import scene_from_dict
from fem_flag.stats import quasi_steady


def point(iterations: int, dt: float, dumbbells: int, t_end: float) -> dict:
    """Quasi-steady N/N0 and U/U0 (mean, se, n_eff) of one run."""
    sc = scene_from_dict({"name": "dt-order", "geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
                          "mesh": {"h_body": 0.1, "h_far": 1.0},
                          "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.55, "gamma": 0.05, "dumbbells": dumbbells,
                                      "seed": 1, "iterations": iterations, "checkpoint_every": 10**6},
                          "time": {"dt": dt, "t_end": t_end}})
    qs = quasi_steady({k: np.asarray(v, float) for k, v in run(sc).series.items()})
    return {k: (qs[k]["mean"], qs[k]["se"], qs[k]["n_eff"]) for k in ("N_over_N0", "U_over_U0")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dts", type=float, nargs="+", default=[0.04, 0.02, 0.01])
    ap.add_argument("--dumbbells", type=int, default=20000)
    ap.add_argument("--t-end", type=float, default=4.0)
    a = ap.parse_args()
    print("| dt | N/N0 Euler | N/N0 corrector | corrector − Euler | U/U0 Euler | U/U0 corrector |")
    print("|---|---|---|---|---|---|")
    for dt in a.dts:
        e, c = point(1, dt, a.dumbbells, a.t_end), point(2, dt, a.dumbbells, a.t_end)
        ne, nc, ue, uc = e["N_over_N0"], c["N_over_N0"], e["U_over_U0"], c["U_over_U0"]
        print(f"| {dt} | {ne[0]:.6f} ± {ne[1]:.6f} | {nc[0]:.6f} ± {nc[1]:.6f} | {nc[0] - ne[0]:+.2e} | "
              f"{ue[0]:.5f} ± {ue[1]:.5f} | {uc[0]:.5f} ± {uc[1]:.5f} |", flush=True)


if __name__ == "__main__":
    main()

"""Brownian dynamics against the Oldroyd-B continuum for small dumbbells (paper Fig. 4b, c).

Hookean dumbbells are an Oldroyd-B fluid when they are small compared with the flow's length scale
(Gd → 0).  On one helix mesh, from rest, with the same time step and window, compare U/U0 and
N/N0 of the coupled dumbbells at Gd = 0.0055 (the paper's small-Gd case) with the Oldroyd-B solver
in both its forms: the stress form (τ, BDF2) and the log-conformation form (first order), which
also holds where the stress form loses positive definiteness.

    python studies/bd_vs_oldroyd.py --de 0.1 0.5 1 1.5 2 --t-end 12 --out results/bd_vs_oldroyd   # ~1 h
    python studies/bd_vs_oldroyd.py                     # De 0.5 and 1, t 6: ~5 min per De on 2 cores

Coarse mesh (r_f = 0.2, box 6, h_body = 0.1): all three see the same discrete flow operator, so
the comparison is of the polymer models, not of the mesh.  The continuum fills the box; the
dumbbells are seeded in the largest cylinder it holds (r < 3), so only the box's corners lack
polymer in BD (with the default r < 2.4 BD read N/N0 0.0057 below Oldroyd-B at De = 0.5: the
polymer beyond r = 2.4 carries ~10 % of the polymer torque, by a two-layer Couette estimate).

Output (``--out``): ``bd_vs_oldroyd.json`` (table and full transients U/U0(t), N/N0(t) of the three,
the analogue of the paper's Fig. 4c) and ``transients.png``.

Checks: for De ≤ 1, BD agrees with the continuum within 3 standard errors of BD plus 0.1·γ in U/U0
and N/N0 (the continuum is deterministic; 0.1·γ allows for the polymer-free corners, ~3 % of the
polymer torque, the dumbbells' finite size Gd and the depletion at the wall).  The continuum
reference is the stress form where it holds (on coarse meshes it is the more accurate form:
``oldroyd_cylinder.py --log``), else the log form; where both hold they agree within 0.1·γ (their
discretisations differ at O(h²), the log form's splitting at O(dt)).  Above De = 1 where they part
is reported, not asserted.

Measured (``--de 0.5 1 1.5 2 --t-end 12``, Hookean, 2·10⁴ dumbbells; BD ± standard error):

    De   U/U0 BD          stress   log      N/N0 BD          stress   log
    0.5  0.9930 ± 0.0044  0.9961   0.9977   1.0416 ± 0.0009  1.0446   1.0439
    1    0.9840 ± 0.0012  0.9921   0.9967   1.0380 ± 0.0008  1.0392   1.0376
    1.5  BD stopped at step 599 of 600: 67 connectors longer than the period
    2    0.9316 ± 0.0260  t=1.26   0.9987   1.0169 ± 0.0109  t=1.26   1.0290

At De = 1 the torques agree and BD's speed is 0.8 % below the stress form's (inside the check's
3σ + 0.1γ, barely) and 1.3 % below the log form's, the two continuum forms differing by 0.5 % on
this mesh.  From De = 1.5 on, Hookean dumbbells part from Oldroyd-B in the
strongest way: a few of them stretch without bound (Hookean springs do when the local extension
rate exceeds 1/2λ along their path; the continuum's mean conformation stays finite here), and at
De = 2 U and N follow the continuum until t ≈ 10, then collapse (``transients.png``).
"""

import argparse
import json
from pathlib import Path

import numpy as np

from fem_flag import run
from fem_flag.errors import PolymerBlowUp
from fem_flag.cases import coupled_setup
from fem_flag.runner import simulate_coupled
from fem_flag.polymer.params import PolymerParams
from fem_flag.scene import scene_from_dict

# Parameters
ap = argparse.ArgumentParser()
ap.add_argument("--de", type=float, nargs="+", default=[0.5, 1.0])
ap.add_argument("--dumbbells", type=int, default=20000)
ap.add_argument("--t-end", type=float, default=6.0)
ap.add_argument("--dt", type=float, default=0.02)
ap.add_argument("--gd", type=float, default=0.0055)
ap.add_argument("--gamma", type=float, default=0.05)
ap.add_argument("--seed", type=int, default=3)
ap.add_argument("--model", choices=["hookean", "fene"], default="hookean",
                help="fene with a large b bounds the few dumbbells that Hookean springs let stretch without limit")
ap.add_argument("--b", type=float, default=None, help="FENE b = H Q_m²/k_BT")
ap.add_argument("--out", type=Path, default=None)
args = ap.parse_args()

base = {"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
        "mesh": {"h_body": 0.1, "h_far": 1.0}}
KEYS = ("U_over_U0", "N_over_N0")

# Mesh, problem, solver for the dumbbells (factored once)
region = 0.5 * base["geometry"]["lateral_size"]
setup = coupled_setup(scene_from_dict(base), region_radius=region)


def steps_for(De: float) -> tuple[float, float]:
    """dt ≤ λ/20 and t_end ≤ 12 λ (at least 3).

    At De = 0.1 the coupling with 2·10⁴ dumbbells and self-exclusion blows up (connectors longer
    than the period: step 18 at dt = λ/5, step 362 at dt = λ/20; 8·10⁴ dumbbells or no
    self-exclusion ran the 0.6 tested): a dumbbell alone in a small element near the filament
    spreads a stress ~ (γ/De)(V/N)/V_e, whose flow stretches its neighbours (which, with
    self-exclusion, feel it doubled) faster than they relax.  Such a run is reported, not compared.
    """
    return min(args.dt, De / 20), min(args.t_end, max(3.0, 12 * De))


def continuum(De: float, log: bool) -> dict:
    """One Oldroyd-B run; a breakdown is a result (its time), not an error."""
    dt, t_end = steps_for(De)
    polymer = {"model": "oldroyd-b", "De": De, "gamma": args.gamma, "log_conformation": log}
    try:
        r = run(scene_from_dict({**base, "polymer": polymer, "time": {"dt": dt, "t_end": t_end}}))
    except PolymerBlowUp as e:
        return {"breakdown": e.reason, "step": e.step, "t": e.step * dt}
    o = r.observables
    return {**{k: o[k] for k in KEYS}, "min_conformation_eigenvalue": o["min_conformation_eigenvalue"],
            "transient": {k: np.asarray(r.series[k]).tolist() for k in ("t",) + KEYS}}


# Main loop
rows = []
for De in args.de:
    dt, t_end = steps_for(De)
    p = PolymerParams(model=args.model, De=De, Gd=args.gd, gamma=args.gamma, dumbbells=args.dumbbells,
                      seed=args.seed, dt=dt, t_end=t_end, region_radius=region, b=args.b)
    row = {"De": De, "dt": dt, "t_end": t_end}
    try:
        bd = simulate_coupled(params=p, progress=False, setup=setup)
        row.update({"window": bd.quasi_steady["window"], "BD": {k: bd.quasi_steady[k] for k in KEYS},
                    "BD_transient": {k: np.asarray(bd.series[k]).tolist() for k in ("t",) + KEYS}})
    except PolymerBlowUp as e:  # a result too: reported in the table, no comparison
        row["BD_blowup"] = str(e)
        print(f"De {De}: BD stopped: {e}", flush=True)
    row.update({"OB": continuum(De, log=False), "OB_log": continuum(De, log=True)})
    rows.append(row)
    brief = {k: ({kk: vv for kk, vv in v.items() if kk != "transient"} if isinstance(v, dict) else v)
             for k, v in row.items() if "transient" not in k}
    print(json.dumps(brief, default=str), flush=True)
    if args.out is not None:  # after every De: a long sweep loses nothing if stopped
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bd_vs_oldroyd.json").write_text(json.dumps({"args": vars(args), "rows": rows}, default=str))

# Analysis
print(f"\n{'De':>4} {'U/U0 BD':>17} {'stress':>8} {'log':>8} {'N/N0 BD':>19} {'stress':>8} {'log':>8}")
for r in rows:
    cells = [f"{r['De']:>4}"]
    for k in KEYS:
        if "BD_blowup" in r:
            cells.append(f"{'BD stopped':>17}")
        else:
            b = r["BD"][k]
            cells.append(f"{b['mean']:>8.4f} ± {b['se']:.4f}")
        for form in ("OB", "OB_log"):
            o = r[form]
            cells.append(f"{o[k]:>8.4f}" if k in o else f"{'t=' + format(o['t'], '.3g'):>8}")
    print(" ".join(cells))
print("(stress: t=… is where that form lost positive definiteness)")
for r in rows:
    if "BD_blowup" in r:
        print(f"De {r['De']}: {r['BD_blowup']}")

if args.out is not None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for r, c in zip(rows, plt.cm.viridis(np.linspace(0, 0.9, len(rows)))):
        for ax, k in zip(axes, KEYS):
            if "BD_transient" in r:
                bt = r["BD_transient"]
                ax.plot(bt["t"], bt[k], color=c, lw=0.6, alpha=0.6)
            if "transient" in r["OB_log"]:
                ot = r["OB_log"]["transient"]
                ax.plot(ot["t"], ot[k], color=c, lw=2, label=f"De = {r['De']:g}")
    for ax, k in zip(axes, KEYS):
        ax.set_xlabel("t ω")
        ax.set_ylabel(k.replace("_over_", "/"))
    axes[0].legend(fontsize=8)
    fig.suptitle(f"BD (thin) and Oldroyd-B log-conformation (thick), Gd = {args.gd}, γ = {args.gamma}")
    fig.tight_layout()
    fig.savefig(args.out / "transients.png", dpi=120)

# Checks
tol = 0.1 * args.gamma
for r in rows:
    for k in KEYS:
        if r["De"] <= 1.0 and "BD_blowup" not in r:
            ref = r["OB"] if k in r["OB"] else r["OB_log"]
            d = abs(r["BD"][k]["mean"] - ref[k])
            assert d < 3 * r["BD"][k]["se"] + tol, (r["De"], k, d, r["BD"][k], ref[k])
        if k in r["OB"] and k in r["OB_log"]:
            assert abs(r["OB"][k] - r["OB_log"][k]) < tol, (r["De"], k, r["OB"][k], r["OB_log"][k])
print("checks passed")

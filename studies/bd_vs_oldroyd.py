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

From a test or a notebook: ``main(**SMALL)`` runs the same cells at De = 0.5 only, with 2000
dumbbells to t = 0.75 (about a minute).
"""

# %% [markdown]
# ## Parameters
# Every knob of the study; `main(**overrides)` and the command line override them.
# Lengths in helix radii, times in 1/ω.

# %%
import argparse
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from fem_flag import run
from fem_flag.cases import coupled_setup
from fem_flag.errors import PolymerBlowUp
from fem_flag.polymer.params import PolymerParams
from fem_flag.runner import simulate_coupled
from fem_flag.scene import scene_from_dict
from fem_flag.studies import literate

de = [0.5, 1.0]  # Deborah numbers De = λω [-]
dumbbells = 20000  # simulated dumbbells [-]
t_end = 6.0  # longest run from rest [1/ω] (each run: min(t_end, max(3, 12 De)))
dt = 0.02  # largest time step [1/ω] (each run: min(dt, De/20))
gd = 0.0055  # Gd, dumbbell size to flow length ratio [-] (the paper's small-Gd case)
gamma = 0.05  # polymer viscosity ratio γ = η_p/η_s [-]
seed = 3  # random seed of the Brownian increments [-]
model = "hookean"  # "hookean" or "fene" (a large b bounds the few dumbbells Hookean springs let stretch)
b = None  # FENE b = H Q_m²/k_BT [-]; None: the package default
geometry = {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0}  # the coarse helix [helix radii]
mesh = {"h_body": 0.1, "h_far": 1.0}  # element sizes at the helix and far away [helix radii]
cache_dir = None  # mesh cache directory; None: the package default
out = None  # write bd_vs_oldroyd.json and transients.png into this directory (path), or None
full = True  # run lengths and ensembles at which the 3σ + 0.1γ comparison with BD is meaningful

PARAMETERS = ("de", "dumbbells", "t_end", "dt", "gd", "gamma", "seed", "model", "b", "geometry", "mesh",
              "cache_dir", "out", "full")
# small settings for a quick run (tests): De 0.5 only, 2000 dumbbells to t = 0.75 (dt = λ/20 = 0.025)
SMALL = {"de": [0.5], "dumbbells": 2000, "t_end": 0.75, "full": False}
KEYS = ("U_over_U0", "N_over_N0")


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# For each De, from rest on one helix mesh: quasi-steady U/U0 and N/N0 of the coupled
# dumbbells (BD) and of the Oldroyd-B continuum in its stress and log-conformation forms, with
# the same time step and window.  Reference: the continuum, which the dumbbells must match as
# Gd → 0 (see the docstring for the tolerance).

# %%
def steps_for(p: SimpleNamespace, De: float) -> tuple[float, float]:
    """dt ≤ λ/20 and t_end ≤ 12 λ (at least 3).

    At De = 0.1 the coupling with 2·10⁴ dumbbells and self-exclusion blows up (connectors longer
    than the period: step 18 at dt = λ/5, step 362 at dt = λ/20; 8·10⁴ dumbbells or no
    self-exclusion ran the 0.6 tested): a dumbbell alone in a small element near the filament
    spreads a stress ~ (γ/De)(V/N)/V_e, whose flow stretches its neighbours (which, with
    self-exclusion, feel it doubled) faster than they relax.  Such a run is reported, not compared.
    """
    return min(p.dt, De / 20), min(p.t_end, max(3.0, 12 * De))


def base_scene(p: SimpleNamespace) -> dict:
    return {"geometry": dict(p.geometry), "mesh": dict(p.mesh)}


def continuum(p: SimpleNamespace, De: float, log: bool) -> dict:
    """One Oldroyd-B run; a breakdown is a result (its time), not an error."""
    step, end = steps_for(p, De)
    # the first-order log step, as the measured table above was run (the default is now "strang")
    polymer = {"model": "oldroyd-b", "De": De, "gamma": p.gamma, "log_conformation": log,
               **({"log_splitting": "lie"} if log else {})}
    try:
        r = run(scene_from_dict({**base_scene(p), "polymer": polymer, "time": {"dt": step, "t_end": end}}),
                cache_dir=p.cache_dir)
    except PolymerBlowUp as e:
        return {"breakdown": e.reason, "step": e.step, "t": e.step * step}
    o = r.observables
    return {**{k: o[k] for k in KEYS}, "min_conformation_eigenvalue": o["min_conformation_eigenvalue"],
            "transient": {k: np.asarray(r.series[k]).tolist() for k in ("t",) + KEYS}}


# %% [markdown]
# ## Run
# Mesh, problem, solver for the dumbbells (factored once), then each De: BD and both continuum
# forms; the table; with ``out`` the JSON (after every De) and the transients' figure.

# %%
def run_study(p: SimpleNamespace) -> list[dict]:
    region = 0.5 * p.geometry["lateral_size"]
    setup = coupled_setup(scene_from_dict(base_scene(p)), cache_dir=p.cache_dir, region_radius=region)
    outdir = Path(p.out) if p.out is not None else None
    rows = []
    for De in p.de:
        step, end = steps_for(p, De)
        pp = PolymerParams(model=p.model, De=De, Gd=p.gd, gamma=p.gamma, dumbbells=p.dumbbells,
                           seed=p.seed, dt=step, t_end=end, region_radius=region, b=p.b)
        row = {"De": De, "dt": step, "t_end": end}
        try:
            bd = simulate_coupled(params=pp, progress=False, setup=setup)
            row.update({"window": bd.quasi_steady["window"], "BD": {k: bd.quasi_steady[k] for k in KEYS},
                        "BD_transient": {k: np.asarray(bd.series[k]).tolist() for k in ("t",) + KEYS}})
        except PolymerBlowUp as e:  # a result too: reported in the table, no comparison
            row["BD_blowup"] = str(e)
            print(f"De {De}: BD stopped: {e}", flush=True)
        row.update({"OB": continuum(p, De, log=False), "OB_log": continuum(p, De, log=True)})
        rows.append(row)
        brief = {k: ({kk: vv for kk, vv in v.items() if kk != "transient"} if isinstance(v, dict) else v)
                 for k, v in row.items() if "transient" not in k}
        print(json.dumps(brief, default=str), flush=True)
        if outdir is not None:  # after every De: a long sweep loses nothing if stopped
            outdir.mkdir(parents=True, exist_ok=True)
            (outdir / "bd_vs_oldroyd.json").write_text(json.dumps({"args": vars(p), "rows": rows}, default=str))

    print(f"\n{'De':>4} {'U/U0 BD':>17} {'stress':>8} {'log':>8} {'N/N0 BD':>19} {'stress':>8} {'log':>8}")
    for r in rows:
        cells = [f"{r['De']:>4}"]
        for k in KEYS:
            if "BD_blowup" in r:
                cells.append(f"{'BD stopped':>17}")
            else:
                bk = r["BD"][k]
                cells.append(f"{bk['mean']:>8.4f} ± {bk['se']:.4f}")
            for form in ("OB", "OB_log"):
                o = r[form]
                cells.append(f"{o[k]:>8.4f}" if k in o else f"{'t=' + format(o['t'], '.3g'):>8}")
        print(" ".join(cells))
    print("(stress: t=… is where that form lost positive definiteness)")
    for r in rows:
        if "BD_blowup" in r:
            print(f"De {r['De']}: {r['BD_blowup']}")

    if outdir is not None:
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
        fig.suptitle(f"BD (thin) and Oldroyd-B log-conformation (thick), Gd = {p.gd}, γ = {p.gamma}")
        fig.tight_layout()
        fig.savefig(outdir / "transients.png", dpi=120)
        plt.close(fig)
    return rows


# %% [markdown]
# ## Checks

# %%
def checks(rows: list[dict], p: SimpleNamespace) -> None:
    tol = 0.1 * p.gamma
    for r in rows:
        for k in KEYS:
            if r["De"] <= 1.0 and "BD_blowup" not in r:
                ref = r["OB"] if k in r["OB"] else r["OB_log"]
                d = abs(r["BD"][k]["mean"] - ref[k])
                if p.full:
                    assert d < 3 * r["BD"][k]["se"] + tol, (r["De"], k, d, r["BD"][k], ref[k])
                elif k == "N_over_N0":
                    # a short run with few dumbbells: its standard error rests on ~10 samples (not
                    # reliable), so require BD's torque within 30 % of the continuum's polymer effect
                    # N/N0 − 1 (measured 10 % at SMALL); a missing coupling (N/N0 = 1) fails this
                    assert d < 0.3 * abs(ref[k] - 1), (r["De"], k, d, r["BD"][k], ref[k])
                else:
                    # U/U0 is not compared in the short run: at t ≤ 1 with 2000 dumbbells BD read
                    # 1.09 against the continuum's 0.999 (at Gd 0.0055 and 0.055 alike), a start-up
                    # difference the full run (t ≥ 3) does not show; only finiteness is checked
                    assert np.isfinite(r["BD"][k]["mean"]), (r["De"], k, r["BD"][k])
            if k in r["OB"] and k in r["OB_log"]:
                assert abs(r["OB"][k] - r["OB_log"][k]) < tol, (r["De"], k, r["OB"][k], r["OB_log"][k])
    print("checks passed")


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns its rows after the checks."""
    p = settings(**overrides)
    rows = run_study(p)
    checks(rows, p)
    return {"rows": rows}


def parse_args(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--de", type=float, nargs="+", default=de)
    ap.add_argument("--dumbbells", type=int, default=dumbbells)
    ap.add_argument("--t-end", type=float, default=t_end)
    ap.add_argument("--dt", type=float, default=dt)
    ap.add_argument("--gd", type=float, default=gd)
    ap.add_argument("--gamma", type=float, default=gamma)
    ap.add_argument("--seed", type=int, default=seed)
    ap.add_argument("--model", choices=["hookean", "fene"], default=model,
                    help="fene with a large b bounds the few dumbbells that Hookean springs let stretch without limit")
    ap.add_argument("--b", type=float, default=b, help="FENE b = H Q_m²/k_BT")
    ap.add_argument("--out", type=Path, default=out)
    return vars(ap.parse_args(argv))


if __name__ == "__main__":
    main(**parse_args())

"""The reference study's Fig. 7: FENE dumbbells (b = 40) against Hookean on the coupled helix.

De = 1, γ = 0.05, Gd = 0.0055, 0.055, 0.55 (FENE at Gd = 0.0055 with 4·10⁴ dumbbells,
``fig7-n40k.toml``: with 10⁴ it ran away at t = 28.9): transients of U/U0 and N/N0 for both spring laws
with the Oldroyd-B value as a line, their quasi-steady values, and the tr τ_p maps of the FENE
dumbbells at Gd² = 3·10⁻⁵ and 0.3 (Gd = 0.0055, 0.55) beside the Hookean ones.  FENE points are
``studies/sweeps/fig7.toml``'s, Hookean ``fig5a.toml``'s (at Gd = 0.0055 with the FENE point's 4·10⁴
dumbbells, ``fig7-hookean-n40k.toml``, so both spring laws are compared at one ensemble size) and the Oldroyd-B line
``fig5-oldroyd.toml``'s (log form), all with fig5a.toml's settings::

    python studies/fig7.py --runs results            # runs what is missing (~15 min on 2 cores), then as --report
    python studies/fig7.py --runs results --report   # tables, figure and checks from disk

Committed: ``studies/results/fig7/`` (``fig7.csv`` the FENE sweep's table, ``transients.csv``
every 10th step of each run, ``maps.h5``); ``main(full=False)`` draws and checks them.

The Euler points at Gd 0.0055 lose the layer next to the filament (README, the near-surface loss),
and with it most of the difference between the spring laws; the pair is rerun with the corrector
and the grad-div term g = 3 (``fig7-gd.toml``, ``fig7-hookean-gd.toml``, 4·10⁴ each), drawn thick.

Checks (physics): at Gd = 0.0055 the dumbbells are small against the flow's length, the local
Weissenberg number near the filament is λ γ̇ ≈ De R/r_f ≈ 4 (≫ 1/2), and the FENE spring caps the
extension (tr⟨QQ⟩ < b), so with the consistent step FENE's polymer torque N/N0 − 1 is below the
Hookean one by more than 3σ, and their ratio is at most FENE's exact zero-shear viscosity over the
Hookean one at the same H and λ_H, b/(b+5) (``fem_flag.analytic.rheology.fene_zero_shear``), within
3σ: FENE only thins from there (the thinning beyond b/(b+5) is reported).  At Gd = 0.55 the dumbbells
span the gradients and are barely stretched, so the two spring laws agree within 3σ (a weak check:
it holds as long as the error bars are wide).  The checks were changed after the runs: the small-Gd
comparison used the Euler pair (−0.0008 ± 0.0009, not resolved; now recorded) and the b/(b+5) bound
is new.
"""

# %% [markdown]
# ## Parameters

# %%
import csv
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parent
sweeps = {"fene": ROOT / "sweeps" / "fig7.toml", "fene_n40k": ROOT / "sweeps" / "fig7-n40k.toml",
          "hookean": ROOT / "sweeps" / "fig5a.toml",
          "hookean_n40k": ROOT / "sweeps" / "fig7-hookean-n40k.toml",  # Gd 0.0055 at the FENE point's ensemble size
          "oldroyd": ROOT / "sweeps" / "fig5-oldroyd.toml",
          # Gd 0.0055 with the corrector and the grad-div term g = 3 (the near-surface loss fixed), 4e4 each
          "fene_gd": ROOT / "sweeps" / "fig7-gd.toml", "hookean_gd": ROOT / "sweeps" / "fig7-hookean-gd.toml"}
b_fene = 40.0  # the FENE extensibility of fig7.toml [-]
gds = [0.0055, 0.055, 0.55]  # the transients' Gradient numbers [-]
map_gds = [0.0055, 0.55]  # the maps' (Gd² = 3e-5 and 0.3) [-]
every = 10  # transients.csv keeps every 10th step [-]
runs = Path("results")  # the sweeps' directories: runs/<file stem>/
tables = ROOT / "results" / "fig7"  # the committed FENE table, transients and maps
fig5_tables = ROOT / "results" / "fig5"  # the committed Hookean and Oldroyd-B tables (fig5ab.py)
out = ROOT / "results" / "fig7"
report_only = False  # True: tables from the points on disk, run nothing
full = True  # False: the committed tables, figure and checks only

PARAMETERS = ("sweeps", "b_fene", "gds", "map_gds", "every", "runs", "tables", "fig5_tables", "out", "report_only", "full")
SMALL = {"full": False}


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


def _fig6():
    """The structure-map helpers of fig6.py (studies/ is not a package)."""
    from fem_flag.studies import literate

    return literate.sibling(__file__, "fig6")


# %% [markdown]
# ## Run

# %%
def run(p) -> dict:
    """Rows of the three sweeps; in a full run also transients.csv and maps.h5 from their points."""
    from fem_flag.studies.figsweeps import point_dirs, sweep_rows

    common = {"runs": p.runs, "full": p.full, "report_only": p.report_only}
    rows = sweep_rows({k: p.sweeps[k] for k in ("fene", "fene_n40k", "hookean_n40k", "fene_gd", "hookean_gd")},
                      tables=p.tables, out=p.out, **common)
    rows |= sweep_rows({k: p.sweeps[k] for k in ("hookean", "oldroyd")}, tables=p.fig5_tables, out=p.out,
                       copy=False, **common)
    if p.full:
        with (Path(p.out) / "transients.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["model", "Gd", "t", "U_over_U0", "N_over_N0"])
            done = set()
            for name in ("hookean_gd", "fene_gd", "hookean_n40k", "fene_n40k", "hookean", "fene"):
                # one run per (model, Gd): 4e4 first; the consistent step as models of their own
                model = name.split("_")[0] + (" gd" if name.endswith("_gd") else "")
                for values, d in point_dirs(Path(p.runs) / Path(p.sweeps[name]).stem):
                    gd = values["polymer.Gd"]
                    if (not (d / "results.json").exists() or not any(math.isclose(gd, g) for g in p.gds)
                            or (model, gd) in done):
                        continue
                    done.add((model, gd))
                    s = json.loads((d / "results.json").read_text())["series"]
                    for k in range(0, len(s["t"]), p.every):
                        w.writerow([model, gd, s["t"][k], s["U_over_U0"][k], s["N_over_N0"][k]])
        maps = SimpleNamespace(sweeps={m: p.sweeps[m] for m in ("fene", "fene_n40k", "hookean", "hookean_n40k")},
                               gds=p.map_gds, runs=p.runs,
                               tables=p.tables, out=p.out, report_only=True)
        _fig6().gather(maps)
    return rows


def transients(path: Path) -> dict:
    """(model, Gd) → {t, U_over_U0, N_over_N0} arrays."""
    out: dict = {}
    with path.open(newline="") as fh:
        for r in csv.DictReader(fh):
            key = (r["model"], float(r["Gd"]))
            d = out.setdefault(key, {"t": [], "U_over_U0": [], "N_over_N0": []})
            for k in d:
                d[k].append(float(r[k]))
    return {k: {q: np.array(v) for q, v in d.items()} for k, d in out.items()}


# %% [markdown]
# ## Table

# %%
OBS = ("U_over_U0", "N_over_N0")


def table(p, rows: dict) -> dict:
    from fem_flag.studies.figsweeps import value

    pts = []
    for gd in p.gds:
        pt = {"Gd": gd}
        for model in ("hookean", "fene"):
            cand = [r for name in (f"{model}_n40k", model) for r in rows.get(name, []) if math.isclose(r["polymer.Gd"], gd)]
            r = next((r for r in cand if r["status"] == "done"), cand[0] if cand else None)  # 4e4 where it ran
            pt[f"{model}_status"] = None if r is None else r["status"]
            for o in OBS:
                v = value(r, o) if r is not None and r["status"] == "done" else (math.nan, math.nan, False)
                pt[f"{model}_{o}"], pt[f"{model}_{o}_se"], pt[f"{model}_{o}_reliable"] = v
            pt[f"{model}_wall_s"] = None if r is None else r.get("wall_seconds")
            pt[f"{model}_reason"] = None if r is None else r.get("reason")
        pts.append(pt)
    cons = {}
    for model in ("hookean", "fene"):  # the consistent step at the smallest Gd
        r = next(iter(rows.get(f"{model}_gd", [])), None)
        if r is not None:
            cons[f"{model}_status"] = r["status"]
            for o in OBS:
                v = value(r, o) if r["status"] == "done" else (math.nan, math.nan, False)
                cons[f"{model}_{o}"], cons[f"{model}_{o}_se"], cons[f"{model}_{o}_reliable"] = v
            cons["Gd"], cons[f"{model}_wall_s"] = float(r["polymer.Gd"]), r.get("wall_seconds")
    ob = rows["oldroyd"][0]
    from fem_flag.analytic.rheology import fene_zero_shear

    return {"points": pts, "consistent": cons, "oldroyd": {o: value(ob, o)[0] for o in OBS},
            "fene_eta0": fene_zero_shear(p.b_fene)["eta0"]}


def show(t: dict) -> None:
    ob = t["oldroyd"]
    print(f"Oldroyd-B (log form): U/U0 = {ob['U_over_U0']:.4f}, N/N0 = {ob['N_over_N0']:.4f}")
    print(f"{'Gd':>7s} {'N/N0 Hookean':>18s} {'N/N0 FENE b=40':>18s} {'U/U0 Hookean':>18s} {'U/U0 FENE':>18s}")
    for q in t["points"]:
        cells = []
        for o in ("N_over_N0", "U_over_U0"):
            for m in ("hookean", "fene"):
                star = "" if q[f"{m}_{o}_reliable"] else "*"
                cells.append(f"{q[f'{m}_{o}']:.4f} ± {q[f'{m}_{o}_se']:.4f}{star}")
        print(f"{q['Gd']:7g} " + " ".join(f"{c:>18s}" for c in cells))
    c = t["consistent"]
    if c.get("fene_status") == "done" and c.get("hookean_status") == "done":
        cells = [f"{c[f'{m}_{o}']:.4f} ± {c[f'{m}_{o}_se']:.4f}{'' if c[f'{m}_{o}_reliable'] else '*'}"
                 for o in ("N_over_N0", "U_over_U0") for m in ("hookean", "fene")]
        print(f"{c['Gd']:7g} " + " ".join(f"{x:>18s}" for x in cells) + "  (corrector + grad-div g = 3, 4e4 each)")
    print(f"FENE's exact zero-shear viscosity over the Hookean one at the same H, λ_H: b/(b+5) = {t['fene_eta0']:.4f}")
    print("(* fewer than 30 independent samples: the error bar is an underestimate)")


# %% [markdown]
# ## Figure

# %%
def figure(p, t: dict, tr: dict, maps: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f6 = _fig6()
    fig = plt.figure(figsize=(12, 9.5), constrained_layout=True)
    sub = fig.subfigures(2, 1, height_ratios=[1, 1.15])
    top = sub[0].subplots(1, 2)
    for ax, o, label in zip(top, OBS, ("U/U$_0$", "N/N$_0$")):
        for i, gd in enumerate(p.gds):
            for model, ls, lw in (("hookean", "-", 1), ("fene", "--", 1), ("hookean gd", "-", 2.4), ("fene gd", "--", 2.4)):
                s = tr.get((model, gd))
                if s is not None:
                    name = ("Hookean" if model.startswith("hookean") else "FENE b = 40") + \
                        (", corrector + grad-div" if model.endswith("gd") else "")
                    ax.plot(s["t"], s[o], ls, color=f"C{i}", lw=lw, label=f"{name}, Gd = {gd:g}")
        ax.axhline(t["oldroyd"][o], color="k", ls=":", label="Oldroyd-B (Gd → 0)")
        ax.set_xlabel("t (1/ω)")
        ax.set_ylabel(label)
        ax.legend(fontsize=7, ncol=2)
    sub[0].suptitle("Fig. 7: coupled helix, De = 1, γ = 0.05, r$_f$ = 0.2/k: transients (every "
                    f"{p.every}th step)", fontsize=10)
    cells = [(m, gd) for m in ("fene", "hookean") for gd in p.map_gds]
    axes = sub[1].subplots(1, len(cells))
    ms = [f6.find(maps, f"{c[0]}_n40k", c[1]) or f6.find(maps, *c) for c in cells]
    ms = [None if m is None else f6.coarsen(m, 2) for m in ms]
    vals = np.concatenate([np.where(m["count"] > 0, m["trace"], np.nan).ravel() for m in ms if m is not None] or [np.zeros(1)])
    lo, hi = np.nanpercentile(vals, [0.5, 99.5])
    im = None
    for ax, (model, gd), m in zip(axes, cells, ms):
        if m is None:
            ax.text(0.5, 0.5, "not run", ha="center", transform=ax.transAxes)
        else:
            v = np.ma.masked_invalid(np.where(m["count"] > 0, m["trace"], np.nan).T)
            im = ax.pcolormesh(m["edges"], m["edges"], v, cmap="viridis", vmin=lo, vmax=hi)
            _, _, (g, h, inside) = f6.geometry(m)
            ax.contour(g, h, inside.T.astype(float), levels=[0.5], colors="w", linewidths=1.0)
        ax.set_title(f"{'FENE b = 40' if model == 'fene' else 'Hookean'}, Gd² = {gd**2:.2g}", fontsize=9)
        ax.set_xlim(-2, 2)
        ax.set_ylim(-2, 2)
        ax.set_aspect("equal")
        ax.set_xlabel("y' (1/k)")
        ax.set_ylabel("z' (1/k)")
    if im is not None:
        sub[1].colorbar(im, ax=list(axes), shrink=0.8).set_label("tr τ$_p$ / (η$_p$ω)")
    sub[1].suptitle("tr τ$_p$ by helical symmetry (mean of the last 50 snapshots, bins 0.1/k)", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(t: dict) -> dict:
    pts = t["points"]
    assert all(q[f"{m}_status"] == "done" for q in pts for m in ("hookean", "fene")), pts
    small, large, cons = pts[0], pts[-1], t["consistent"]
    assert cons.get("fene_status") == "done" and cons.get("hookean_status") == "done", cons

    def diff(q):
        d = q["fene_N_over_N0"] - q["hookean_N_over_N0"]
        return d, math.hypot(q["fene_N_over_N0_se"], q["hookean_N_over_N0_se"])

    d, s = diff(cons)  # the small-Gd pair with the consistent step (the Euler pair is recorded)
    assert d < -3 * s, (cons, d, s)  # FENE's polymer torque below Hookean's at small Gd
    # FENE's viscosity is at most its zero-shear value b/(b+5) of Hookean's (same H, λ_H) and only
    # thins from there: the polymer torques' ratio is below b/(b+5) within 3σ
    pf, ph = cons["fene_N_over_N0"] - 1, cons["hookean_N_over_N0"] - 1
    ratio = pf / ph
    ratio_se = abs(ratio) * math.hypot(cons["fene_N_over_N0_se"] / pf, cons["hookean_N_over_N0_se"] / ph)
    assert ratio < t["fene_eta0"] + 3 * ratio_se, (ratio, ratio_se, t["fene_eta0"])
    D, S = diff(large)
    assert abs(D) < 3 * S, (large, D, S)  # no difference at large Gd
    return {"fene_minus_hookean": {"small_Gd_consistent": [d, s], "small_Gd_euler": list(diff(small)),
                                   "large_Gd": [D, S]},
            "polymer_torque_ratio_small_Gd": [ratio, ratio_se], "thinning_beyond_zero_shear": ratio / t["fene_eta0"] - 1}


def main(**overrides) -> dict:
    p = settings(**overrides)
    rows = run(p)
    src = Path(p.out) if p.full else Path(p.tables)
    t = table(p, rows)
    show(t)
    tr = transients(src / "transients.csv")
    maps = _fig6().load(src / "maps.h5")
    png = figure(p, t, tr, maps, Path(p.out) / "fig7.png")
    from fem_flag.studies import literate

    return literate.checked(t, check, Path(p.out) / "fig7.json", figure=png.name)


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
